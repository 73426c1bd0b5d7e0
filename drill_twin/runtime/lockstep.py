"""The lock-step loop's state as ROS-free state machines, each with an injected clock.

- :class:`ReplyWait`: the wait for the reply to the current sample: a timeout, the first
  sample's re-sends, a conflict held out by the host (then the wait's time restarts);
- :class:`Lockstep`: which wait each sample gets: sample 0 is waited on as long as a controller
  start (``startup_timeout_s``) and sent again every ``FIRST_RESEND_S`` while no reply came (a
  copy that went out before the controller's reader was matched is lost: discovery on a loaded
  machine can outlast the handshake's grace); every later one ``reply_timeout_s``;
- :class:`ConflictHold`: more than one command publisher: not stepping, ``/diagnostics`` every
  second and an error line every 10 s, until the graph shows one publisher again;
- :func:`unsolicited`: a reply received before its sample was published is discarded;
- :class:`AckBudget`: the end of a bounded run (either mode): one wall-time budget for every
  matched reader's acknowledgement of the last samples, spent topic by topic.

``plant_node`` wires them to its executor and publishers: it publishes, spins for the seconds a
state machine asks, and reports back what it saw (a reply, a conflict, a publisher count).
``test/test_runtime_lockstep.py`` drives them with a fake clock, without DDS.
"""

from __future__ import annotations

import enum
from typing import Callable

__all__ = ["FIRST_RESEND_S", "REPLY_POLL_S", "ReplyEvent", "ReplyWait", "Lockstep", "ConflictHold", "AckBudget",
           "unsolicited"]

# sample 0 again after this long without a reply (longer than the controller's 2 s hold of a sample
# for its own writer to match: a re-sent copy replaces a held one, so the law still runs once)
FIRST_RESEND_S = 3.0
REPLY_POLL_S = 0.1  # the executor is spun at most this long between looks at the replies

Clock = Callable[[], float]
Log = Callable[[str, str], None]  # (level: "info" | "warning" | "error", text)


def _nolog(level: str, text: str) -> None:
    pass


def unsolicited(received_ns: int, published_ns: int) -> bool:
    """A reply received (wall time, ns) before the sample it would answer was published answers no
    sample the loop waits on: it is counted, never applied. 0: receive time unknown (taken)."""
    return bool(received_ns) and received_ns < published_ns


class ReplyEvent(enum.Enum):
    SPIN = "spin"  # nothing yet: spin the executor for ReplyWait.wait_s, then poll again
    GOT = "got"  # the reply is there
    TIMEOUT = "timeout"  # the wait is over without a reply
    RESEND = "resend"  # publish the sample again, then poll again
    CONFLICT = "conflict"  # more than one publisher: hold it out, then call conflict_held()


class ReplyWait:
    """The wait for the reply to the current sample (built when the sample is published).

    ``timeout_s``: None waits forever. With ``resend_s`` (the first sample) the wait runs in
    rounds of at most ``resend_s``; a round without a reply re-sends the sample, until
    ``timeout_s`` is spent. A conflict comes before a reply; once the host has held it out,
    :meth:`conflict_held` gives the round its whole time again.
    """

    def __init__(self, clock: Clock, timeout_s: float | None, resend_s: float | None = None,
                 poll_s: float = REPLY_POLL_S, log: Log | None = None) -> None:
        self.clock = clock
        self.timeout_s, self.resend_s, self.poll_s = timeout_s, resend_s, poll_s
        self.log = log or _nolog
        self.resends = 0
        self.wait_s = 0.0
        self._deadline = None if timeout_s is None else clock() + timeout_s
        self._round_s: float | None = None
        self._until: float | None = None
        self._round()

    def _round(self) -> None:
        if self.resend_s is None:
            self._round_s = self.timeout_s
        elif self._deadline is None:
            self._round_s = self.resend_s
        else:
            self._round_s = max(0.0, min(self.resend_s, self._deadline - self.clock()))
        self.conflict_held()

    def conflict_held(self) -> None:
        """The host held a conflict out (and sent the sample again): the round starts over."""
        self._until = None if self._round_s is None else self.clock() + self._round_s

    def poll(self, replied: bool, conflict: bool = False) -> ReplyEvent:
        """What to do now, given whether a reply to the sample came and whether a conflict is on."""
        if conflict:
            return ReplyEvent.CONFLICT
        if replied:
            return ReplyEvent.GOT
        rem = None if self._until is None else self._until - self.clock()
        if rem is not None and rem <= 0:
            if self.resend_s is None or (self._deadline is not None and self.clock() >= self._deadline):
                return ReplyEvent.TIMEOUT
            self.resends += 1
            self.log("warning", f"no reply to the first top_drive/speed sample within {self.resend_s:g} s: "
                                "sending it again (it may have gone out before the controller's reader was "
                                "matched)")
            self._round()
            return ReplyEvent.RESEND
        self.wait_s = self.poll_s if rem is None else min(rem, self.poll_s)
        return ReplyEvent.SPIN


