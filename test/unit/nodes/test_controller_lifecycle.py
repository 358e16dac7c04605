"""The controller node's lifecycle without ROS (arm_controller.nodes.controller_lifecycle): bytes in, bytes out."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from arm_controller import wire
from arm_controller.controllers import registry
from arm_controller.controllers.node_config import ControllerNodeConfig
from arm_controller.engines.experiment import load_controller
from arm_controller.nodes.control_loop import ControlLoop, Step
from arm_controller.nodes.controller_lifecycle import TAKE_OVER_QUIET, ControllerLifecycle, Outgoing
from arm_controller.paths import config_dir
from arm_controller.wire.cdr import CONTROLLER_STATE, JointStateCodec, decode
from arm_sim.params import ConfigError
from arm_sim.plant import ArmPlant, PlantConfig

DT = 100_000
NAMES = ("joint1", "joint2")
STATES = JointStateCodec(NAMES)


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Lines:
    def __init__(self) -> None:
        self.warnings: list[str] = []
        self.infos: list[str] = []


def make(ctype: str = "pid", configure: bool = True, **node: Any) -> tuple[ControllerLifecycle, Lines, Clock]:
    lines, clock = Lines(), Clock()
    life = ControllerLifecycle(ctype, registry.get(ctype).term_names, lines.warnings.append, lines.infos.append, clock)
    if configure:
        life.configure(load_controller(config_dir(), ctype, {}), ControllerNodeConfig(**node))
    return life, lines, clock


def state(k: int, q: tuple[float, float]) -> bytes:
    return STATES.encode(k * DT, q, (0.0, 0.0), (0.0, 0.0))


def effort_of(command: bytes) -> tuple[int, tuple[float, ...]]:
    msg = STATES.decode(command)
    return msg["stamp"], tuple(msg["effort"])


def test_unconfigured_it_answers_nothing_and_cannot_activate() -> None:
    life, _, _ = make(configure=False)
    assert life.on_state(state(0, (0.1, 0.4))) is None
    life.on_command(STATES.encode(0, (), (), (1.0, 1.0)))
    assert life.summary() is None
    with pytest.raises(RuntimeError, match="not configured"):
        life.activate()


def test_a_bad_pair_of_configs_is_a_config_error_and_leaves_it_unconfigured() -> None:
    life, _, _ = make(configure=False)
    with pytest.raises(ConfigError, match="command_joints"):
        life.configure(load_controller(config_dir(), "pid", {}), ControllerNodeConfig(command_joints=("joint1", "x")))
    assert life.loop is None


def test_active_it_answers_each_state_as_the_loop_does_with_its_controller_state() -> None:
    life, lines, _ = make("nftsmc_tde")
    assert "configured on trajectory 'periodic'" in lines.infos[-1]
    assert life.activate() == [] and life.active and "ready: active, commanding" in lines.infos[-1]
    twin = ControlLoop(load_controller(config_dir(), "nftsmc_tde", {}), ControllerNodeConfig(), print, print)
    for k, q in enumerate([(0.1, 0.4), (0.11, 0.41), (0.12, 0.43)]):
        out = life.on_state(state(k, q))
        expected = twin.answer(k * DT, NAMES, q)
        assert isinstance(out, Outgoing) and isinstance(expected, Step)
        assert effort_of(out.command) == (k * DT, expected.effort)
        data = life.controller_state(out)
        assert data is not None
        msg = decode(CONTROLLER_STATE, data)
        assert msg["controller_type"] == "nftsmc_tde" and msg["step"] == k and msg["stamp"] == k * DT
        assert tuple(msg["effort"]) == expected.effort
        assert tuple(msg["error"]) == pytest.approx([a - b for a, b in zip(q, expected.reference.position,
                                                                             strict=True)])
    assert life.summary() == "answered 3 state(s), refused 0"


def test_a_re_sent_state_gets_the_same_command_again_without_a_controller_state() -> None:
    life, _, _ = make()
    life.activate()
    first = life.on_state(state(0, (0.1, 0.4)))
    again = life.on_state(state(0, (0.1, 0.4)))
    assert first is not None and again == Outgoing(first.command, None)
    assert life.controller_state(again) is None


def test_undecodable_bytes_are_refused_and_counted() -> None:
    life, lines, _ = make()
    life.activate()
    assert life.on_state(b"\x00\x01\x00\x00garbage") is None
    assert life.loop is not None and life.loop.refusals.counts == {"undecodable": 1}
    assert "undecodable JointState" in lines.warnings[-1]


def test_inactive_it_answers_nothing_and_a_new_activation_starts_afresh() -> None:
    life, lines, _ = make()
    assert life.on_state(state(0, (0.1, 0.4))) is None  # configured, not active
    life.activate()
    first = life.on_state(state(0, (0.1, 0.4)))
    life.on_state(state(1, (0.12, 0.4)))
    life.deactivate()
    assert not life.active and lines.infos[-1] == "controller 'pid' inactive: no commands"
    assert life.on_state(state(2, (0.13, 0.4))) is None
    life.activate()  # cold: the law is reset, stamp 0 is new again
    again = life.on_state(state(0, (0.1, 0.4)))
    assert first is not None and again is not None and again.command == first.command


def _run_old_law(life: ControllerLifecycle, k_end: int) -> tuple[list[tuple[float, ...]], ArmPlant]:
    """PID commands k_end states of the arm; ``life`` (hot standby) sees every state and command but the last's."""
    from arm_controller.engines.inprocess import start_on_reference

    plant = ArmPlant(start_on_reference(PlantConfig(), "periodic"))
    old, _, _ = make("pid")
    old.activate()
    sent = []
    for k in range(k_end + 1):
        data = state(k, tuple(plant.state[:2]))  # type: ignore[arg-type]
        life.on_state(data)
        if k == k_end:
            break  # the old law is deactivated before it answers this one
        out = old.on_state(data)
        assert out is not None
        life.on_command(out.command)
        sent.append(effort_of(out.command)[1])
        plant.step(sent[-1])
    return sent, plant


