"""A client of a managed node's ``change_state`` and ``get_state`` that survives a lost answer.

A service's answer can be lost just after discovery: rmw_fastrtps waits 100 ms for the
client's response reader to match the service's response writer, then drops the answer
(ros2/rmw_fastrtps#390, #467). On a loaded machine that happens, and a client that waits
for the answer waits forever. The managed node's state is the truth, so this client
settles a transition left unanswered for ``answer_timeout`` by asking ``get_state``
(asked again while unanswered, and while the node is between states): the transition
succeeded if and only if the node is in the transition's goal state. ``get_state``
changes nothing, so it is simply asked again. An answer that comes late is still taken.
A slow transition is no false failure: our nodes' executor (``nodes.runtime``) handles
requests in the order they came, so ``get_state`` is answered after the transition ran.

The client is polled (:meth:`LifecycleClient.poll`) from the owner's timer or spin loop;
``on_update`` (if given) is called when an answer arrives, so an owner need not wait for
its next tick.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.client import Client
from rclpy.node import Node
from rclpy.task import Future

ANSWER_TIMEOUT_S = 2.0  # wall s: an answer not here by then is taken as lost

# The primary state each transition leads to when it succeeds (REP 2005 / lifecycle_msgs).
GOAL_STATE: dict[int, str] = {
    Transition.TRANSITION_CONFIGURE: "inactive",
    Transition.TRANSITION_CLEANUP: "unconfigured",
    Transition.TRANSITION_ACTIVATE: "active",
    Transition.TRANSITION_DEACTIVATE: "inactive",
    Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: "finalized",
    Transition.TRANSITION_INACTIVE_SHUTDOWN: "finalized",
    Transition.TRANSITION_ACTIVE_SHUTDOWN: "finalized",
}
PRIMARY_STATES = frozenset({"unconfigured", "inactive", "active", "finalized"})


class LifecycleClient:
    """``change_state`` / ``get_state`` of the managed node ``name``, one request at a time."""

    def __init__(self, node: Node, name: str, answer_timeout: float = ANSWER_TIMEOUT_S,
                 on_update: Callable[[], None] | None = None) -> None:
        self.name = name
        self._node = node
        self._change: Client[Any, Any] = node.create_client(ChangeState, f"{name}/change_state")
        self._get: Client[Any, Any] = node.create_client(GetState, f"{name}/get_state")
        self._timeout = answer_timeout
        self._on_update = on_update
        self._transition: int | None = None  # the transition in flight
        self._change_future: Future[Any] | None = None
        self._change_sent = 0.0
        self._state_future: Future[Any] | None = None
        self._state_sent = 0.0
        self.outcome: bool | None = None  # the last transition's success, once known
        self.state: str | None = None  # the last state asked for, once known
        self.lost_answers = 0  # answers waited for in vain (the first of each request is logged)
        self._warned = False  # the request in flight has been logged as overdue

    @property
    def busy(self) -> bool:
        """A transition or a state query is in flight."""
        return self._change_future is not None or self._state_future is not None

    def ready(self) -> bool:
        """Both services are discovered."""
        return bool(self._change.service_is_ready() and self._get.service_is_ready())

    def change(self, transition_id: int) -> None:
        """Ask for a transition; :attr:`outcome` holds its success once known."""
        if self.busy:
            raise RuntimeError(f"{self.name}: a lifecycle request is still in flight")
        if transition_id not in GOAL_STATE:
            raise ValueError(f"{self.name}: transition {transition_id} has no goal state")
        self._transition, self.outcome, self._warned = transition_id, None, False
        request = ChangeState.Request()
        request.transition.id = transition_id
        self._change_future = self._change.call_async(request)
        self._change_sent = time.monotonic()
        self._notify(self._change_future)

    def ask_state(self) -> None:
        """Ask for the node's state; :attr:`state` holds its label once known."""
        if self.busy:
            raise RuntimeError(f"{self.name}: a lifecycle request is still in flight")
        self.state, self._warned = None, False
        self._send_get_state()

    def poll(self) -> None:
        """Take the answers that came, and ask again for the ones overdue."""
        now = time.monotonic()
        future = self._change_future
        if future is not None and future.done():
            answer = future.result()
            self._change_future = None
            self._forget_state_query()
            self.outcome = bool(answer is not None and answer.success)
            return
        # A state query during a transition means its answer is overdue: get_state decides.
        if future is not None and self._state_future is None and now - self._change_sent > self._timeout:
            self._lost(f"transition {self._transition}")
            self._send_get_state()
        query = self._state_future
        if query is not None and query.done():
            answer = query.result()
            self._state_future = None
            label = "" if answer is None else str(answer.current_state.label)
            if future is None:
                self.state = label
            elif label in PRIMARY_STATES:
                assert self._transition is not None
                self._change.remove_pending_request(future)
                self._change_future = None
                self.outcome = label == GOAL_STATE[self._transition]
            else:  # between states: ask again
                self._send_get_state()
        elif query is not None and now - self._state_sent > self._timeout:
            self._lost("get_state")
            self._forget_state_query()
            self._send_get_state()

    def _send_get_state(self) -> None:
        self._state_future = self._get.call_async(GetState.Request())
        self._state_sent = time.monotonic()
        self._notify(self._state_future)

    def _forget_state_query(self) -> None:
        if self._state_future is not None:
            self._get.remove_pending_request(self._state_future)
            self._state_future = None

    def _lost(self, what: str) -> None:
        self.lost_answers += 1
        if not self._warned:
            self._warned = True
            self._node.get_logger().warning(f"{self.name}: {what} not answered within {self._timeout:g} s "
                                            "(slow, or its answer lost); asking get_state")

    def _notify(self, future: Future[Any]) -> None:
        if self._on_update is not None:
            callback = self._on_update
            future.add_done_callback(lambda _f: callback())
