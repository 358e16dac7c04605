"""Switching laws while the arm moves: the schedule and what a run did at each switch (no ROS).

A schedule is ``law:time,law:time,...`` (``arm-experiment --switch pid:0,nftsmc_arbnn:3.0``):
the first law from t = 0, each next one from its sim time on. Each law runs as a
controller node of its own, named :func:`node_name`, all in hot standby
(:class:`~arm_controller.nodes.control_loop.ControlLoop`); the switcher node deactivates the one
in command and activates the next (lifecycle transitions) once the states reach the
switch time, and the plant's lockstep waits for the command in between, so no sample goes
unanswered. :func:`switch_report` reads back which law commanded each step and the jump
of the torque at each change.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from arm_controller import wire
from arm_controller.bags.read import read_raw
from arm_controller.wire.cdr import CONTROLLER_STATE, decode
from arm_sim.params import ConfigError

__all__ = ["Switch", "SwitchReport", "SwitchRun", "node_name", "parse_switch", "read_switch_run", "switch_report"]


@dataclass(frozen=True)
class Switch:
    """``law`` commands from ``time_s`` (sim time) on."""

    law: str
    time_s: float


def node_name(law: str) -> str:
    """The controller node running ``law`` in a switching run."""
    return f"controller_{law}"


def parse_switch(text: str, laws: Sequence[str], option: str = "--switch") -> tuple[Switch, ...]:
    """``pid:0,nftsmc_arbnn:3.0`` as switches; ConfigError naming ``option`` unless the laws are among
    ``laws``, the first at time 0, the times finite and increasing, and no law follows itself."""
    switches: list[Switch] = []
    for item in (part.strip() for part in text.split(",")):
        law, sep, time_text = item.partition(":")
        law = law.strip()
        try:
            time_s = float(time_text)
        except ValueError:
            time_s = math.nan
        if not sep or not math.isfinite(time_s):
            raise ConfigError(option, f"got {item!r}; expected LAW:TIME (e.g. pid:0,nftsmc_arbnn:3.0)")
        if law not in laws:
            raise ConfigError(option, f"unknown law {law!r}; expected one of {', '.join(laws)}")
        if switches and time_s <= switches[-1].time_s:
            raise ConfigError(option, f"{item}: switch times must increase (after {switches[-1].time_s:g} s)")
        if switches and law == switches[-1].law:
            raise ConfigError(option, f"{item}: {law} already commands from {switches[-1].time_s:g} s")
        switches.append(Switch(law, time_s))
    if len(switches) < 2 or switches[0].time_s != 0.0:
        raise ConfigError(option, f"got {text!r}; expected a first law at 0 and at least one switch "
                                  "(e.g. pid:0,nftsmc_arbnn:3.0)")
    return tuple(switches)


@dataclass(frozen=True)
class SwitchReport:
    """At each change of the law in command: the step, its sim time, the laws, the torque jump [N m]."""

    step: int
    time_s: float
    before: str
    after: str
    jump: tuple[float, ...]  # |U_k - U_{k-1}| per joint
    typical: float  # the largest one-step change of any joint in the 100 steps before


def switch_report(laws: Sequence[str], stamps: npt.NDArray[np.int64],
                  effort: npt.NDArray[np.float64]) -> list[SwitchReport]:
    """Where the law in command changed (``laws[k]`` commanded step k, ``effort[k]`` its torque)."""
    out = []
    for k in range(1, len(laws)):
        if laws[k] != laws[k - 1]:
            before = np.abs(np.diff(effort[max(0, k - 100):k], axis=0))
            out.append(SwitchReport(
                k, float(stamps[k]) * 1e-9, laws[k - 1], laws[k],
                tuple(float(x) for x in np.abs(effort[k] - effort[k - 1])),
                float(before.max()) if before.size else 0.0))
    return out


@dataclass(frozen=True)
class SwitchRun:
    """A switching run as its bag holds it: per step, the law in command and what it sent and tracked."""

    laws: tuple[str, ...]
    stamps: npt.NDArray[np.int64]
    effort: npt.NDArray[np.float64]  # (steps, joints), U as commanded
    position: npt.NDArray[np.float64]
    reference_position: npt.NDArray[np.float64]

    @property
    def position_rmse(self) -> tuple[float, ...]:
        """RMSE of q - qd per joint over the whole run [rad]."""
        e = self.position - self.reference_position
        return tuple(float(x) for x in np.sqrt(np.mean(e * e, axis=0)))

    def reports(self) -> list[SwitchReport]:
        """What happened at each switch (:func:`switch_report`)."""
        return switch_report(self.laws, self.stamps, self.effort)


def read_switch_run(bag: Path) -> SwitchRun:
    """The ``/controller_state`` of a switching run (several laws: each message decoded on its own)."""
    raw = read_raw(bag, (wire.CONTROLLER_STATE,))[wire.CONTROLLER_STATE]
    msgs = [decode(CONTROLLER_STATE, r) for r in raw]
    return SwitchRun(
        tuple(str(m["controller_type"]) for m in msgs),
        np.array([m["stamp"] for m in msgs], dtype=np.int64),
        np.array([m["effort"] for m in msgs], dtype=np.float64),
        np.array([m["position"] for m in msgs], dtype=np.float64),
        np.array([m["reference_position"] for m in msgs], dtype=np.float64),
    )