class Lockstep:
    """Which reply wait each sample of the closed lock-step loop gets, and why a missing reply trips.

    The first sample (until :meth:`stepped`, whichever way the first step went) is the first-reply
    handshake: waited on ``max(startup_timeout_s, reply_timeout_s)`` (``startup_timeout_s`` 0:
    forever), sent again every ``resend_s``. Every later one: ``reply_timeout_s``.
    ``command_name``: the command topic's last part (torque_cmd, speed_ref), for the trip's reason.
    """

    def __init__(self, clock: Clock, startup_timeout_s: float, command_name: str = "torque_cmd",
                 resend_s: float = FIRST_RESEND_S, log: Log | None = None) -> None:
        self.clock = clock
        self.startup_timeout_s = startup_timeout_s
        self.command_name = command_name
        self.resend_s = resend_s
        self.log = log or _nolog
        self.first = True
        self.why = ""  # the reason of a trip, should the current wait time out
        self._first_wait: ReplyWait | None = None

    @property
    def first_resends(self) -> int:
        """Copies of sample 0 sent again for want of a reply."""
        return self._first_wait.resends if self._first_wait is not None else 0

    def await_reply(self, reply_timeout_s: float) -> ReplyWait:
        """The wait for the reply to the sample just published."""
        if self.first:
            t = self.startup_timeout_s
            self.why = f"no reply to the first top_drive/speed sample within {t:g} s"
            self._first_wait = ReplyWait(self.clock, None if t == 0 else max(t, reply_timeout_s), self.resend_s,
                                         log=self.log)
            return self._first_wait
        self.why = f"no {self.command_name} reply within {reply_timeout_s:g} s"
        return ReplyWait(self.clock, reply_timeout_s, log=self.log)

    def stepped(self) -> None:
        """A step was taken (closed or on the fallback): no more first-reply handshakes."""
        self.first = False


class ConflictHold:
    """Lock-step with more than one command publisher (built when the hold starts): don't step.

    While :meth:`holding`, the host spins ``SPIN_S`` at a time and then calls :meth:`after_spin`:
    (``/diagnostics`` due, every ``DIAG_S``; the error line :meth:`line` due, every ``LOG_S``).
    ``text``: the conflict's text ("more than one publisher on ...")."""

    SPIN_S = 0.05
    DIAG_S = 1.0
    LOG_S = 10.0

    def __init__(self, clock: Clock, text: str) -> None:
        self.clock = clock
        self.text = text
        now = clock()
        self._next_diag = now + self.DIAG_S
        self._next_log = now + self.LOG_S

    @staticmethod
    def holding(publishers: int) -> bool:
        """Still more than one publisher matched on the command reader."""
        return publishers > 1

    def after_spin(self) -> tuple[bool, bool]:
        """(``/diagnostics`` due now, the error line due now)."""
        now = self.clock()
        diag = now >= self._next_diag
        if diag:
            self._next_diag = now + self.DIAG_S
        log = now >= self._next_log
        if log:
            self._next_log = now + self.LOG_S
        return diag, log

    def line(self, publishers: int) -> str:
        return f"{self.text}: {publishers} matched; still not stepping"


class AckBudget:
    """The end of a bounded run: ``budget_s`` [wall] in all for every reader to acknowledge every sample.

    Publication is asynchronous: a process that exits right after its last publish can take
    samples with it (a dropped one is repaired only while the writer lives). The host waits on each
    topic with readers for :meth:`remaining` and calls :meth:`missed` for one whose readers did not
    acknowledge in time; :meth:`warning` is then the line to log."""

    def __init__(self, clock: Clock, budget_s: float) -> None:
        self.clock = clock
        self.budget_s = budget_s
        self._end = clock() + budget_s
        self.unacked: list[str] = []

    def remaining(self) -> float:
        return max(0.0, self._end - self.clock())

    def missed(self, topic: str) -> None:
        self.unacked.append(topic)

    def warning(self) -> str | None:
        if not self.unacked:
            return None
        return (f"not every reader acknowledged the last samples within {self.budget_s:g} s (ack_timeout_s) on "
                f"{', '.join(self.unacked)}: they may have lost some")
