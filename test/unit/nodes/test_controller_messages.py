"""The controller node's codecs (arm_controller.nodes.controller_messages): a step's command and /controller_state."""

from __future__ import annotations

import pytest

from arm_controller.controllers.node_config import ControllerNodeConfig
from arm_controller.engines.experiment import load_controller
from arm_controller.nodes.control_loop import ControlLoop, Step
from arm_controller.nodes.controller_messages import ControllerMessages
from arm_controller.paths import config_dir
from arm_controller.wire.cdr import (
    CONTROLLER_STATE,
    JOINT_STATE,
    CdrError,
    Float64MultiArrayCodec,
    JointStateCodec,
    decode,
    encode,
)

NAMES = ("joint1", "joint2")


def _step(ctype: str = "nftsmc_arbnn", **node: object) -> tuple[ControlLoop, Step, ControllerMessages]:
    config = load_controller(config_dir(), ctype, {})
    node_config = ControllerNodeConfig(**node)  # type: ignore[arg-type]
    loop = ControlLoop(config, node_config, print, print)
    loop.answer(0, NAMES, (0.1, 0.4))
    step = loop.answer(100_000, NAMES, (0.11, 0.41))
    assert isinstance(step, Step)
    return loop, step, ControllerMessages(ctype, NAMES, loop.law.term_names, node_config)


def test_the_command_is_a_joint_state_stamped_with_the_state_answered() -> None:
    _, step, messages = _step()
    assert not messages.arrays
    msg = JointStateCodec(NAMES).decode(messages.command(step))
    assert msg["stamp"] == 100_000 and tuple(msg["effort"]) == step.effort and tuple(msg["name"]) == NAMES
    # The precompiled layout gives the general encoder's bytes.
    assert messages.command(step) == encode(JOINT_STATE, {"stamp": 100_000, "name": NAMES, "effort": step.effort})


def test_the_effort_controller_command_is_an_array_in_command_joints_order() -> None:
    _, step, messages = _step(command_interface="effort_controller", command_joints=("joint2", "joint1"))
    assert messages.arrays
    data = Float64MultiArrayCodec(2).decode(messages.command(step))["data"]
    assert tuple(data) == (step.effort[1], step.effort[0])


def test_the_controller_state_holds_the_step() -> None:
    loop, step, messages = _step()
    msg = decode(CONTROLLER_STATE, messages.controller_state(step, loop.law))
    assert msg["stamp"] == 100_000 and msg["step"] == 1 and msg["controller_type"] == "nftsmc_arbnn"
    assert tuple(msg["position"]) == (0.11, 0.41) and tuple(msg["effort"]) == step.effort
    assert tuple(msg["error"]) == pytest.approx([q - r for q, r in zip(step.position, step.reference.position,
                                                                        strict=True)])
    assert tuple(msg["velocity_error"]) == pytest.approx(
        [v - r for v, r in zip(step.output.velocity, step.reference.velocity, strict=True)])
    assert tuple(msg["term_names"]) == tuple(loop.law.term_names) and tuple(msg["terms"]) == tuple(step.output.terms)
    assert tuple(msg["nn_weights"]) == tuple(loop.law.weights()) and msg["nn_weight_norm"] == loop.law.weight_norm()


def test_decode_raises_cdr_error_for_bytes_that_are_no_joint_state() -> None:
    _, _, messages = _step("pid")
    with pytest.raises(CdrError):
        messages.decode(b"\x00\x01\x00\x00\xff")
