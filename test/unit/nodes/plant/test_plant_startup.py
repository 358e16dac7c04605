"""The plant's start-up and exclusive-graph check (arm_controller.nodes.plant.startup), without ROS."""

from __future__ import annotations

from arm_controller.nodes.plant.startup import (
    GRAPH_CHECK_PERIOD,
    MATCH_SETTLE,
    START,
    WAIT,
    GraphCheck,
    StartupGate,
    foreign,
    own_nodes,
    qualified,
    warmed_plant,
)
from arm_sim.plant import ArmPlant, PlantConfig


def test_names_are_qualified_in_the_namespace() -> None:
    assert qualified("plant", "/arm") == "/arm/plant"
    assert qualified("plant", "/") == "/plant"
    assert qualified("/other/recorder", "/arm") == "/other/recorder"
    assert own_nodes(" plant, controller ,,/x/recorder", "/arm") == {"/arm/plant", "/arm/controller", "/x/recorder"}
    assert own_nodes("", "/arm") == frozenset()


def test_a_foreign_node_or_a_second_commander_is_named_with_the_domain() -> None:
    own = own_nodes("plant,controller,recorder", "/")
    found = [("plant", "/"), ("controller", "/"), ("recorder", "/")]
    assert foreign(own, found, [], 7) == ""
    message = foreign(own, [*found, ("talker", "/demo"), ("listener", "/")], [], 7)
    assert message == ("foreign node(s) /demo/talker, /listener on ROS_DOMAIN_ID 7: another graph or a "
                       "user's node shares this run's domain")
    extra = "2 publishers on /robot_joint_commands (expected 1)"
    assert foreign(own, found, [extra], 7).startswith(extra + " on ROS_DOMAIN_ID 7")
    # No graph_nodes: not an exclusive graph, nothing is foreign.
    assert foreign(frozenset(), [("talker", "/")], [extra], 7) == ""


def test_the_graph_check_is_due_every_period_and_always_when_final() -> None:
    check = GraphCheck()
    assert check.due(10.0)
    assert not check.due(10.0 + GRAPH_CHECK_PERIOD / 2)
    assert check.due(10.0 + GRAPH_CHECK_PERIOD / 2, final=True)
    assert not check.due(10.0 + GRAPH_CHECK_PERIOD)  # the final one scheduled the next anew
    assert check.due(10.0 + 1.6 * GRAPH_CHECK_PERIOD)
    check.now_due()
    assert check.due(10.0 + 1.7 * GRAPH_CHECK_PERIOD)


def gate() -> StartupGate:
    return StartupGate(2, 5.0, created=100.0, state_topic="/joint_states", command_topics="/robot_joint_commands")


def test_the_run_starts_once_matched_for_the_settle_time() -> None:
    g = gate()
    assert g.poll(100.1, subscribers=1, commanders=1) == WAIT
    assert g.poll(100.2, subscribers=2, commanders=0) == WAIT
    assert g.poll(100.3, subscribers=2, commanders=1) == WAIT  # matched: settling
    assert g.poll(100.3 + MATCH_SETTLE / 2, subscribers=2, commanders=1) == WAIT
    assert g.poll(100.3 + 1.01 * MATCH_SETTLE, subscribers=2, commanders=1) == START


def test_losing_the_match_or_a_blocker_restarts_the_settle_time() -> None:
    g = gate()
    assert g.poll(100.0, 2, 1) == WAIT
    assert g.poll(100.0 + MATCH_SETTLE / 2, 2, 1, "no ready recorder") == WAIT
    assert g.poll(100.0 + MATCH_SETTLE, 2, 1) == WAIT  # matched again from here
    assert g.poll(100.0 + 1.99 * MATCH_SETTLE, 2, 1) == WAIT
    assert g.poll(100.0 + 2.01 * MATCH_SETTLE, 2, 1) == START


def test_start_up_times_out_naming_what_is_missing() -> None:
    g = gate()
    assert g.poll(105.0, 1, 0) == WAIT
    assert g.poll(105.01, 1, 0) == ("no controller after 5 s (1 subscriber(s) on /joint_states, 0 publisher(s) on "
                                    "/robot_joint_commands)")
    assert g.poll(105.02, 2, 1, "no ready recorder").endswith(", no ready recorder)")


def test_the_warmed_plant_is_a_fresh_plant() -> None:
    config = PlantConfig(duration=0.01)
    warm, fresh = warmed_plant(config), ArmPlant(config)
    assert warm.step_index == 0
    for effort in ((0.5, -0.5), (1.0, 0.0), (0.0, 0.0)):
        warm.step(effort)
        fresh.step(effort)
        assert tuple(warm.state) == tuple(fresh.state)
