"""LifecycleClient against fake service clients: lost answers settle on the node's state."""

from __future__ import annotations

import time
from typing import Any

import pytest
from lifecycle_msgs.msg import Transition
from rclpy.task import Future

from arm_controller.nodes.lifecycle_client import GOAL_STATE, LifecycleClient

TIMEOUT = 0.05  # s: the client's answer timeout in these tests


class FakeClient:
    """A service client whose calls the test answers (or loses) by hand."""

    def __init__(self, srv_type: Any) -> None:
        self.srv_type = srv_type
        self.calls: list[tuple[Any, Future[Any]]] = []
        self.removed: list[Future[Any]] = []

    def service_is_ready(self) -> bool:
        return True

    def call_async(self, request: Any) -> Future[Any]:
        future: Future[Any] = Future()
        self.calls.append((request, future))
        return future

    def remove_pending_request(self, future: Future[Any]) -> None:
        self.removed.append(future)

    def answer(self, index: int = -1, **fields: Any) -> None:
        response = self.srv_type.Response()
        for key, value in fields.items():
            if key == "label":
                response.current_state.label = value
            else:
                setattr(response, key, value)
        self.calls[index][1].set_result(response)


class FakeLogger:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str) -> None:
        self.warnings.append(text)


class FakeNode:
    def __init__(self) -> None:
        self.clients: dict[str, FakeClient] = {}
        self.logger = FakeLogger()

    def create_client(self, srv_type: Any, name: str) -> FakeClient:
        self.clients[name] = FakeClient(srv_type)
        return self.clients[name]

    def get_logger(self) -> FakeLogger:
        return self.logger


@pytest.fixture
def fake() -> tuple[FakeNode, LifecycleClient, FakeClient, FakeClient]:
    node = FakeNode()
    client = LifecycleClient(node, "/law", answer_timeout=TIMEOUT)  # type: ignore[arg-type]
    return node, client, node.clients["/law/change_state"], node.clients["/law/get_state"]


def _overdue(client: LifecycleClient) -> None:
    time.sleep(TIMEOUT * 1.5)
    client.poll()


def test_an_answered_transition_takes_the_answer(fake: Any) -> None:
    node, client, change, get = fake
    client.change(Transition.TRANSITION_CONFIGURE)
    assert change.calls[0][0].transition.id == Transition.TRANSITION_CONFIGURE
    client.poll()
    assert client.outcome is None and client.busy
    change.answer(success=True)
    client.poll()
    assert client.outcome is True and not client.busy
    assert not get.calls and not node.logger.warnings and client.lost_answers == 0


def test_a_refused_transition_is_a_failure(fake: Any) -> None:
    _, client, change, _ = fake
    client.change(Transition.TRANSITION_ACTIVATE)
    change.answer(success=False)
    client.poll()
    assert client.outcome is False


@pytest.mark.parametrize(("label", "expected"), [("inactive", True), ("unconfigured", False)])
def test_a_lost_answer_is_settled_by_the_state(fake: Any, label: str, expected: bool) -> None:
    node, client, change, get = fake
    client.change(Transition.TRANSITION_CONFIGURE)
    _overdue(client)
    assert client.outcome is None and len(get.calls) == 1 and client.lost_answers == 1
    assert node.logger.warnings == ["/law: transition 1 not answered within 0.05 s (slow, or its answer lost); "
                                    "asking get_state"]
    get.answer(label="configuring")  # between states: asked again
    client.poll()
    assert client.outcome is None and len(get.calls) == 2
    get.answer(label=label)
    client.poll()
    assert client.outcome is expected and not client.busy
    assert change.removed == [change.calls[0][1]]  # the lost call is forgotten


def test_a_late_answer_while_settling_is_taken(fake: Any) -> None:
    _, client, change, get = fake
    client.change(Transition.TRANSITION_DEACTIVATE)
    _overdue(client)
    change.answer(success=True)
    client.poll()
    assert client.outcome is True and not client.busy
    assert get.removed == [get.calls[0][1]]


def test_get_state_is_asked_again_until_answered(fake: Any) -> None:
    node, client, _, get = fake
    client.ask_state()
    _overdue(client)
    assert len(get.calls) == 2 and get.removed == [get.calls[0][1]] and client.state is None
    _overdue(client)
    assert len(get.calls) == 3 and client.lost_answers == 2 and len(node.logger.warnings) == 1  # logged once
    get.answer(label="active")
    client.poll()
    assert client.state == "active" and not client.busy


def test_one_request_at_a_time_and_only_known_transitions(fake: Any) -> None:
    _, client, _, _ = fake
    with pytest.raises(ValueError, match="transition 99 has no goal state"):
        client.change(99)
    client.ask_state()
    with pytest.raises(RuntimeError, match="still in flight"):
        client.change(Transition.TRANSITION_CONFIGURE)


def test_every_transition_a_manager_may_ask_has_a_goal() -> None:
    # lifecycle_msgs: the requestable transitions are those between CREATE and DESTROY.
    requestable = {v for k, v in vars(Transition).items() if k.startswith("TRANSITION_")
                   and Transition.TRANSITION_CREATE < v < Transition.TRANSITION_DESTROY}
    assert set(GOAL_STATE) == requestable
