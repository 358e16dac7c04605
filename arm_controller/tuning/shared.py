"""What keeps one study honest when drivers share it, stop, die and resume.

- :class:`TrialSeededSampler`: optuna's TPE sampler whose random stream for trial *n* is
  seeded by ``(seed, n)``. Trial numbers are handed out by the storage, once each, so a
  lone driver repeats itself for one seed, while a resumed study, or a second driver on
  it, draws new parameters instead of replaying the first trials' (one sampler seeded
  once per driver did exactly that).
- :class:`Heartbeat`: a thread that stamps this driver's running trials every
  ``interval`` seconds (user attribute ``heartbeat``: the time and the interval), and
  :func:`fail_stale`, which fails a running trial whose stamp is older than
  :data:`GRACE_BEATS` of its driver's intervals: the trial of a driver that was killed
  (SIGKILL, a lost machine) would otherwise stay ``RUNNING`` for ever. The same for every
  storage (optuna's own heartbeat exists for RDB storages only, and leaves a trial that
  never beat running); the clocks of machines sharing a study must agree to within the
  grace period (NTP does).
- :func:`duplicate_of`: the trial that already holds a trial's parameter set (complete,
  running, or failed with its runs recorded), so that no set is evaluated twice.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Sequence
from types import TracebackType
from typing import Any

import numpy as np
import optuna
from optuna.distributions import BaseDistribution
from optuna.samplers import BaseSampler, TPESampler
from optuna.trial import FrozenTrial, TrialState

from arm_controller.signals import HANDLED_SIGNALS

__all__ = ["GRACE_BEATS", "HEARTBEAT_S", "Heartbeat", "TrialSeededSampler", "duplicate_of", "fail_stale",
           "trial_seed"]

HEARTBEAT_S = 10.0  # default interval of the heartbeat (--heartbeat)
GRACE_BEATS = 6  # missed beats before a running trial counts as its driver's death
HEARTBEAT_ATTR = "heartbeat"


def trial_seed(seed: int, number: int) -> int:
    """The sampler's seed for trial ``number`` of a study tuned with ``seed``."""
    return int(np.random.SeedSequence([seed, number]).generate_state(1)[0])


class TrialSeededSampler(BaseSampler):
    """TPE (optuna's defaults) with the random stream of trial n seeded by ``trial_seed(seed, n)``."""

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self._live: dict[int, TPESampler] = {}  # trial number -> its sampler, until told

    def _for(self, trial: FrozenTrial) -> TPESampler:
        sampler = self._live.get(trial.number)
        if sampler is None:
            sampler = self._live[trial.number] = TPESampler(seed=trial_seed(self.seed, trial.number))
        return sampler

    def infer_relative_search_space(self, study: optuna.Study, trial: FrozenTrial) -> dict[str, BaseDistribution]:
        """TPE's."""
        return self._for(trial).infer_relative_search_space(study, trial)

    def sample_relative(self, study: optuna.Study, trial: FrozenTrial,
                        search_space: dict[str, BaseDistribution]) -> dict[str, Any]:
        """TPE's, from the trial's own stream."""
        return self._for(trial).sample_relative(study, trial, search_space)

    def sample_independent(self, study: optuna.Study, trial: FrozenTrial, param_name: str,
                           param_distribution: BaseDistribution) -> Any:
        """TPE's, from the trial's own stream."""
        return self._for(trial).sample_independent(study, trial, param_name, param_distribution)

    def before_trial(self, study: optuna.Study, trial: FrozenTrial) -> None:
        """TPE's."""
        self._for(trial).before_trial(study, trial)

    def after_trial(self, study: optuna.Study, trial: FrozenTrial, state: TrialState,
                    values: Sequence[float] | None) -> None:
        """TPE's; the trial's sampler is dropped."""
        self._for(trial).after_trial(study, trial, state, values)
        self._live.pop(trial.number, None)

    def reseed_rng(self) -> None:
        """Nothing: the streams are seeded by trial (optuna calls this in forked workers only)."""


def holds_parameters(trial: FrozenTrial) -> bool:
    """Whether ``trial``'s parameter set counts as tried: complete, running (someone is at
    it), pruned, or failed by its own runs (a law diverged or raised: its ``error``). A trial
    failed otherwise does not: an interrupt, a lost cluster, a duplicate, or a dead driver,
    even one killed after it recorded the runs and before it told the value (SIGKILL
    between the two storage calls: the runs are there, the value never counted)."""
    if trial.state == TrialState.FAIL:
        return "error" in trial.user_attrs
    return trial.state in (TrialState.COMPLETE, TrialState.RUNNING, TrialState.WAITING, TrialState.PRUNED)


def duplicate_of(study: optuna.Study, trial: optuna.Trial) -> int | None:
    """The number of another trial of ``study`` that holds ``trial``'s parameters (None: none does)."""
    params = trial.params
    for other in study.get_trials(deepcopy=False):
        if other.number != trial.number and other.params == params and holds_parameters(other):
            return other.number
    return None


def _stamp(trial: optuna.Trial, interval: float) -> None:
    trial.set_user_attr(HEARTBEAT_ATTR, {"at": time.time(), "every": interval})


def fail_stale(study: optuna.Study, interval: float, own: Sequence[int] = ()) -> list[FrozenTrial]:
    """Fail each running trial (other than the numbers in ``own``) whose driver has not
    beaten for :data:`GRACE_BEATS` of its intervals (a trial without a stamp: since it
    started, ``interval`` being the driver's); returns the trials failed here."""
    failed = []
    now = time.time()
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if t.number in own:
            continue
        beat = t.user_attrs.get(HEARTBEAT_ATTR)
        if isinstance(beat, dict):
            at, every = float(beat.get("at", 0.0)), float(beat.get("every", interval))
        else:
            at, every = (t.datetime_start.timestamp() if t.datetime_start else 0.0), interval
        if now - at > GRACE_BEATS * every:
            with contextlib.suppress(Exception):  # told meanwhile (its driver lives) or failed by another driver
                study.tell(t.number, state=TrialState.FAIL)
                failed.append(t)
    return failed


class Heartbeat:
    """Stamps the trials :meth:`add` ed (until :meth:`drop` ped) every ``interval`` seconds, from
    a daemon thread, while the ``with`` block runs."""

    def __init__(self, interval: float) -> None:
        self.interval = interval
        self._trials: dict[int, optuna.Trial] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="arm-tune-heartbeat", daemon=True)

    @property
    def numbers(self) -> list[int]:
        """The trials beating."""
        with self._lock:
            return list(self._trials)

    def add(self, trial: optuna.Trial) -> None:
        """Beat for ``trial`` from now (the first stamp at once)."""
        _stamp(trial, self.interval)
        with self._lock:
            self._trials[trial.number] = trial

    def drop(self, trial: optuna.Trial) -> None:
        """No more beats for ``trial`` (told)."""
        with self._lock:
            self._trials.pop(trial.number, None)

    def _run(self) -> None:
        signal.pthread_sigmask(signal.SIG_BLOCK, HANDLED_SIGNALS)  # the tool's signals are the main thread's
        while not self._stop.wait(self.interval):
            with self._lock:
                trials = list(self._trials.values())
            for trial in trials:
                with contextlib.suppress(Exception):  # told meanwhile, or the storage busy: the next beat
                    _stamp(trial, self.interval)

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
