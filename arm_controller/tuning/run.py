"""The tuning loop: an optuna study in a storage, trials evaluated in batches wherever runs go.

One invocation is one *driver*: it asks the study for a batch of ``workers`` trials,
evaluates them at once (local processes, or the workers of a dask cluster; see
:class:`~arm_controller.engines.pool.Executor`), tells the study their values in ask
order, and repeats until the study holds ``trials`` complete trials. The sampler (TPE,
its stream for trial n seeded by ``(seed, n)``: :mod:`arm_controller.tuning.shared`)
lives in the driver and each batch is asked only after the last one was told, so a
driver alone on a new study gives the same trials for the same seed, ``--workers`` and
``--duration``, whether the runs went to local processes or to a cluster. Several
drivers (on one machine or many) may share one study through its storage (SQLite on a
shared disk is not for that: use an RDB server or a journal file); each adds its
trials, and the order they interleave in decides what TPE samples next. No parameter
set is evaluated twice, and the running trials of a driver that died are failed by the
next driver that looks (its heartbeat stopped).

A resumed study (same storage and name) goes on to ``trials``; its recorded settings
(controller, objective, duration, seed, space, engine) must match the invocation.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import math
import os
import random
import re
import shutil
import socket
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import optuna
from optuna.exceptions import UpdateFinishedTrialError
from optuna.storages import BaseStorage, JournalStorage, RDBStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import FrozenTrial, TrialState

from arm_controller.controllers import registry
from arm_controller.controllers.config import SlidingModeConfig
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.pool import WORKER_TIMEOUT_S, Executor
from arm_controller.signals import Interrupted, signals_deferred
from arm_controller.tuning.objectives import (
    PAPER_TRAJECTORIES,
    Calibration,
    Job,
    Objective,
    RunMetrics,
    evaluate,
)
from arm_controller.tuning.shared import HEARTBEAT_S, Heartbeat, TrialSeededSampler, duplicate_of, fail_stale
from arm_controller.tuning.space import Dimension, overrides_from, space_for, suggest
from arm_sim import params
from arm_sim.params import ConfigError
from arm_sim.plant import PlantConfig

__all__ = [
    "FINISHED",
    "TuneSettings",
    "best_trial",
    "complete",
    "feasible",
    "open_storage",
    "open_study",
    "redact",
    "render",
    "reproduce_command",
    "summary",
    "tune",
    "write_params",
    "write_summary",
]

FINISHED = (TrialState.COMPLETE, TrialState.FAIL, TrialState.PRUNED)
WORKER = f"{socket.gethostname()}:{os.getpid()}"
RDB_SCHEMES = ("sqlite", "postgresql", "mysql")
MAX_DUPLICATES = 50  # parameter sets in a row already in the study before the driver gives up
T = TypeVar("T")


@dataclass(frozen=True)
class TuneSettings:
    """One ``arm-tune`` invocation, validated."""

    controller: str
    objective: Objective
    trials: int = 40
    workers: int = 1
    duration: float = 10.0
    run_seed: int | None = None  # the disturbance seed of every run (None: plant.yaml's)
    seed: int = 0  # the sampler's
    config: Path = Path("config")
    out: Path = Path("tuning")
    storage: str = ""
    study_name: str = ""
    scheduler: str | None = None
    worker_timeout: float = WORKER_TIMEOUT_S  # seconds the cluster may have no worker (--worker-timeout)
    heartbeat: float = HEARTBEAT_S  # seconds between the stamps of this driver's running trials (--heartbeat)
    extras: tuple[str, ...] = ()
    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    engine: str = "batch"

    @property
    def dims(self) -> tuple[Dimension, ...]:
        """The tuned dimensions."""
        return space_for(self.controller, self.extras, self.ranges, self.plant().joints)

    def plant(self) -> PlantConfig:
        """The plant config of every run."""
        given: dict[str, Any] = {"duration": self.duration}
        if self.run_seed is not None:
            given["seed"] = self.run_seed
        return load_plant(self.config, given)

    def recorded(self) -> dict[str, Any]:
        """What a study was made with; a resumed study must have been made with the same."""
        plant = self.plant()
        return {"controller": self.controller, **self.objective.settings(), "duration_s": plant.duration,
                "run_seed": plant.seed, "engine": self.engine, "space": [d.describe() for d in self.dims]}


def _retried(make: Callable[[], T], attempts: int = 5) -> T:
    """``make()``, again after a short pause when it fails: two drivers creating one new
    database race on its schema (one sees the other's half-made tables); the loser's retry
    finds it made."""
    for attempt in range(attempts - 1):
        try:
            return make()
        except Exception:  # the driver's own error kinds; the last attempt raises
            time.sleep(0.2 * (attempt + 1) + random.random() * 0.2)
    return make()


# user:password@ in a URL (a valid one percent-encodes ':', '/', '@' in the password), and a
# password given as a query parameter (libpq's ?password=...).
_USERINFO = re.compile(r"(\b[A-Za-z][A-Za-z0-9+.-]*://[^\s:/@?#]*):([^\s/@?#]*)@")
_QUERY_PASSWORD = re.compile(r"([?&](?:password|passwd|pwd)=)([^&\s#]*)", re.IGNORECASE)


def redact(text: str) -> str:
    """``text`` with the password of every URL in it replaced by ``***`` (for messages and files)."""
    return _QUERY_PASSWORD.sub(r"\1***", _USERINFO.sub(r"\1:***@", text))


def _scrub(reason: str, url: str) -> str:
    """A driver's error ``reason`` about ``url`` with the URL's passwords, wherever they appear, masked."""
    secrets = [m.group(2) for m in _USERINFO.finditer(url)] + [m.group(2) for m in _QUERY_PASSWORD.finditer(url)]
    for secret in (s for s in secrets if s):
        reason = reason.replace(secret, "***")
    return redact(reason)


def _with_driver(url: str) -> str:
    """``url`` with the PostgreSQL driver this package installs (psycopg 3) when it names none:
    SQLAlchemy's default for ``postgresql://`` is psycopg2, which it does not install."""
    if url.startswith("postgresql://") and importlib.util.find_spec("psycopg2") is None:
        return "postgresql+psycopg://" + url.removeprefix("postgresql://")
    return url


def sqlite_problem(url: str) -> str | None:
    """Why the ``sqlite:`` storage ``url`` cannot hold a study (None when it can, or is not
    SQLite): in memory (not shared with another driver, gone at exit: nothing to resume),
    or a file, or the directory of its journal, that cannot be written (SQLite itself says
    "attempt to write a readonly database", which optuna reports as "exceeding max length")."""
    if not url.startswith("sqlite:"):
        return None
    import tempfile

    from sqlalchemy.engine import make_url

    try:
        parsed = make_url(url)
    except Exception:  # a malformed URL: sqlalchemy says why when it is opened
        return None
    database = parsed.database or ""
    if database in ("", ":memory:") or parsed.query.get("mode") == "memory" or "mode=memory" in database:
        return (f"got {url!r}, an in-memory SQLite database: it cannot be shared by other drivers or resumed "
                "after the tool ends; expected sqlite:///PATH (a file)")
    path = Path(database)
    try:
        if path.exists():
            with path.open("r+b"):  # opened for writing, nothing written
                pass
        if path.parent.is_dir():
            with tempfile.TemporaryFile(dir=path.parent):  # where SQLite writes its journal
                pass
    except OSError as exc:
        where = exc.filename if exc.filename is not None else str(path.parent)
        return (f"{where}: cannot be written ({exc.strerror}); the SQLite storage {path} must be writable "
                "(every trial is recorded in it)")
    return None


def open_storage(url: str) -> BaseStorage:
    """The storage at ``url``: ``sqlite:///PATH``, ``postgresql://...``, ``mysql://...``
    (optuna's RDB storage) or ``journal:PATH`` (a journal file, safe for many processes
    and, on a shared file system with locks, many machines). ConfigError naming --storage."""
    try:
        if url.startswith("journal:"):
            path = url.removeprefix("journal:")
            if not path:
                raise ConfigError("--storage", "got 'journal:'; expected journal:PATH")
            return JournalStorage(JournalFileBackend(path))
        scheme = url.partition(":")[0].partition("+")[0]
        if scheme not in RDB_SCHEMES or "://" not in url:
            raise ConfigError("--storage", f"got {redact(url)!r}; expected sqlite:///PATH, postgresql://..., "
                                           "mysql://... or journal:PATH")
        if (problem := sqlite_problem(url)) is not None:
            raise ConfigError("--storage", problem)
        # SQLite: wait for a lock held by another process instead of failing at once.
        kwargs = {"connect_args": {"timeout": 60}} if scheme == "sqlite" else {}
        if url.startswith("sqlite:///") and len(url) > len("sqlite:///"):
            Path(url.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
        engine_url = _with_driver(url)
        return _retried(lambda: RDBStorage(engine_url, engine_kwargs=kwargs))
    except ConfigError:
        raise
    except Exception as exc:  # sqlalchemy and the drivers raise their own kinds
        reason = _scrub(str(exc).splitlines()[0], url) if str(exc) else type(exc).__name__
        raise ConfigError("--storage", f"cannot open {redact(url)} ({reason})") from None


def open_study(settings: TuneSettings) -> optuna.Study:
    """The study named ``settings.study_name`` in its storage, created or resumed."""
    storage = open_storage(settings.storage)
    # Constraints are set on each trial (Trial.set_constraint); TPE takes them into account.
    sampler = TrialSeededSampler(settings.seed)
    try:
        study = _retried(lambda: optuna.create_study(storage=storage, sampler=sampler, study_name=settings.study_name,
                                                     direction="minimize", load_if_exists=True))
    except Exception as exc:  # the storage's driver errors
        reason = _scrub(str(exc).splitlines()[0], settings.storage) if str(exc) else type(exc).__name__
        raise ConfigError("--storage", f"cannot open study {settings.study_name} in {redact(settings.storage)} "
                                       f"({reason})") from None
    wanted = settings.recorded()
    had = study.user_attrs.get("settings")
    if had is None:
        study.set_user_attr("settings", wanted)
    elif had != wanted:
        differ = sorted(k for k in {*had, *wanted} if had.get(k) != wanted.get(k))
        raise ConfigError("--study-name", f"study {settings.study_name} in {redact(settings.storage)} was made with "
                                          f"other settings ({', '.join(differ)}); give a new --study-name or --out")
    return study


def finished(study: optuna.Study) -> list[FrozenTrial]:
    """The study's finished trials (complete, failed, pruned)."""
    return study.get_trials(deepcopy=False, states=FINISHED)


def runs_of(trial: FrozenTrial) -> list[RunMetrics]:
    """The metrics a trial recorded, one per trajectory."""
    return [RunMetrics.from_dict(r) for r in trial.user_attrs.get("runs", [])]


def feasible(trial: FrozenTrial) -> bool:
    """A complete trial within every bound."""
    return trial.state == TrialState.COMPLETE and all(c <= 0.0 for c in trial.constraints.values())


def best_trial(study: optuna.Study) -> FrozenTrial | None:
    """The lowest value among the complete trials within the bounds (lowest number on a tie)."""
    trials = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if feasible(t)]
    return min(trials, key=lambda t: (t.value, t.number)) if trials else None


def _job(settings: TuneSettings, plant: PlantConfig, trial: optuna.Trial) -> Job:
    overrides = suggest(trial, settings.dims)
    controls = tuple(load_controller(settings.config, settings.controller, {**overrides, "trajectory": t})
                     for t in PAPER_TRAJECTORIES)
    return Job(trial.number, plant, controls, settings.engine)


def _tell(study: optuna.Study, settings: TuneSettings, trial: optuna.Trial, runs: Sequence[RunMetrics]) -> FrozenTrial:
    trial.set_user_attr("runs", [r.as_dict() for r in runs])
    errors = [r.error for r in runs if r.error]
    if errors:
        trial.set_user_attr("error", errors[0])
        return study.tell(trial, state=TrialState.FAIL)
    for key, excess in settings.objective.constraints(runs).items():
        trial.set_constraint(key, excess)
    return study.tell(trial, settings.objective.value(settings.controller, runs))


def complete(study: optuna.Study) -> int:
    """How many complete trials ``study`` holds: what ``--trials`` counts."""
    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def _ask(study: optuna.Study, settings: TuneSettings, plant: PlantConfig, heart: Heartbeat,
         batch: list[optuna.Trial]) -> Job:
    """A new trial, appended to ``batch`` (so that it is failed if what follows fails), its
    parameters drawn and checked against the study's: a set the study holds already is
    failed as a duplicate (``duplicate_of``) and another drawn."""
    for _ in range(MAX_DUPLICATES):
        with signals_deferred():  # a trial created in the storage is held before a signal lands
            trial = study.ask()
            batch.append(trial)
            trial.set_user_attr("worker", WORKER)
            heart.add(trial)
        job = _job(settings, plant, trial)
        twin = duplicate_of(study, trial)
        if twin is None:
            return job
        with signals_deferred():
            heart.drop(trial)
            batch.remove(trial)
            trial.set_user_attr("duplicate_of", twin)
            study.tell(trial, state=TrialState.FAIL)
    raise ConfigError("--range", f"{MAX_DUPLICATES} parameter sets in a row were already in study "
                                 f"{settings.study_name}: the search space is exhausted")


def tune(settings: TuneSettings, study: optuna.Study,
         progress: Callable[[FrozenTrial, int, int], None] | None = None,
         signalled: Callable[[], int | None] | None = None, say: Callable[[str], None] | None = None) -> None:
    """Add trials to ``study`` until it holds ``settings.trials`` complete ones (failed trials
    do not count; after ``settings.trials`` failures in a row the driver stops, saying so).

    Before each batch, running trials of dead drivers are failed (:func:`fail_stale`); each
    trial's parameters differ from every set the study holds (:func:`duplicate_of`). An
    interrupt (:class:`~arm_controller.signals.Interrupted`), a lost cluster
    (:class:`~arm_controller.engines.pool.ClusterLost`) or an error propagates; the trials
    of the batch in flight whose runs came back are told, the others failed, so no trial
    stays ``RUNNING``. A signal whose Interrupted was swallowed where it landed (a weakref
    callback ignores what it raises) is raised again at the next finished run:
    ``signalled()`` names it. ``say`` gets the news: the cluster's (no workers, workers
    back), stale trials failed, a stop after failures."""

    def check() -> None:
        signum = signalled() if signalled is not None else None
        if signum is not None:
            raise Interrupted(signum)

    def tell(trial: optuna.Trial, runs: Sequence[RunMetrics]) -> FrozenTrial | None:
        heart.drop(trial)
        try:
            with signals_deferred():  # told whole, or not at all (then failed below)
                return _tell(study, settings, trial, runs)
        except UpdateFinishedTrialError:  # another driver took this driver for dead
            if say is not None:
                say(f"trial {trial.number} was failed by another driver (no heartbeat seen); its runs are dropped")
            return None

    plant = settings.plant()
    failures = 0  # trials of this driver failed in a row
    with Executor(settings.workers, settings.scheduler, worker_timeout=settings.worker_timeout, say=say) as executor, \
            Heartbeat(settings.heartbeat) as heart:
        while True:
            for stale in fail_stale(study, settings.heartbeat, heart.numbers):
                if say is not None:
                    say(f"trial {stale.number} of driver {stale.user_attrs.get('worker', '?')} failed: its driver "
                        f"stopped beating (dead)")
            want = min(settings.workers, settings.trials - complete(study))
            if want <= 0:
                return
            if failures >= settings.trials:
                if say is not None:
                    say(f"the last {failures} trials failed; stopping (see the trials' error, or change --range)")
                return
            batch: list[optuna.Trial] = []
            results: dict[int, Sequence[RunMetrics]] = {}
            try:
                jobs = [_ask(study, settings, plant, heart, batch) for _ in range(want)]
                for _, (number, runs) in executor.map_unordered(evaluate, jobs):
                    results[number] = runs
                    check()
                told = [tell(t, results[t.number]) for t in list(batch)]
                batch.clear()
                for frozen in told:
                    if frozen is None:
                        continue
                    failures = 0 if frozen.state == TrialState.COMPLETE else failures + 1
                    if progress is not None:
                        progress(frozen, complete(study), settings.trials)
            except BaseException:
                # Trials whose runs came back are kept (a lost cluster, a signal); the others fail.
                for t in batch:
                    with contextlib.suppress(Exception):  # the first error is the one to report
                        if t.number in results:
                            tell(t, results[t.number])
                        else:
                            heart.drop(t)
                            study.tell(t, state=TrialState.FAIL, skip_if_finished=True)
                raise


# ---------------------------------------------------------------- the params directory


def _yaml(value: Any) -> str:
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_yaml(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)  # exact: a YAML 1.2 float reads back as the same double
    return str(value)


def set_parameters(path: Path, values: Mapping[str, Any]) -> None:
    """Rewrite ``key: value`` lines of a parameter file in place (comments kept); a key the
    file lacks is added under ``ros__parameters``."""
    lines = path.read_text().splitlines()
    for key, value in values.items():
        pattern = re.compile(rf"^(\s+){re.escape(key)}:\s*[^#]*?(\s+#.*)?$")
        for i, line in enumerate(lines):
            match = pattern.match(line)
            if match:
                lines[i] = f"{match.group(1)}{key}: {_yaml(value)}{match.group(2) or ''}"
                break
        else:
            at = next(i for i, line in enumerate(lines) if line.strip() == "ros__parameters:")
            lines.insert(at + 1, f"    {key}: {_yaml(value)}  # set by arm-tune")
    path.write_text("\n".join(lines) + "\n")


def write_params(settings: TuneSettings, trial: FrozenTrial, target: Path) -> Path:
    """``target``: the parameter files of ``settings.config`` with the trial's values in
    ``<controller>.yaml`` and the tuning's duration and seed in ``plant.yaml`` (so
    ``arm-experiment --config-dir target`` repeats the trial's runs); checked by reading
    it back."""
    target.mkdir(parents=True, exist_ok=True)
    for path in sorted(settings.config.glob("*.yaml")):
        shutil.copyfile(path, target / path.name)
    mine = target / f"{settings.controller}.yaml"
    if not mine.exists():  # a plugin's defaults live with the plugin
        shutil.copyfile(registry.parameter_file(settings.config, settings.controller), mine)
    overrides = overrides_from(trial.params, settings.dims)
    plant = settings.plant()
    set_parameters(mine, overrides)
    set_parameters(target / "plant.yaml", {"duration": plant.duration, "seed": plant.seed})
    read = load_controller(target, settings.controller, {})
    got = {k: getattr(read, k) for k in overrides}
    if got != overrides or load_plant(target, {}) != plant:
        raise ValueError(f"{target}: the written parameters do not read back as tuned ({got} != {overrides})")
    return target


def reproduce_command(settings: TuneSettings, params_dir: Path) -> str:
    """The ``arm-experiment`` command that repeats the best trial's runs."""
    return (f"arm-experiment --engine {settings.engine} --config-dir {params_dir} "
            f"--controllers {settings.controller} --trajectories {','.join(PAPER_TRAJECTORIES)}")


# ---------------------------------------------------------------- the summary


def _pair(values: Sequence[float]) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"


def summary(settings: TuneSettings, study: optuna.Study, best: FrozenTrial | None) -> dict[str, Any]:
    """The study's outcome, JSON-ready: counts, the best trial's parameters and numbers."""
    trials = finished(study)
    out: dict[str, Any] = {
        "study": settings.study_name, "storage": redact(settings.storage), "settings": settings.recorded(),
        "trials": {"finished": len(trials),
                   "complete": sum(t.state == TrialState.COMPLETE for t in trials),
                   "failed": sum(t.state == TrialState.FAIL for t in trials),
                   "within_bounds": sum(feasible(t) for t in trials),
                   "workers": sorted({str(t.user_attrs.get("worker", "?")) for t in trials})},
        "best": None,
    }
    if best is None:
        return out
    overrides = overrides_from(best.params, settings.dims)
    config = load_controller(settings.config, settings.controller, overrides)
    gain = config.switching_gain() if isinstance(config, SlidingModeConfig) else None
    runs = runs_of(best)
    entry: dict[str, Any] = {"trial": best.number, "value": best.value, "params": dict(best.params),
                             "overrides": {k: list(v) if isinstance(v, tuple) else v for k, v in overrides.items()},
                             "switching_gain": list(gain) if gain else None,
                             "runs": [r.as_dict() for r in runs]}
    if isinstance(settings.objective, Calibration):
        entry["cells"] = [{"cell": c.label, "ours": o, "paper": p, "ratio": r}
                          for c, o, p, r in settings.objective.ratios(settings.controller, runs)]
    out["best"] = entry
    return out


def render(data: Mapping[str, Any]) -> str:
    """The summary as text for the terminal (and docs)."""
    s = data["settings"]
    n = data["trials"]
    bounds = f", {n['within_bounds']} within bounds" if s["objective"] == "design" else ""
    lines = [f"study {data['study']}: {s['controller']}, {s['objective']}, {n['finished']} trials "
             f"({n['complete']} complete, {n['failed']} failed{bounds}), "
             f"{s['duration_s']:g} s runs, seed {s['run_seed']}, workers {', '.join(n['workers'])}"]
    best = data["best"]
    if best is None:
        lines.append("no complete trial within the bounds")
        return "\n".join(lines) + "\n"
    lines.append(f"best: trial {best['trial']}, value {best['value']:.6g}")
    for key, value in best["overrides"].items():
        lines.append(f"  {key}: {_pair(value) if isinstance(value, list) else value}")
    if best["switching_gain"]:
        lines.append(f"  switching gain k: {_pair(best['switching_gain'])} rad/s^2")
    if len(best["runs"][0]["position"]) == 2:  # the paper's arm: its two joints in columns
        lines.append(f"  {'run':10s} {'pos J1 [rad]':>13s} {'pos J2 [rad]':>13s} {'vel J1':>9s} {'vel J2':>9s} "
                     f"{'torque RMS [N m]':>17s} {'chattering [N m/s]':>19s}")
        for r in best["runs"]:
            lines.append(f"  {r['trajectory']:10s} {r['position'][0]:13.4e} {r['position'][1]:13.4e} "
                         f"{r['velocity'][0]:9.5f} {r['velocity'][1]:9.5f} {_pair(r['torque_rms']):>17s} "
                         f"{_pair(r['chattering']):>19s}")
    else:  # n joints: one line per run and quantity, the joints in order
        for r in best["runs"]:
            for key, label in (("position", "position RMSE [rad]"), ("velocity", "velocity RMSE [rad/s]"),
                               ("torque_rms", "torque RMS [N m]"), ("peak_torque", "peak |torque| [N m]"),
                               ("chattering", "chattering [N m/s]")):
                if key in r:
                    lines.append(f"  {r['trajectory']:10s} {label:22s} {_pair(r[key])}")
    for cell in best.get("cells", []):
        lines.append(f"  {cell['cell']:26s} ours {cell['ours']:.4e}  paper {cell['paper']:.4e}  "
                     f"ratio {cell['ratio']:.3f}")
    return "\n".join(lines) + "\n"


def write_summary(data: Mapping[str, Any], path: Path) -> None:
    """``path``: the summary as JSON (non-finite numbers as null)."""
    def clean(x: Any) -> Any:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    path.write_text(json.dumps(clean(dict(data)), indent=1) + "\n")


def check_positive(value: float, option: str, what: str = "a number > 0") -> float:
    """``value`` when finite and > 0, else ConfigError naming ``option``."""
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(option, f"got {value!r}; expected {what}")
    return value


def check_seed(value: int, option: str) -> int:
    """``value`` when an int64 seed >= 0, else ConfigError naming ``option``."""
    if not 0 <= value <= params.INT64_MAX:
        raise ConfigError(option, f"got {value!r}; expected an integer in [0, {params.INT64_MAX}]")
    return value
