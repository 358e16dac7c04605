"""The controller node's work without ROS (arm_controller.nodes.control_loop): checks, reference, law, limits."""

from __future__ import annotations

import dataclasses
import math

import pytest

from arm_controller.controllers import registry
from arm_controller.controllers.node_config import ControllerNodeConfig, joint_defaults, node_parameters
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.joint_trajectory import parse_trajectory
from arm_controller.nodes.control_loop import RESEND, ControlLoop, Step
from arm_controller.paths import config_dir
from arm_sim.params import ConfigError
from arm_sim.plant import PlantConfig

DT = 100_000
NAMES = ("joint1", "joint2")


class Lines:
    def __init__(self) -> None:
        self.warnings: list[str] = []
        self.infos: list[str] = []


def make(ctype: str = "nftsmc_tde", **node: object) -> tuple[ControlLoop, Lines]:
    lines = Lines()
    loop = ControlLoop(load_controller(config_dir(), ctype, {}), ControllerNodeConfig(**node),  # type: ignore[arg-type]
                       lines.warnings.append, lines.infos.append)
    return loop, lines


def test_the_node_parameters_include_the_lifecycle_and_reference_ones() -> None:
    fields = {f.name for f in dataclasses.fields(ControllerNodeConfig)}
    assert {"reference", "standby", "bumpless_time", "autostart"} <= fields <= set(node_parameters())
    for ctype in registry.controller_types():  # no law's config field is one of the node's
        assert not fields & {f.name for f in dataclasses.fields(registry.config_class(ctype))}, ctype


@pytest.mark.parametrize("ctype", ["pid", "nftsmc_arbnn"])
def test_answers_are_the_in_process_engines(ctype: str) -> None:
    # The loop stepped on the in-process engine's states gives its commands, bit for bit.
    config = load_controller(config_dir(), ctype, {})
    run = run_inprocess(dataclasses.replace(PlantConfig(), duration=0.01), config)
    loop, _ = make(ctype)
    for k in range(run.steps):
        step = loop.answer(k * DT, NAMES, tuple(run.signals["position"][k]))
        assert isinstance(step, Step)
        assert step.effort == tuple(run.signals["effort"][k]), k
        assert step.step == k
    assert loop.answered == run.steps


def test_a_re_sent_state_is_answered_again_an_older_one_refused() -> None:
    loop, lines = make()
    assert isinstance(loop.answer(0, NAMES, (0.0, 0.5)), Step)
    assert isinstance(loop.answer(DT, NAMES, (0.0, 0.5)), Step)
    assert loop.answer(DT, NAMES, (0.0, 0.5)) is RESEND
    assert loop.answer(0, NAMES, (0.0, 0.5)) is None
    assert loop.refusals.counts == {"out_of_order": 1} and "out_of_order" in lines.warnings[-1]


@pytest.mark.parametrize(("names", "position", "reason"), [
    (("a", "b"), (0.0, 0.0), "unknown_joint"),
    (NAMES, (0.0,), "wrong_length"),
    (NAMES, (math.nan, 0.0), "non_finite"),
])
def test_bad_states_are_refused_and_counted(names, position, reason) -> None:
    loop, _ = make()
    assert loop.answer(0, names, position) is None
    assert loop.refusals.counts == {reason: 1}
    assert f"refused 1 ({reason} 1)" in loop.summary()


def test_joints_are_matched_by_name() -> None:
    a, _ = make("pid")
    b, _ = make("pid")
    sa = a.answer(0, ("joint2", "joint1", "extra"), (0.5, 0.1, 9.0))
    sb = b.answer(0, NAMES, (0.1, 0.5))
    assert isinstance(sa, Step) and isinstance(sb, Step) and sa.effort == sb.effort and sa.position == (0.1, 0.5)


def test_a_gap_resets_the_estimators_and_is_counted() -> None:
    loop, _ = make(max_sample_gap=0.01)
    loop.answer(0, NAMES, (0.0, 0.5))
    step = loop.answer(round(0.02e9), NAMES, (0.0, 0.5))
    assert isinstance(step, Step) and loop.gaps == 1 and "gap reset" in loop.summary()
    assert step.output.dt == 0.0  # the differentiator starts over


def test_the_effort_limit_clamps_and_counts() -> None:
    loop, _ = make(effort_limit=(0.001, 0.001))
    step = loop.answer(0, NAMES, (0.3, -0.2))
    assert isinstance(step, Step) and max(abs(u) for u in step.effort) <= 0.001
    assert loop.limiter.clamped == 1


def test_reset_starts_afresh_but_keeps_the_counters() -> None:
    loop, _ = make("pid")
    first = loop.answer(0, NAMES, (0.1, 0.4))
    loop.answer(DT, NAMES, (0.12, 0.4))
    loop.reset()
    again = loop.answer(0, NAMES, (0.1, 0.4))  # stamp 0 again: not refused after a reset
    assert isinstance(first, Step) and isinstance(again, Step)
    assert again.effort == first.effort and again.output.dt == 0.0
    assert loop.answered == 3