def test_lockstep_hot_take_over_waits_for_the_run_then_answers_the_state_left_unanswered() -> None:
    life, lines, clock = make("nftsmc_arbnn", standby="hot")
    sent, _ = _run_old_law(life, 500)
    assert life.loop is not None and life.loop.shadowing and life.loop.answered == 0
    assert life.activate() == [] and life.taking_over
    assert "once the run waits" in lines.infos[-1]
    clock.now += TAKE_OVER_QUIET / 2
    assert life.poll_take_over() is None  # the run may still move
    clock.now += TAKE_OVER_QUIET
    out = life.poll_take_over()
    assert out is not None and len(out) == 1 and not life.taking_over
    stamp, effort = effort_of(out[0].command)
    assert stamp == 500 * DT
    assert life.poll_take_over() is None  # once
    # Bumpless: the first command continues the last one sent; the same law started cold jumps.
    cold, _, _ = make("nftsmc_arbnn")
    _, plant = _run_old_law(cold, 500)
    cold.activate()
    first = cold.on_state(state(500, tuple(plant.state[:2])))  # type: ignore[arg-type]
    assert first is not None
    jump_hot = max(abs(a - b) for a, b in zip(effort, sent[-1], strict=True))
    jump_cold = max(abs(a - b) for a, b in zip(effort_of(first.command)[1], sent[-1], strict=True))
    assert jump_hot < 0.1 * jump_cold, (jump_hot, jump_cold)


def test_a_command_or_state_while_taking_over_delays_the_take_over() -> None:
    life, _, clock = make("pid", standby="hot")
    _run_old_law(life, 20)
    life.activate()
    clock.now += TAKE_OVER_QUIET * 0.9
    life.on_state(state(21, (0.0, 0.5)))  # the run still moves: followed, not answered
    clock.now += TAKE_OVER_QUIET * 0.9
    assert life.poll_take_over() is None
    clock.now += TAKE_OVER_QUIET
    assert life.poll_take_over() is not None


def test_realtime_hot_take_over_is_at_once() -> None:
    life, lines, _ = make("pid", standby="hot", qos_profile="realtime")
    _run_old_law(life, 20)
    out = life.activate()
    assert not life.taking_over and len(out) == 1 and effort_of(out[0].command)[0] == 20 * DT
    assert lines.infos[-1] == "controller 'pid' active: takes over bumplessly"


def test_commands_of_another_law_are_ignored_while_this_one_commands() -> None:
    life, _, _ = make("pid", standby="hot")
    life.activate()
    assert life.on_state(state(0, (0.1, 0.4))) is not None
    life.on_command(STATES.encode(DT, (), (), (9.0, 9.0)))
    assert life.loop is not None and not life.loop.shadowing


class _Raising:
    term_names = ()

    def step(self, *_: object) -> None:
        raise ZeroDivisionError("inside the law")


