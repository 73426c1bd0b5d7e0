"""The plant's start-up handshake as a ROS-free state machine, with an injected clock.

Before its first step the plant waits for a controller matched both ways, then briefly for
every subscriber on its graph (nothing is slept on a guess):

1. **controller** (up to ``startup_timeout_s``; 0 = forever): :meth:`Handshake.controller_matched`.
   "The controller" is a node that both writes the command topic (matched by our reader) and
   reads ``top_drive/speed``, and our writer has matched every ``top_drive/speed`` reader the graph
   shows (another reader, a view or a recorder, is never taken for the controller's, whose sample
   0 would then be lost). A controller split over two nodes, or a reader that never matches, is
   accepted once both ends have been matched for ``MATCH_GRACE_S``. Then ``min_dmm_subscribers``
   DMM readers, and each awaited ``(node, topic)`` reader with every graph subscriber matched.
   A line "waiting for a controller" is logged after 2 s, then every 10 s; the timeout is
   logged and the run starts on the fallback (:attr:`Handshake.matched` False).
2. **settle** (``SETTLE_S``): the graph is polled twice a few ms apart, so a subscriber
   discovered together with the controller is seen too;
3. **subscribers** (up to ``UNMATCHED_WAIT_S``): until every output with subscribers on the
   graph has matched them all; one that doesn't (incompatible QoS, say) is warned about, not
   waited for.

At the end more than one matched command publisher is a conflict (:attr:`Handshake.conflict`,
the detail for :meth:`~drill_twin.runtime.supervisor.Supervisor.set_conflict`).

The host asks the graph through a :class:`GraphProbe` (plain counts and node lists) and spins
its executor for the seconds :meth:`Handshake.poll` returns, until it returns None.
``test/test_runtime_handshake.py`` drives it with a fake graph and a fake clock, without DDS.
"""

from __future__ import annotations

from typing import Callable, Iterable, Protocol, Sequence

from ..errors import ConfigError

__all__ = ["Handshake", "GraphProbe", "other_clock_fault", "parse_awaited", "unmatched_outputs",
           "discovery_settle_left", "DISCOVERY_SETTLE_S", "MATCH_GRACE_S", "POLL_S", "SETTLE_S", "UNMATCHED_WAIT_S"]

MATCH_GRACE_S = 2.0  # both ends matched this long: accepted without the both-ways proof
POLL_S = 0.005  # the graph is polled this often
SETTLE_S = 0.01  # after the controller: polled twice more, a few ms apart
UNMATCHED_WAIT_S = 2.0  # at most this long for every graph subscriber to be matched
#: Real time: the plant's clock starts no earlier than this long after the controller was matched
#: (the plant's ``discovery_settle_s``). Every participant announces itself every 3 s (Fast DDS's
#: default) and is discovered by then; a Fast DDS process that discovers a participant whose
#: shared-memory port has been quiet opens that port with a health check that can sleep 333 ms
#: (a third of its 1 s timeout) in the thread that receives discovery, and the process delivers
#: no sample meanwhile: inside the clock, a 340 ms silence and a watchdog trip (docs/ros.md, "What
#: the trips are"). 3 s of announcement period and 0.5 s of initial announcements.
DISCOVERY_SETTLE_S = 3.5
FIRST_LOG_S = 2.0  # "waiting for a controller" after this long, then every LOG_EVERY_S
LOG_EVERY_S = 10.0

Clock = Callable[[], float]
Log = Callable[[str, str], None]  # (level: "info" | "warning" | "error", text)
Node = tuple[str, str]  # (namespace, name)


def parse_awaited(value: str, outputs: Iterable[str], resolve: Callable[[str], str],
                  default: str) -> tuple[tuple[str, str], ...]:
    """The plant's ``await_subscriber`` as (node name, fully qualified output topic) pairs.

    ``value`` is comma-separated ``NAME`` (NAME's reader of ``default``, the plant's
    ``dmm/bit_speed``) or ``NAME:TOPIC`` (its reader of that output; a node that reads several: the
    one it creates last, since a participant announces its readers in order, so the others are on
    the graph by then and get matched too). ``resolve`` qualifies a topic as the plant's node does
    (its namespace); ``outputs`` are the plant's output topics, fully qualified. A bad entry is a
    :class:`~drill_twin.errors.ConfigError` that names the outputs."""
    outputs = set(outputs)
    out = []
    for entry in (v.strip() for v in value.split(",")):
        if not entry:
            continue
        name, _, topic = (part.strip() for part in entry.partition(":"))
        fq = resolve(topic) if topic else default
        if not name or fq not in outputs:
            raise ConfigError(f"await_subscriber entry '{entry}': give NODE or NODE:TOPIC with TOPIC one of the "
                              f"plant's outputs ({', '.join(sorted(outputs))})")
        out.append((name, fq))
    return tuple(out)


class GraphProbe(Protocol):
    """What the handshake asks of the graph (the host answers from its endpoints and graph queries)."""

    def speed_matched(self) -> int:
        """Readers our ``top_drive/speed`` writer has matched."""

    def cmd_matched(self) -> int:
        """Writers our command reader has matched."""

    def dmm_matched(self) -> int:
        """Readers our ``dmm/bit_speed`` writer has matched."""

    def writers(self, topic: str) -> Sequence[Node]:
        """(namespace, node) of each writer of ``topic`` on the graph."""

    def readers(self, topic: str) -> Sequence[Node]:
        """(namespace, node) of each reader of ``topic`` on the graph."""

    def outputs(self) -> Iterable[tuple[str, int, int]]:
        """(topic, readers our writer has matched, readers on the graph) of each of our outputs."""


