"""arm_controller.nodes.ros_params, and the parameter callbacks of the nodes built on it.

In-process nodes on a context of their own, on a leased domain (DomainLease, LOCALHOST
discovery); parameters are set with ``node.set_parameters``, which runs the same on-set
and post-set callbacks as the ``set_parameters`` service.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from arm_controller.engines.isolation import DomainLease, apply_to_current_process, restore_env
from arm_controller.nodes import ros_params
from arm_controller.nodes.controller_node import ControllerNode
from arm_controller.nodes.plant_node import make_plant
from arm_controller.nodes.recorder_node import RecorderNode
from arm_controller.paths import config_dir
from arm_sim.params import ConfigError, param


@dataclass(frozen=True)
class Sample:
    """A config with a float range, an int, an array and a cross-field rule."""

    gain: float = field(default=1.0, metadata=param("A gain", minimum=0.0, maximum=10.0))
    count: int = field(default=3, metadata=param("A count", minimum=1, maximum=5))
    pair: tuple[float, float] = field(default=(1.0, 2.0), metadata=param("A pair", length=2))

    def validate(self) -> None:
        if self.pair[0] > self.pair[1]:
            raise ConfigError("pair", f"got {list(self.pair)}; expected pair[0] <= pair[1]")




def make_node(context: Context, overrides: dict[str, Any] | None = None) -> Node:
    given = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
    options: dict[str, Any] = {"context": context, "parameter_overrides": given}
    node = Node("sample", **options, start_parameter_services=False)
    ros_params.attach(node, options)
    return node


def set_one(node: Node, name: str, value: Any) -> Any:
    (result,) = node.set_parameters([Parameter(name, value=value)])
    return result


def test_declare_gives_descriptors_with_ranges_and_read_builds_the_config(context: Context) -> None:
    node = make_node(context, {"count": 4})
    try:
        ros_params.declare(node, Sample, {"gain": 2.0}, read_only=frozenset({"count"}))
        config = ros_params.read(node, Sample)
        assert config == Sample(gain=2.0, count=4, pair=(1.0, 2.0))
        gain = node.describe_parameter("gain")
        assert "A gain" in gain.description
        assert (gain.floating_point_range[0].from_value, gain.floating_point_range[0].to_value) == (0.0, 10.0)
        count = node.describe_parameter("count")
        assert count.read_only and count.integer_range[0].to_value == 5
        assert ros_params.values(node, Sample)["pair"] == (1.0, 2.0)
    finally:
        node.destroy_node()


def test_a_float_override_given_as_an_int_or_text_is_a_double(context: Context) -> None:
    node = make_node(context, {"gain": 2, "pair": [1, 3]})
    try:
        ros_params.declare(node, Sample)
        assert ros_params.read(node, Sample).gain == 2.0
        assert node.get_parameter("gain").type_ == Parameter.Type.DOUBLE
        assert ros_params.read(node, Sample).pair == (1.0, 3.0)
    finally:
        node.destroy_node()
    node = make_node(context, {"gain": "2.5"})
    try:
        ros_params.declare(node, Sample)
        assert ros_params.read(node, Sample).gain == 2.5
    finally:
        node.destroy_node()


def test_an_undeclared_override_is_refused_with_the_closest_name(context: Context) -> None:
    node = make_node(context, {"gian": 2.0})
    try:
        ros_params.declare(node, Sample)
        with pytest.raises(ConfigError) as info:
            ros_params.read(node, Sample)
        assert info.value.key == "gian"
        assert "gain" in str(info.value) and "node 'sample'" in str(info.value)
    finally:
        node.destroy_node()


def test_validate_on_set_refuses_changes_nothing_and_applies_only_what_changed(context: Context) -> None:
    node = make_node(context)
    applied: list[tuple[Sample, frozenset[str]]] = []
    try:
        ros_params.declare(node, Sample)
        ros_params.validate_on_set(node, Sample, lambda config, changed: applied.append((config, changed)))
        refused = set_one(node, "pair", [3.0, 2.0])  # the cross-field rule
        assert not refused.successful and "pair[0] <= pair[1]" in refused.reason
        assert ros_params.values(node, Sample)["pair"] == (1.0, 2.0) and applied == []
        assert not set_one(node, "gain", 11.0).successful  # the descriptor's range
        assert applied == []
        assert set_one(node, "use_sim_time", True).successful  # not Sample's: nothing to apply
        assert set_one(node, "gain", 1.0).successful  # the value it has: nothing to apply
        assert applied == []
        assert set_one(node, "gain", 4.0).successful
        assert applied == [(Sample(gain=4.0), frozenset({"gain"}))]
        results = node.set_parameters_atomically([Parameter("count", value=2), Parameter("pair", value=[0.0, 1.0])])
        assert results.successful
        assert applied[-1] == (Sample(gain=4.0, count=2, pair=(0.0, 1.0)), frozenset({"count", "pair"}))
    finally:
        node.destroy_node()


def test_refuse_changes_refuses_every_set(context: Context) -> None:
    node = make_node(context)
    try:
        ros_params.declare(node, Sample)
        ros_params.refuse_changes(node, "fixed")
        result = set_one(node, "gain", 2.0)
        assert not result.successful and result.reason == "fixed (gain)"
        assert node.get_parameter("gain").value == 1.0
    finally:
        node.destroy_node()


def controller(context: Context, ctype: str) -> ControllerNode:
    return ControllerNode(ctype, preload=True, context=context, start_parameter_services=False)


def test_controller_tde_delay_keeps_the_nn_weights(context: Context) -> None:
    node = controller(context, "nftsmc_arbnn")
    try:
        law = node.loop.law
        reference = node.loop.reference
        for k in range(50):  # let it learn something: the arm held away from the reference
            law.step(k * 100_000, (0.1, -0.1), reference.sample(k * 1e-4))
        learnt = law.weights()
        assert any(w != 0.0 for w in learnt)
        assert set_one(node, "tde_delay_time", 0.002).successful
        assert node.loop.law is law and law.weights() == learnt
        assert set_one(node, "tde_delay_time", 0.002).successful  # its value already: nothing to do
        assert node.loop.law is law and law.weights() == learnt
    finally:
        node.destroy_node()


def test_controller_refused_set_keeps_the_law_and_its_state(context: Context) -> None:
    node = controller(context, "pid")
    try:
        law = node.loop.law
        law.integral = (0.5, -0.25)  # type: ignore[attr-defined]
        result = set_one(node, "kp", [-1.0, 1.0])
        assert not result.successful and "kp" in result.reason
        assert node.loop.law is law and law.integral == (0.5, -0.25)  # type: ignore[attr-defined]
        assert list(node.get_parameter("kp").value) == [100.0, 100.0]
    finally:
        node.destroy_node()


def test_controller_use_sim_time_and_a_new_trajectory_keep_the_law(context: Context) -> None:
    node = controller(context, "nftsmc_arbnn")
    try:
        law, reference = node.loop.law, node.loop.reference
        assert set_one(node, "use_sim_time", True).successful
        assert node.loop.law is law and node.loop.reference is reference
        assert set_one(node, "trajectory", "aperiodic").successful
        assert node.loop.law is law and node.loop.reference is not reference
        assert node.loop.config.trajectory == "aperiodic"
    finally:
        node.destroy_node()


def test_controller_gain_change_keeps_the_law_a_structure_change_rebuilds_it(context: Context) -> None:
    node = controller(context, "nftsmc_tde")
    try:
        law, limiter = node.loop.law, node.loop.limiter
        node.loop.last_stamp = 123  # the node's history stays
        assert set_one(node, "alpha", 1.6).successful  # a gain: through the law's reconfigure hook
        assert node.loop.law is law
        assert node.loop.config.alpha == 1.6 and law.config.alpha == 1.6  # type: ignore[attr-defined]
        assert set_one(node, "tde_delay", 2).successful  # the TDE's size: a new law
        assert node.loop.law is not law and node.loop.law.config.tde_delay == 2  # type: ignore[attr-defined]
        assert node.loop.limiter is limiter and node.loop.last_stamp == 123
        law = node.loop.law
        assert set_one(node, "effort_limit", [5.0, 5.0]).successful  # the limiter only
        assert node.loop.law is law and node.loop.limiter.limits == (5.0, 5.0)
        assert set_one(node, "max_sample_gap", 0.1).successful  # the gap threshold only
        assert node.loop.law is law and node.loop._gap_ns == 100_000_000
        assert set_one(node, "tde_delay_time", 0.001).successful  # through the law's hook: the same law
        assert node.loop.law is law and law._delay_ns == 1_000_000  # type: ignore[attr-defined]
        assert law._max_age_ns == 100_000_000  # type: ignore[attr-defined]
        assert set_one(node, "tde_delay_time", 0.0).successful  # back to tde_delay samples
        assert node.loop.law is law and law._delay_ns == 0  # type: ignore[attr-defined]
    finally:
        node.destroy_node()


def test_controller_wiring_parameters_are_read_only(context: Context) -> None:
    node = controller(context, "pid")
    try:
        for name, value in (("joint_names", ["a", "b"]), ("controller_type", "nftsmc"),
                            ("qos_profile", "realtime"), ("reference_time", "first_sample")):
            assert not set_one(node, name, value).successful, name
    finally:
        node.destroy_node()


def test_plant_and_recorder_refuse_changes_at_run_time(context: Context, tmp_path: Path) -> None:
    plant = make_plant(context=context, start_parameter_services=False)
    recorder = RecorderNode(context=context, start_parameter_services=False,
                            parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))])
    try:
        result = set_one(plant, "seed", 3)
        assert not result.successful and "fixed during a run" in result.reason
        assert plant.get_parameter("seed").value == 0
        result = set_one(recorder, "expected_steps", 3)
        assert not result.successful and "fixed during a recording" in result.reason
    finally:
        plant.destroy_node()
        recorder.close()
        recorder.destroy_node()


def test_the_shared_model_file_reaches_the_plant_and_is_refused_by_the_recorder(tmp_path: Path) -> None:
    """rcl's own '/**' handling: config/model.yaml given with --params-file (the documented rule:
    it goes to the nodes that use a model; a node without one refuses it like any undeclared key)."""
    model = tmp_path / "model.yaml"
    model.write_text((config_dir() / "model.yaml").read_text().replace("m2: 0.85", "m2: 0.9"))
    with DomainLease() as lease:
        ctx = Context()
        previous = apply_to_current_process(lease)
        try:
            rclpy.init(args=["prog", "--ros-args", "--params-file", str(model)], context=ctx,
                       domain_id=lease.domain_id)
        finally:
            restore_env(previous)
        try:
            plant = make_plant(context=ctx, start_parameter_services=False)
            try:
                assert plant.config.m2 == 0.9
                ros_params.refuse_undeclared(plant)
            finally:
                plant.destroy_node()
            with pytest.raises(ConfigError) as info:
                RecorderNode(context=ctx, start_parameter_services=False,
                             parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))])
            assert "not a parameter of node 'recorder'" in str(info.value)
        finally:
            ctx.try_shutdown()


def test_node_parameters_are_what_the_controller_node_declares_besides_its_law(context: Context) -> None:
    """The registry refuses a law config field named like one of these (issue 16, item 5):
    the list must be exactly what a controller node declares beyond its law's fields."""
    from dataclasses import fields

    from arm_controller.controllers import registry
    from arm_controller.controllers.node_config import node_parameters

    node = controller(context, "pid")
    try:
        law = {f.name for f in fields(registry.config_class("pid"))}
        assert set(node._parameters) - law == set(node_parameters())
    finally:
        node.destroy_node()
    bare = rclpy.create_node("bare", context=context, start_parameter_services=False)
    try:  # what rclpy declares on every node
        assert set(bare._parameters) == ros_params.BUILTIN_PARAMETERS
    finally:
        bare.destroy_node()


# --- what a node was given, and -p rules that did not take (rcl's precedence) -------------

@pytest.fixture
def init_with(tmp_path: Path) -> Iterator[Callable[[list[str]], Context]]:
    """rclpy contexts initialised with the given command line, on a leased domain; shut down after."""
    contexts: list[Context] = []
    with DomainLease() as lease:
        def make(args: list[str]) -> Context:
            ctx = Context()
            previous = apply_to_current_process(lease)
            try:
                rclpy.init(context=ctx, args=args, domain_id=lease.domain_id)
            finally:
                restore_env(previous)
            ros_params.record_command_line(ctx, args)
            contexts.append(ctx)
            return ctx
        try:
            yield make
        finally:
            for ctx in contexts:
                ctx.try_shutdown()


def test_overrides_come_from_rcl_and_the_constructor_through_public_api(init_with, tmp_path: Path) -> None:
    (tmp_path / "s.yaml").write_text("sample:\n  ros__parameters:\n    pair: [1.0, 4.0]\nother:\n"
                                     "  ros__parameters:\n    gain: 9.0\n")
    ctx = init_with(["x", "--ros-args", "-p", "gain:=3.0", "--params-file", str(tmp_path / "s.yaml")])
    given = ros_params.overrides("sample", {"context": ctx, "parameter_overrides": [Parameter("count", value=2)]})
    assert given == {"gain": 3.0, "pair": [1.0, 4.0], "count": 2}  # not 'other''s section, no rclpy builtins
    node = Node("sample", context=ctx, start_parameter_services=False)
    try:  # a node never attached is probed with its name, namespace and context
        assert ros_params.given(node) == {"gain": 3.0, "pair": [1.0, 4.0]}
    finally:
        node.destroy_node()


def _sample_node(ctx: Context) -> Node:
    options = {"context": ctx}
    node = Node("sample", **options, start_parameter_services=False)
    ros_params.attach(node, options)
    ros_params.declare(node, Sample)
    return node


def test_a_p_rule_beaten_by_the_nodes_file_section_is_refused_naming_the_rule_that_takes(
        init_with, tmp_path: Path) -> None:
    (tmp_path / "all.yaml").write_text("/**:\n  ros__parameters:\n    count: 2\n")
    (tmp_path / "sample.yaml").write_text("sample:\n  ros__parameters:\n    gain: 5.0\n")
    files = ["--params-file", str(tmp_path / "all.yaml"), "--params-file", str(tmp_path / "sample.yaml")]
    node = _sample_node(init_with(["x", "--ros-args", *files, "-p", "gain:=2.0"]))
    try:
        assert node.get_parameter("gain").value == 5.0  # rcl: the node's section came after the /** one
        with pytest.raises(ConfigError) as caught:
            ros_params.read(node, Sample)
    finally:
        node.destroy_node()
    text = str(caught.value)
    assert text.startswith("node 'sample': parameter 'gain': -p gain:=2.0 did not take: the node has 5.0"), text
    assert "give -p sample:gain:=2.0 instead" in text, text
    for rule, gain in (("sample:gain:=2.0", 2.0), ("gain:=5", 5.0)):  # the fix; a rule that agrees
        node = _sample_node(init_with(["x", "--ros-args", *files, "-p", rule]))
        try:
            assert ros_params.read(node, Sample).gain == gain
        finally:
            node.destroy_node()
    node = _sample_node(init_with(["x", "--ros-args", "--params-file", str(tmp_path / "sample.yaml"),
                                   "-p", "gain:=2.0"]))
    try:  # without a /** file first, the rule for every node comes last and takes
        assert ros_params.read(node, Sample).gain == 2.0
    finally:
        node.destroy_node()


def test_a_controller_of_three_joints_takes_its_joints_for_the_node_parameters(context: Context) -> None:
    """The three-link arm's law as a node: command_joints and effort_limit default to its three joints; an
    effort_limit for another number of joints is refused, at start and when set at run time."""
    from arm_controller.controllers import registry
    from arm_sim import params
    from arm_sim.dynamics import ArmParameters

    path = config_dir() / "arms" / "three_link" / "nftsmc.yaml"
    values = params.read_node_file(path, "controller", registry.config_class("nftsmc"), ArmParameters)
    overrides = [Parameter(k, value=list(v) if isinstance(v, tuple) else v) for k, v in values.items()]
    node = ControllerNode("nftsmc", context=context, start_parameter_services=False, parameter_overrides=overrides)
    try:
        names = ["joint1", "joint2", "joint3"]
        assert list(node.get_parameter("command_joints").value) == names
        assert list(node.get_parameter("effort_limit").value) == [0.0, 0.0, 0.0]
        assert node.loop is not None and node.loop.n == 3
        (refused,) = node.set_parameters([Parameter("effort_limit", value=[5.0, 5.0])])
        assert not refused.successful and "parameter 'effort_limit': got 2 values" in refused.reason
        (taken,) = node.set_parameters([Parameter("effort_limit", value=[5.0, 5.0, 1.0])])
        assert taken.successful and node.loop.limiter.limits == (5.0, 5.0, 1.0)
    finally:
        node.destroy_node()
    with pytest.raises(ConfigError, match=r"parameter 'effort_limit': got 2 values \[5.0, 5.0\]; expected one per "
                                          "joint"):
        ControllerNode("nftsmc", context=context, start_parameter_services=False,
                       parameter_overrides=[*overrides, Parameter("effort_limit", value=[5.0, 5.0])]).destroy_node()