def test_a_planner_reference_is_followed_and_bad_ones_counted() -> None:
    loop, lines = make("pid", reference="topic", max_sample_gap=0.0)
    held = loop.answer(0, NAMES, (0.1, 0.2))
    assert isinstance(held, Step) and held.reference.position == (0.1, 0.2)  # held until a trajectory
    loop.follow(parse_trajectory(NAMES, NAMES, 0, (round(1e9),), [[1.1, 0.2]], [[]], [[]]))
    loop.refuse_trajectory("unknown_joint", "joint_names ['x']")
    step = loop.answer(round(0.5e9), NAMES, (0.1, 0.2))  # linear from (0.1, 0.2) at 0.5 s to (1.1, 0.2) at 1.5 s
    assert isinstance(step, Step) and step.reference.position == (0.1, 0.2)
    step = loop.answer(round(1.0e9), NAMES, (0.1, 0.2))
    assert isinstance(step, Step) and step.reference.position == pytest.approx((0.6, 0.2))
    assert "1 trajectory(ies) followed, 1 refused (unknown_joint 1)" in loop.summary()
    assert lines.warnings == ["refused trajectory #1 (unknown_joint): joint_names ['x']"]


def test_command_joints_must_be_the_joints() -> None:
    with pytest.raises(ConfigError, match="command_joints"):
        make(command_joints=("joint1", "elbow"))


def _switch_run(hot: bool, switch_step: int = 3000, steps: int = 3500) -> list[tuple[float, ...]]:
    """PID commands the arm (in process), NFTSMC+TDE+ARBNN takes over at ``switch_step``: the efforts sent."""
    from arm_controller.engines.inprocess import start_on_reference
    from arm_sim.plant import ArmPlant

    plant = ArmPlant(start_on_reference(PlantConfig(), "periodic"))
    old, _ = make("pid")
    new, _ = make("nftsmc_arbnn", standby="hot" if hot else "cold")
    new.standby()
    sent: list[tuple[float, ...]] = []
    for k in range(steps):
        stamp = k * DT
        q = tuple(plant.state[:2])
        if k < switch_step:
            step = old.answer(stamp, NAMES, q)
            assert isinstance(step, Step)
            if hot:
                new.shadow_state(stamp, NAMES, q)
                new.shadow_command(stamp, step.effort)
        else:
            if k == switch_step:
                if new.shadowing:
                    assert new.take_over() == []  # every state had its command
                else:
                    new.reset()
            step = new.answer(stamp, NAMES, q)
            assert isinstance(step, Step)
        sent.append(step.effort)
        plant.step(step.effort)  # type: ignore[arg-type]
    return sent


def test_a_hot_take_over_is_bumpless_a_cold_one_is_not() -> None:
    k = 3000
    hot, cold = _switch_run(True, k), _switch_run(False, k)
    assert hot[:k] == cold[:k]
    # The commands' largest step-to-step change in the 10 ms before the switch.
    pairs = zip(hot[k - 100:k - 1], hot[k - 99:k], strict=True)
    before = max(abs(a - b) for u, w in pairs for a, b in zip(u, w, strict=True))
    jump_hot = max(abs(a - b) for a, b in zip(hot[k], hot[k - 1], strict=True))
    jump_cold = max(abs(a - b) for a, b in zip(cold[k], cold[k - 1], strict=True))
    # Measured: 0.008 N m hot (about twice the largest one-step change before), 2.8 N m cold.
    assert jump_hot <= 5.0 * before, (jump_hot, before)
    assert jump_cold > 100.0 * jump_hot, (jump_cold, jump_hot)


def test_on_three_joints_the_node_parameters_default_to_the_laws_joints() -> None:
    """A law of the three-link arm: command_joints and effort_limit default to its joints, the states of
    three joints are answered as in process, and a state of two joints is refused, counted and logged."""
    arm = config_dir() / "arms" / "three_link"
    config = load_controller(arm, "nftsmc", {})
    names = config.joint_names
    assert len(names) == 3
    with pytest.raises(ConfigError, match=r"parameter 'command_joints': got \['joint1', 'joint2'\]"):
        ControlLoop(config, ControllerNodeConfig(), print, print)
    node = ControllerNodeConfig(**joint_defaults(names))  # type: ignore[arg-type]
    assert node.command_joints == names and node.effort_limit == (0.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match=r"parameter 'effort_limit': got 2 values \[5.0, 5.0\]; expected one per "
                                          r"joint of joint_names \['joint1', 'joint2', 'joint3'\]"):
        dataclasses.replace(node, effort_limit=(5.0, 5.0)).check_joints(names)
    lines = Lines()
    loop = ControlLoop(config, node, lines.warnings.append, lines.infos.append)
    run = run_inprocess(load_plant(arm, {"duration": 0.005}), config)
    for k in range(run.steps):
        step = loop.answer(k * DT, names, tuple(run.signals["position"][k]))
        assert isinstance(step, Step) and step.effort == tuple(run.signals["effort"][k]), k
    assert loop.answer(run.steps * DT, names, (0.0, 0.0)) is None  # the paper's two joints' state
    assert loop.refusals.counts == {"wrong_length": 1} and "2 positions for 3 joints" in lines.warnings[-1]
