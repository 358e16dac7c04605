"""When the plant's run starts, and whether its graph is still its own (no ROS; wall-clock seconds).

- :class:`StartupGate`: the run begins once ``/joint_states`` has ``expected_subscribers``
  readers, the commands a publisher and nothing else blocks it (what the mode waits for,
  e.g. a ready recorder), for :data:`MATCH_SETTLE` on end (both sides finish matching
  before the first state); a graph that does not get there within ``startup_timeout``
  ends the run.
- :func:`own_nodes`, :func:`foreign`, :class:`GraphCheck`: an exclusive graph (``graph_nodes``, the node
  names the run started) that a node of another graph or a user's joined is aborted, so
  a polluted run never ends as a good one; checked at the start, every
  :data:`GRAPH_CHECK_PERIOD`, and before a run is declared complete.
- :func:`warmed_plant`: the physics with its compiled paths loaded, so the run's first
  steps do not stall.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence

from arm_sim.plant import ArmPlant, PlantConfig

__all__ = ["GRAPH_CHECK_PERIOD", "MATCH_SETTLE", "START", "WAIT", "GraphCheck", "StartupGate", "foreign",
           "own_nodes", "qualified", "warmed_plant"]

GRAPH_CHECK_PERIOD = 0.25  # wall s: how often a running plant looks for foreign nodes (discovery takes ~1-2 s)
MATCH_SETTLE = 0.3  # wall s: once matched, let both sides finish matching before the first state

WAIT, START = "wait", "start"


def qualified(name: str, namespace: str) -> str:
    """``name`` as ``/ns/name``: a name with a slash is already qualified, a bare one is in ``namespace``."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def own_nodes(graph_nodes: str, namespace: str) -> frozenset[str]:
    """The fully qualified names in ``graph_nodes`` (a comma list; bare names are in ``namespace``)."""
    return frozenset(qualified(n.strip(), namespace) for n in graph_nodes.split(",") if n.strip())


def foreign(own: Collection[str], found: Iterable[tuple[str, str]], extra: Sequence[str], domain_id: int) -> str:
    """What of the domain is not the exclusive graph ``own`` (:func:`own_nodes`); '' when all is its own.

    ``found`` is the (name, namespace) of every node discovered, ``extra`` what else makes
    the graph not exclusive (e.g. a second commander); the message names ``domain_id``.
    An empty ``own`` is no exclusive graph: nothing is foreign.
    """
    if not own:
        return ""
    names = sorted(name for name in (qualified(n, ns) for n, ns in found) if name not in own)
    problems = [f"foreign node(s) {', '.join(names)}"] if names else []
    problems += extra
    if not problems:
        return ""
    return (f"{' and '.join(problems)} on ROS_DOMAIN_ID {domain_id}: another graph or a "
            f"user's node shares this run's domain")


class GraphCheck:
    """When the exclusive-graph check is due: every :data:`GRAPH_CHECK_PERIOD`, at once after :meth:`now_due`."""

    def __init__(self) -> None:
        self._next = 0.0

    def due(self, now: float, final: bool = False) -> bool:
        """Whether to check at ``now`` (always when ``final``); a check due is scheduled anew."""
        if now < self._next and not final:
            return False
        self._next = now + GRAPH_CHECK_PERIOD
        return True

    def now_due(self) -> None:
        """Make the next :meth:`due` true (the check at the start of the run)."""
        self._next = 0.0


class StartupGate:
    """Whether the run may start: the graph matched (and settled), or it timed out.

    ``state_topic`` and ``command_topics`` are the topics as the timeout's message names them.
    """

    def __init__(self, expected_subscribers: int, startup_timeout: float, created: float, state_topic: str,
                 command_topics: str) -> None:
        self.expected_subscribers = expected_subscribers
        self.startup_timeout = startup_timeout
        self.created = created
        self.state_topic = state_topic
        self.command_topics = command_topics
        self._matched_at: float | None = None

    def poll(self, now: float, subscribers: int, commanders: int, blocker: str = "") -> str:
        """``"wait"``, ``"start"`` (matched for MATCH_SETTLE), or why start-up timed out (the abort's message).

        ``subscribers``: readers of the states; ``commanders``: publishers of the commands
        the mode takes; ``blocker``: what else it waits for, as the timeout names it ('' for nothing).
        """
        if subscribers < self.expected_subscribers or commanders < 1 or blocker:
            self._matched_at = None
            if now - self.created > self.startup_timeout:
                return (f"no controller after {self.startup_timeout:g} s ({subscribers} subscriber(s) on "
                        f"{self.state_topic}, {commanders} publisher(s) on {self.command_topics}"
                        + (f", {blocker}" if blocker else "") + ")")
            return WAIT
        if self._matched_at is None:
            self._matched_at = now
            return WAIT
        return START if now - self._matched_at >= MATCH_SETTLE else WAIT


def warmed_plant(config: PlantConfig) -> ArmPlant:
    """The plant of ``config``, after a throwaway one took the compiled paths' first-call loading
    (tens of ms): at node start, not in the first steps of the run."""
    plant = ArmPlant(config)
    warm = ArmPlant(config)
    n = warm.joints
    for sign in (0.0, 1.0, -1.0):
        warm.step([sign * (-1.0) ** j for j in range(n)])  # (0, 0), (1, -1), (-1, 1) on two joints
    return plant
