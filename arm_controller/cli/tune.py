"""``arm-tune``: tune the gains the paper leaves open, for design or to match its tables.

Searches the parameters a law declares tunable (:mod:`arm_controller.tuning.space`): for
the sliding-mode laws their switching gains (delta with eta, rho, varphi, per joint),
optionally varpi, the NN width and learning rate, and the velocity's start
(``--tune``); for any other installed law what its config declares, with optuna's TPE
sampler in a resumable storage (default
``sqlite:///<out>/study.db``). Objectives (docs/tuning.md):

- ``design``: the lowest position RMSE over both trajectories (geometric mean of the
  four cells) with torque RMS <= --max-torque-rms and chattering (the torque's total
  variation per second) <= --max-chattering on every run and joint;
- ``calibration``: closest to the paper's Tables 2 and 3 (mean of ln(ours/paper)^2), to
  the law's own row or to the one named by ``--paper-row``.

Writes ``<out>/params/`` (a parameter directory for ``arm-experiment --config-dir``,
repeating the best trial), ``<out>/best.json``, and prints the outcome. Several
invocations on one ``--storage`` share the study (other machines too: an RDB server or a
journal file). ``--scheduler`` sends the runs to a dask cluster. Exit status: 0; 1 when
no trial was complete within the bounds, or when the dask cluster was lost (its scheduler
gone, or no worker for ``--worker-timeout`` seconds; one line, every finished trial kept in
the storage); 2 on bad input (one line); 128 + N on signal N.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType

from optuna.trial import FrozenTrial

from arm_controller.analysis.paper import PAPER_CONTROLLERS
from arm_controller.cli.common import add_arm_option, check_arm_files, guard, require_stdout
from arm_controller.controllers.config import ProposedConfig
from arm_controller.engines.pool import WORKER_TIMEOUT_S, ClusterLost, check_scheduler, check_worker_timeout
from arm_controller.paths import config_dir
from arm_controller.signals import HANDLED_SIGNALS
from arm_controller.tuning.objectives import (
    DEFAULT_MAX_CHATTERING,
    DEFAULT_MAX_TORQUE_RMS,
    ENGINES,
    Calibration,
    Design,
    Objective,
)
from arm_controller.tuning.run import (
    TuneSettings,
    best_trial,
    check_positive,
    check_seed,
    feasible,
    open_study,
    redact,
    render,
    reproduce_command,
    summary,
    tune,
    write_params,
    write_summary,
)
from arm_controller.tuning.shared import GRACE_BEATS, HEARTBEAT_S
from arm_controller.tuning.space import check_controller, dimensions_of, parse_ranges
from arm_controller.wire import EXIT_BAD_INPUT, EXIT_RUN_FAILED
from arm_sim.params import ConfigError

PROG = "arm-tune"
OBJECTIVES = ("design", "calibration")
CELL_METRICS = {"all": ("position", "velocity"), "position": ("position",), "velocity": ("velocity",)}


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``arm-tune``."""
    parser = argparse.ArgumentParser(prog=PROG, description=(__doc__ or "").split("\n")[0].split(": ", 1)[-1])
    parser.add_argument("--controller", default="nftsmc_arbnn",
                        help="the law to tune: any installed law whose config declares tunable parameters "
                             "(default nftsmc_arbnn)")
    parser.add_argument("--objective", default="design", help="design or calibration (default design)")
    parser.add_argument("--trials", type=int, default=40, help="complete trials the study should hold (default 40)")
    parser.add_argument("--workers", type=int, default=None,
                        help="trials evaluated at once: local processes, or tasks in flight on --scheduler "
                             "(default: the CPU count)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per run (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    parser.add_argument("--run-seed", type=int, default=None, help="the runs' disturbance seed (default plant.yaml's)")
    parser.add_argument("--tune", default="", metavar="NAME,...",
                        help="the law's parameters tuned on request only, e.g. for nftsmc_arbnn: "
                             + ", ".join(d.describe() for d in dimensions_of(ProposedConfig) if not d.default))
    parser.add_argument("--range", action="append", default=[], metavar="SYMBOL=LOW:HIGH",
                        help="the search range of a tuned gain (log scale), e.g. rho=0.01:10; SYMBOL_J: joint J's "
                             "alone, e.g. eta_6=1000:30000")
    parser.add_argument("--max-torque-rms", default=str(DEFAULT_MAX_TORQUE_RMS), metavar="N[,...]",
                        help="design: bound on each run's and joint's torque RMS [N m], one for every joint or "
                             f"one per joint (default {DEFAULT_MAX_TORQUE_RMS:g})")
    parser.add_argument("--max-chattering", default=str(DEFAULT_MAX_CHATTERING), metavar="N[,...]",
                        help="design: bound on each run's and joint's torque total variation per second "
                             f"[N m/s], one for every joint or one per joint (default {DEFAULT_MAX_CHATTERING:g})")
    parser.add_argument("--max-effort", default="", metavar="N,...",
                        help="design: bound on each joint's peak |torque| [N m], one value per joint of the arm "
                             "(its joint torque limits, e.g. 150,150,150,28,28,28 for the UR5e; default: none)")
    parser.add_argument("--cells", default="all",
                        help="calibration: the paper's cells compared: all, position or velocity (default all)")
    parser.add_argument("--paper-row", default=None, metavar="LAW",
                        help="calibration: the paper's row to match, one of " + ", ".join(PAPER_CONTROLLERS)
                             + " (default: the tuned law's own row)")
    parser.add_argument("--config-dir", type=Path, default=None, help="parameter files (default: the package's)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default tuning/<controller>-<objective>)")
    parser.add_argument("--storage", default=None,
                        help="optuna storage URL: sqlite:///PATH (default <out>/study.db), postgresql://..., "
                             "mysql://... or journal:PATH")
    parser.add_argument("--study-name", default=None, help="study in the storage (default <controller>-<objective>)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="evaluate on the workers of an existing dask cluster (e.g. tcp://host:8786)")
    parser.add_argument("--worker-timeout", type=float, default=WORKER_TIMEOUT_S, metavar="SECONDS",
                        help="with --scheduler: give up when the cluster has had no worker this long "
                             f"(default {WORKER_TIMEOUT_S:g})")
    parser.add_argument("--heartbeat", type=float, default=HEARTBEAT_S, metavar="SECONDS",
                        help="how often this driver stamps its running trials; a running trial not stamped for "
                             f"{GRACE_BEATS} of its driver's intervals is failed as the trial of a dead driver "
                             f"(default {HEARTBEAT_S:g})")
    parser.add_argument("--engine", default="batch",
                        help=f"evaluation engine (default batch; all give the same numbers): {', '.join(ENGINES)}")
    parser.add_argument("--no-progress", action="store_true", help="no line per trial on stderr")
    add_arm_option(parser)
    return parser


def parse_bounds(text: str, option: str, what: str) -> tuple[float, ...]:
    """``N[,...]``: numbers > 0 (``what`` names them in the error); empty: none."""
    if not text.strip():
        return ()
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(option, f"got {text!r}; expected a comma list of {what}") from None
    for v in values:
        check_positive(v, option, what)
    return values


def _one_or_per_joint(text: str, option: str, what: str) -> float | tuple[float, ...]:
    """``N`` (every joint) or ``N,...`` (one per joint), numbers > 0."""
    values = parse_bounds(text, option, what)
    if not values:
        raise ConfigError(option, f"got {text!r}; expected one of {what}, or one per joint")
    return values[0] if len(values) == 1 else values


def settings_from(args: argparse.Namespace) -> TuneSettings:
    """Validated settings from the parsed command line (ConfigError otherwise)."""
    controller = check_controller(args.controller)
    if args.objective not in OBJECTIVES:
        raise ConfigError("--objective", f"got {args.objective!r}; expected one of {', '.join(OBJECTIVES)}")
    if args.trials < 1:
        raise ConfigError("--trials", f"got {args.trials}; expected an integer >= 1")
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ConfigError("--workers", f"got {workers}; expected an integer >= 1")
    check_positive(args.duration, "--duration", "a number of seconds > 0")
    check_seed(args.seed, "--seed")
    if args.run_seed is not None:
        check_seed(args.run_seed, "--run-seed")
    if args.engine not in ENGINES:
        raise ConfigError("--engine", f"got {args.engine!r}; expected one of {', '.join(ENGINES)}")
    objective: Objective
    if args.paper_row is not None and args.objective != "calibration":
        raise ConfigError("--paper-row", "is for --objective calibration only")
    if args.objective == "design":
        objective = Design(_one_or_per_joint(args.max_torque_rms, "--max-torque-rms", "torques > 0 [N m]"),
                           _one_or_per_joint(args.max_chattering, "--max-chattering", "rates > 0 [N m/s]"),
                           parse_bounds(args.max_effort, "--max-effort", "torques > 0 [N m]"))
    else:
        if args.cells not in CELL_METRICS:
            raise ConfigError("--cells", f"got {args.cells!r}; expected one of {', '.join(CELL_METRICS)}")
        row = args.paper_row or controller
        if row not in PAPER_CONTROLLERS:
            given = "--paper-row" if args.paper_row else "--objective"
            raise ConfigError(given, f"the paper has no row for {row!r} to calibrate against; name one with "
                                     f"--paper-row ({', '.join(PAPER_CONTROLLERS)})")
        objective = Calibration(CELL_METRICS[args.cells], paper_row=None if row == controller else row)
    extras = tuple(n.strip() for n in args.tune.split(",") if n.strip())
    out = args.out if args.out is not None else Path("tuning") / f"{controller}-{args.objective}"
    storage = args.storage if args.storage is not None else f"sqlite:///{out / 'study.db'}"
    scheduler = check_scheduler(args.scheduler) if args.scheduler is not None else None
    settings = TuneSettings(controller=controller, objective=objective, trials=args.trials, workers=workers,
                            duration=args.duration, run_seed=args.run_seed, seed=args.seed,
                            config=args.config_dir or config_dir(), out=out, storage=storage,
                            study_name=args.study_name or f"{controller}-{args.objective}", scheduler=scheduler,
                            worker_timeout=check_worker_timeout(args.worker_timeout),
                            heartbeat=check_positive(args.heartbeat, "--heartbeat", "a number of seconds > 0"),
                            extras=extras, ranges=parse_ranges(args.range), engine=args.engine)
    settings.dims  # noqa: B018 - validates --tune and --range against the law
    joints = settings.plant().joints  # validates the parameter files and --run-seed
    if isinstance(objective, Calibration) and joints != 2:
        raise ConfigError("--objective", f"calibration compares with the paper's tables of its two-joint arm; this arm "
                                         f"has {joints} joints: use --objective design")
    if isinstance(objective, Design):
        for option, bound in (("--max-torque-rms", objective.max_torque_rms),
                              ("--max-chattering", objective.max_chattering), ("--max-effort", objective.max_effort)):
            if isinstance(bound, tuple) and bound and len(bound) != joints:
                one = "" if option == "--max-effort" else "one value, or "
                raise ConfigError(option, f"got {len(bound)} values; the arm has {joints} joints: give {one}one "
                                          "per joint")
    # The arm (docs/arms.md): the runs are in process, so it is checked (runnable, the law's joint
    # names) and nothing else: an arm that passes is the model the runs compute.
    check_arm_files(args.arm, settings.config, [controller])
    return settings


def _progress(started: float, before: FrozenTrial | None) -> Callable[[FrozenTrial, int, int], None]:
    """One line per finished trial on stderr: its value, the count, the best so far (``before``: the
    best when this invocation began, of a resumed or shared study)."""
    best: list[float] = [before.value] if before is not None and before.value is not None else []

    def show(trial: FrozenTrial, done: int, total: int) -> None:
        if trial.value is None:
            value = "failed"
        elif feasible(trial):
            value = f"{trial.value:.4g}"
            best[:] = [min([trial.value, *best])]
        else:
            value = f"{trial.value:.4g} (out of bounds)"
        so_far = f", best {best[0]:.4g}" if best else ""
        print(f"{PROG}: trial {trial.number} {value}; {done}/{total} complete{so_far} "
              f"[{(time.perf_counter() - started) / 60:.1f} min]", file=sys.stderr, flush=True)

    return show


def _note_signals() -> list[int]:
    """Note each handled signal before the installed handler (cli.guard's) raises it:
    the tuning loop raises a noted signal again if its first Interrupted was swallowed."""
    noted: list[int] = []
    for sig in HANDLED_SIGNALS:
        inner = signal.getsignal(sig)

        def handler(signum: int, frame: FrameType | None, inner: object = inner) -> None:
            noted.append(signum)
            if callable(inner):
                inner(signum, frame)

        signal.signal(sig, handler)
    return noted


def main(argv: Sequence[str] | None = None) -> int:
    """The tuning; one line and exit 2 on bad input or a bad environment (cli.guard)."""
    return guard(PROG, lambda: _main(argv))


def _main(argv: Sequence[str] | None) -> int:
    import optuna

    arguments = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(arguments)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        require_stdout()
        settings = settings_from(args)
        study = open_study(settings)
        where = f"the dask cluster at {settings.scheduler}" if settings.scheduler else f"{settings.workers} process(es)"
        print(f"{PROG}: study {settings.study_name} in {redact(settings.storage)}: {settings.controller}, "
              f"{settings.objective.name}, up to {settings.trials} trials of 2 runs x {settings.duration:g} s "
              f"on {where}", file=sys.stderr, flush=True)
        noted = _note_signals()
        tune(settings, study, None if args.no_progress else _progress(time.perf_counter(), best_trial(study)),
             lambda: noted[0] if noted else None, lambda line: print(f"{PROG}: {line}", file=sys.stderr, flush=True))
    except ConfigError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ClusterLost as exc:  # the finished trials are in the storage; a later invocation resumes
        print(f"{PROG}: {exc}; the finished trials are kept in the study (run again to resume)", file=sys.stderr)
        return EXIT_RUN_FAILED
    best = best_trial(study)
    data = summary(settings, study, best)
    data["command"] = redact(shlex.join([PROG, *arguments]))
    settings.out.mkdir(parents=True, exist_ok=True)
    if best is not None:
        params_dir = write_params(settings, best, settings.out / "params")
        data["params_dir"] = str(params_dir)
        data["reproduce"] = reproduce_command(settings, params_dir)
    write_summary(data, settings.out / "best.json")
    print(render(data), end="")
    if best is None:
        return EXIT_RUN_FAILED
    print(f"params: {data['params_dir']}")
    print(f"repeat: {data['reproduce']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