def test_a_failing_law_ends_it_with_the_line_and_status_7(capsys: pytest.CaptureFixture[str]) -> None:
    life, _, _ = make()
    life.activate()
    assert life.loop is not None
    life.loop.law = _Raising()  # type: ignore[assignment]
    assert life.on_state(state(0, (0.1, 0.4))) is None
    assert life.done and not life.active and life.exit_code == wire.EXIT_LAW_FAILED == 7
    err = capsys.readouterr().err
    assert "ZeroDivisionError: inside the law" in err  # the traceback
    assert err.strip().splitlines()[-1].startswith(wire.LAW_FAILED)
    assert life.on_state(state(1, (0.1, 0.4))) is None  # nothing more is answered


def test_drop_logs_the_summary_and_unconfigures() -> None:
    life, lines, _ = make()
    life.activate()
    life.on_state(state(0, (0.1, 0.4)))
    life.drop()
    assert life.loop is None and not life.active and lines.infos[-1] == "answered 1 state(s), refused 0"
    assert life.on_state(state(1, (0.1, 0.4))) is None


def test_shutdown_stops_for_good() -> None:
    life, _, _ = make()
    life.activate()
    life.shutdown()
    assert life.done and life.on_state(state(0, (0.1, 0.4))) is None


def test_a_planner_trajectory_is_followed_and_a_malformed_one_refused() -> None:
    life, lines, _ = make("pid", reference="topic")
    assert "configured on the trajectories on joint_trajectory" in lines.infos[-1]
    life.activate()
    life.on_trajectory(("joint1", "elbow"), 0, [round(1e9)], [[1.0, 0.0]], [[]], [[]])
    assert "refused trajectory #1 (unknown_joint)" in lines.warnings[-1]
    life.on_trajectory(NAMES, 0, [round(1e9)], [[1.0, 0.0]], [[]], [[]])
    assert life.loop is not None and life.loop.followed == 1 and "trajectory #1 accepted" in lines.infos[-1]
    references = []
    for stamp in (0, round(1e9)):  # from the first state on (stamp 0: start now), to (1, 0) 1 s later
        out = life.on_state(STATES.encode(stamp, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)))
        data = None if out is None else life.controller_state(out)
        assert data is not None
        references.append(tuple(decode(CONTROLLER_STATE, data)["reference_position"]))
    assert references == [pytest.approx((0.0, 0.0)), pytest.approx((1.0, 0.0))]



REALTIME_NODE = {"qos_profile": "realtime", "tde_delay_time": 0.001, "max_sample_gap": 0.05,
                 "reference_time": "first_sample"}


def loaded_while_answering(ctype: str, node: dict[str, Any]) -> list[str]:
    """The compiled functions loaded (from the cache, or compiled) after configuration, while answering."""
    from numba.core.dispatcher import Dispatcher

    life, _, _ = make(ctype, **node)
    life.activate()
    plant = ArmPlant(PlantConfig())
    plant.step((0.0, 0.0))  # the plant's own code loaded before the spy
    loaded: list[str] = []
    add_overload = Dispatcher.add_overload

    def spy(self: Any, cres: Any) -> None:
        loaded.append(self.py_func.__qualname__)
        add_overload(self, cres)

    Dispatcher.add_overload = spy  # type: ignore[method-assign]
    try:
        for k in range(40):  # past a full TDE history with the delay in time (16 samples), and one gap
            stamp = (k + (100 if k >= 30 else 0)) * 1_000_000
            out = life.on_state(STATES.encode(stamp, plant.state[:2], (0.0, 0.0), (0.0, 0.0)))
            assert isinstance(out, Outgoing), k
            assert life.controller_state(out) is not None
            plant.step(STATES.decode(out.command)["effort"])
    finally:
        Dispatcher.add_overload = add_overload  # type: ignore[method-assign]
    return loaded


@pytest.mark.parametrize("node", [{}, REALTIME_NODE], ids=["lockstep", "realtime"])
@pytest.mark.parametrize("ctype", registry.controller_types())
def test_configured_it_loads_no_compiled_code_while_it_answers(ctype: str, node: dict[str, Any]) -> None:
    # Every compiled function the answers need is loaded (from the cache, else compiled) at
    # configuration: on a cold cache the reference, the weight norm and the TDE's history check
    # compiled at the first states, 0.4-0.6 s in which a realtime plant's watchdog tripped
    # (bench/realtime.py after `make setup`). In a fresh process: this one has loaded them already.
    proc = subprocess.run([sys.executable, __file__, ctype, json.dumps(node)], check=False, capture_output=True,
                          text=True, timeout=120, cwd=Path(__file__).resolve().parents[3])
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.splitlines()[-1]) == []


if __name__ == "__main__":
    print(json.dumps(loaded_while_answering(sys.argv[1], json.loads(sys.argv[2]))))