def _nolog(level: str, text: str) -> None:
    pass


def other_clock_fault(topic: str, publishers: int) -> str | None:
    """Lock-step: the fault when another node publishes our ``/clock`` (``publishers`` counts ours), else None."""
    if publishers <= 1:
        return None
    return (f"another sim-time source publishes {topic} in this ROS domain ({publishers} publishers: a second "
            f"lock-step twin, or a player with --clock); refusing to start, since every node would see both "
            f"clocks: run each lock-step twin in its own ROS_DOMAIN_ID, or in real time (no /clock)")


def discovery_settle_left(now: float, matched_at: float | None, settle_s: float) -> float:
    """Seconds the real-time clock still waits at ``now`` for :data:`DISCOVERY_SETTLE_S` (``settle_s``)
    counted from the controller's match at ``matched_at``; 0 when no controller was matched."""
    if matched_at is None or settle_s <= 0:
        return 0.0
    return max(0.0, matched_at + settle_s - now)


class Handshake:
    """The start-up handshake; build it when it starts (the clock is read then), then :meth:`poll` it.

    ``speed_topic`` / ``cmd_topic``: the fully qualified ``top_drive/speed`` and command topics;
    ``awaited``: (node name, output topic) pairs whose readers are waited for."""

    def __init__(self, clock: Clock, startup_timeout_s: float, speed_topic: str, cmd_topic: str, *,
                 min_dmm_subscribers: int = 0, awaited: Sequence[tuple[str, str]] = (),
                 log: Log | None = None) -> None:
        self.clock = clock
        self.log = log or _nolog
        self.startup_timeout_s = startup_timeout_s
        self.speed_topic, self.cmd_topic = speed_topic, cmd_topic
        self.min_dmm_subscribers = min_dmm_subscribers
        self.awaited = tuple(awaited)
        self.t0 = clock()
        self._deadline = self.t0 + startup_timeout_s if startup_timeout_s > 0 else None
        self._next_log = self.t0 + FIRST_LOG_S
        self._matched_since: float | None = None
        self._until = 0.0
        self.phase = "controller"  # -> settle -> subscribers -> done
        self.matched: bool | None = None  # the controller came (None: not decided yet)
        self.matched_at: float | None = None  # when (the clock's time)
        self.conflict: str | None = None  # more than one command publisher matched at the end
        self.unmatched: list[str] = []  # outputs still unmatched at the end

    # ------------------------------------------------------------------ decisions
    def controller_matched(self, g: GraphProbe) -> bool:
        """The controller is matched both ways (and the DMM readers and awaited nodes are there)."""
        if g.speed_matched() < 1 or g.cmd_matched() < 1:
            self._matched_since = None
            return False
        writers = set(g.writers(self.cmd_topic))
        infos = g.readers(self.speed_topic)
        if not writers & set(infos) or g.speed_matched() < len(infos):
            # not yet; after the grace accepted anyway (a split controller, a reader of incompatible
            # QoS that never matches: the subscriber wait warns about that one)
            now = self.clock()
            if self._matched_since is None:
                self._matched_since = now
            if now - self._matched_since < MATCH_GRACE_S:
                return False
        if g.dmm_matched() < self.min_dmm_subscribers:
            return False
        if self.awaited:
            for name, topic in self.awaited:
                if name not in {n for _, n in g.readers(topic)}:
                    return False
            return not unmatched_outputs(g)
        return True

    # ------------------------------------------------------------------ the state machine
    def poll(self, g: GraphProbe) -> float | None:
        """One look at the graph: the seconds to spin before the next look, or None when the handshake is over."""
        if self.phase == "controller":
            if self.clock() > self._next_log:
                self.log("info", f"waiting for a controller on {self.cmd_topic} (and subscribers of "
                                 f"{self.speed_topic})")
                self._next_log += LOG_EVERY_S
            if self.controller_matched(g):
                self.matched, self.matched_at = True, self.clock()
            else:
                rem = None if self._deadline is None else self._deadline - self.clock()
                if rem is None or rem > 0:
                    return POLL_S if rem is None else min(rem, POLL_S)
                self.matched = False
                self.log("warning", f"no controller after {self.startup_timeout_s:g} s: starting on the fallback")
            self.phase, self._until = "settle", self.clock() + SETTLE_S
        if self.phase == "settle":
            rem = self._until - self.clock()
            if rem > 0:
                return min(rem, POLL_S)
            self.phase, self._until = "subscribers", self.clock() + UNMATCHED_WAIT_S
        if self.phase == "subscribers":
            unmatched = unmatched_outputs(g)
            if unmatched:
                rem = self._until - self.clock()
                if rem > 0:
                    return min(rem, POLL_S)
                self.unmatched = unmatched
                self.log("warning", f"starting with unmatched subscribers on {', '.join(unmatched)} "
                                    f"(incompatible QoS?)")
            if self.matched:
                self.log("info", f"controller matched after {self.clock() - self.t0:.3f} s: starting")
            n = g.cmd_matched()
            if n > 1:
                self.conflict = f"{n} matched at the start"
            self.phase = "done"
        return None


def unmatched_outputs(g: GraphProbe) -> list[str]:
    """Outputs with subscribers on the graph that our writer has not matched yet."""
    return [topic for topic, matched, on_graph in g.outputs() if matched < on_graph]
