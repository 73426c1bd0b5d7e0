"""Supervision of one twin plant: watchdog, fallback, command checks, counters, severity, report.

No ROS here. A plant node (or any other host: a test, a different middleware) owns a
:class:`Supervisor` and calls it at the points of its loop:

- per sample: :meth:`Supervisor.begin_sample` when it publishes state k (with its wall time, in
  real time), then :meth:`Supervisor.offer` for each command reply (value, writer id, wall time): a
  ``torque_cmd`` [N m], or in speed mode a ``speed_ref`` [rad/s] (see below);
- per step: one of :meth:`lockstep_command` (closed lock-step loop),
  :meth:`paced_command` (lock-step paced at real time on the fallback) or
  :meth:`realtime_command` (real-time timer) picks the torque, then :meth:`step`;
- on a parameter change: :meth:`queue_params` (any time) and :meth:`apply_pending`
  (at the step boundary the host chooses: the plant node applies before it publishes
  state k, so the step k -> k+1 is the first to use the change);
- at the end: :meth:`finish`, :meth:`report`, :func:`write_summary`.

**Commands.** A reply that is not a finite number is *rejected* (counted in
``rejected_commands``, never integrated: the last good command is held). So is a reply
whose magnitude exceeds ``max_torque_cmd_nm`` (default 1e7 N m: twice what the paper's
ideal, unlimited stiff drive commands when spinning up to 400 rpm): it is counted in ``implausible_commands`` too, whether or not a torque
limit is set. A good command beyond the drive's ``torque_limit_nm`` is clamped to it
(``clamped_commands``).

**Speed mode** (``SupervisorSettings(command="speed")``, the plant's ``top_drive_mode: speed``):
the commands are top-drive speed references [rad/s] on ``top_drive/speed_ref`` and :meth:`step`
moves node 0 to each (:meth:`~drill_twin.core.plant.SteppedTwin.step_speed`: a prescribed motion
through the one compiled step, reaching the reference at the end of the period). Everything
above and below holds with "reference" for "torque", except: a reference that is not finite or
whose magnitude exceeds ``max_speed_ref_rad_s`` (default 100 rad/s, 955 rpm) is rejected and
counted (``implausible_commands`` for the latter); there is no torque-limit clamp (the motion is
prescribed; the torque it takes is what ``top_drive/torque`` reports); the fallback for a lost
reference is ``hold`` / ``internal``: hold the last applied reference (in speed mode the drive's
own speed loop is what follows it), or ``zero``: ramp the reference to standstill at
``max(omega_set, 1 rad/s) / SPEED_FALLBACK_STOP_S`` per second (a controlled stop, from the set
speed in 5 s); and the real-time hand-over on a growing speed error (a trigger for an unstable
external torque loop) does not apply.

**Watchdog and fallback.** :meth:`trip` (no reply in time, or a conflict) switches to the
fallback torque: ``hold`` (last applied), ``zero``, or ``internal`` (the drive's own PI
speed loop at the set speed, taking over bumplessly: its integral starts so that its first
torque equals the last applied one). In lock-step the host then paces at real time, and
the loop resumes after ``sync_to_resume`` samples in a row each answered by exactly one
reply from one writer; in real time, on the first good reply. Real time measures the
controller's silence from the samples it was sent (:meth:`silence`): the wall time since the
oldest sample still unanswered was published, 0 when all are answered, less the plant's own
stalls (:meth:`excuse`, the periods that slipped): a plant that published nothing for a while
(descheduled, a GC pause, SIGSTOP) does not make its controller silent.

**One controller.** Replies carry their writer's id (the DDS publisher GID). Two writers
answering one sample, or a reply from another writer than the one that answered the
previous sample while the loop is closed, is a *conflict*: "more than one publisher on
top_drive/torque_cmd". The host refuses to step (lock-step) or falls back (real time)
until :meth:`clear_conflict` (the graph shows one publisher again). A writer that takes
over after a watchdog trip (a restarted controller) is no conflict.

**Faults.** A :class:`~drill_twin.errors.BlowUpError` from the core's step (non-finite
state, or a speed beyond the core's physical bound) is a fault: :meth:`step` returns
False and ``fault`` says why. :meth:`finish` also faults a run whose severity is beyond
what bounded speeds allow (``SEVERITY_BOUND``), so a huge severity is never reported as a
normal result.
"""

from __future__ import annotations

import json
import math
import os
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Hashable, Iterable, Mapping

import numpy as np

from ..config import ControllerConfig, TwinConfig
from ..core.controllers import PIController, bumpless_integral
from ..core.plant import SteppedTwin, make_dynamics
from ..errors import BlowUpError, ConfigError
from ..topics import SPEED_REF, TORQUE_CMD

__all__ = ["FALLBACKS", "COMMANDS", "DEFAULT_MAX_TORQUE_CMD_NM", "DEFAULT_MAX_SPEED_REF_RAD_S", "SEVERITY_BOUND",
           "CONFLICT_TEXT", "SPEED_FALLBACK_STOP_S", "SupervisorSettings", "Supervisor", "write_summary",
           "REBUILD_PARAMS", "conflict_text", "command_topic"]

FALLBACKS = ("internal", "hold", "zero")
COMMANDS = ("torque", "speed")  # what the command input carries: a top torque [N m] or a top speed reference [rad/s]
# [N m] plausibility bound of a torque command: twice the largest the paper's ideal stiff drive
# commands (KP Omega = 5.0 MN m when spinning up to 400 rpm, the top of set_speed_rpm's range;
# 1.5 MN m at 120 rpm), yet far below a garbage value (1e12 N m).
DEFAULT_MAX_TORQUE_CMD_NM = 1e7
# The core faults when a speed exceeds 100x the set speed, so SSS = (max - min) / (2 Omega) <= 100.
SEVERITY_BOUND = 100.0
CONFLICT_TEXT = f"more than one publisher on {TORQUE_CMD}"
# real time: at most this many unanswered samples' publish times are kept for the watchdog (its
# longest timeout, 60 s, at 1 kHz is 60000; beyond, the oldest are kept: they are the silence)
UNANSWERED_MAX = 1 << 16
# [rad/s] plausibility bound of a speed reference: 955 rpm, over twice the top of set_speed_rpm's range (400 rpm)
DEFAULT_MAX_SPEED_REF_RAD_S = 100.0
# speed mode, fallback 'zero': the reference ramps to standstill from the set speed in this long [s]
SPEED_FALLBACK_STOP_S = 5.0


def command_topic(command: str) -> str:
    """The command input's topic for ``command`` (torque | speed)."""
    return SPEED_REF if command == "speed" else TORQUE_CMD


def conflict_text(command: str = "torque") -> str:
    """The conflict's text for the command input of ``command``: "more than one publisher on TOPIC"."""
    return f"more than one publisher on {command_topic(command)}"
# parameters whose change needs a new bit-rock law (same state)
REBUILD_PARAMS = frozenset({"a0", "a1", "a2", "a3", "stochastic", "nu1", "nu2", "a0m"})

Log = Callable[[str, str], None]  # (level: "info" | "warning" | "error", text)


@dataclass(frozen=True)
class SupervisorSettings:
    """The supervisor's own settings (the plant node's parameters of the same names).

    ``fallback``: internal | hold | zero. ``max_torque_cmd_nm`` [N m]: commands beyond it
    are rejected. ``severity_window_s`` [s]: severity over the last window of the run.
    ``sync_to_resume``: replies in a row before lock-step resumes after a trip. ``command``:
    torque (replies are torques [N m]) | speed (speed references [rad/s]); ``max_speed_ref_rad_s``
    [rad/s]: speed references beyond it are rejected.
    """

    fallback: str = "internal"
    max_torque_cmd_nm: float = DEFAULT_MAX_TORQUE_CMD_NM
    severity_window_s: float = 60.0
    sync_to_resume: int = 3
    degrade_late_fraction: float = 0.2
    degrade_window_s: float = 1.0
    command: str = "torque"
    max_speed_ref_rad_s: float = DEFAULT_MAX_SPEED_REF_RAD_S

    def __post_init__(self) -> None:
        if self.command not in COMMANDS:
            raise ConfigError(f"top_drive_mode '{self.command}': choose one of {', '.join(COMMANDS)}")
        if not (math.isfinite(self.max_speed_ref_rad_s) and self.max_speed_ref_rad_s > 0):
            raise ConfigError(f"max_speed_ref_rad_s must be a positive finite speed [rad/s], got "
                              f"{self.max_speed_ref_rad_s}")
        if self.fallback not in FALLBACKS:
            raise ConfigError(f"fallback '{self.fallback}': choose one of {', '.join(FALLBACKS)}")
        if not (math.isfinite(self.max_torque_cmd_nm) and self.max_torque_cmd_nm > 0):
            raise ConfigError(f"max_torque_cmd_nm must be a positive finite torque [N m], got {self.max_torque_cmd_nm}")
        if not (math.isfinite(self.severity_window_s) and self.severity_window_s > 0):
            raise ConfigError(f"severity_window_s must be > 0 s, got {self.severity_window_s}")
        if self.sync_to_resume < 1:
            raise ConfigError(f"sync_to_resume must be >= 1, got {self.sync_to_resume}")
        if not (0.0 < self.degrade_late_fraction <= 1.0):
            raise ConfigError(f"degrade_late_fraction must be in (0, 1], got {self.degrade_late_fraction}")
        if not (math.isfinite(self.degrade_window_s) and self.degrade_window_s > 0):
            raise ConfigError(f"degrade_window_s must be > 0 s, got {self.degrade_window_s}")


def _nolog(level: str, text: str) -> None:
    pass


class Supervisor:
    """Supervises one :class:`SteppedTwin` (built here from ``cfg`` at ``period_s``)."""

    def __init__(self, cfg: TwinConfig, period_s: float, settings: SupervisorSettings | None = None,
                 log: Log | None = None) -> None:
        self.cfg = cfg
        self.settings = settings or SupervisorSettings()
        self.log = log or _nolog
        self.twin = SteppedTwin(cfg, period_s)
        self.period_s = self.twin.period_s
        self.speed_mode = self.settings.command == "speed"
        self.command_topic = command_topic(self.settings.command)
        self.conflict_text = conflict_text(self.settings.command)
        # health counters
        self.watchdog_trips = 0
        self.rejected_commands = 0
        self.implausible_commands = 0
        self.unsolicited_replies = 0
        self.clamped_commands = 0
        self.late_commands = 0
        self.deadline_misses = 0
        self.slipped_periods = 0
        self.conflicts = 0
        self.bridged_periods = 0  # real time: periods whose command was not there in time, driven by the fallback
        self.handovers = 0  # real time: hand-overs to the internal speed loop (too many late or rejected commands)
        self.degraded_steps = 0  # periods spent handed over
        self.fallback_steps = 0  # periods stepped on the fallback (any cause)
        # the latency rule: sample k's command is applied over period k + delay
        self.delay = cfg.controller.delay_periods if cfg.controller.sampled else 0
        self._answers: dict[int, float] = {}  # lock-step: sample index -> its command, until its period comes
        # real time: replies answer the samples in order (the n-th reply answers sample n - 1, never a sample
        # not published yet); sample index -> its good command, until its period comes
        self._slots: dict[int, float] = {}
        self._next_ord: int | None = 0
        self._sample_idx = 0  # the latest sample published
        self._slots_started = False
        # real time, the watchdog's measure of silence (wall times injected by the host, [s]): the publish
        # times of the samples not answered yet, in order (sample index, wall), the last reply's, and the
        # time the watch started (the clock's start)
        self._unanswered: deque[tuple[int, float]] = deque()
        self._last_reply_wall = -math.inf
        self._watch_from = -math.inf
        self.degraded: str | None = None  # why the plant handed over to its internal loop (None: not)
        self._health: deque[bool] = deque(maxlen=max(1, int(round(self.settings.degrade_window_s / self.period_s))))
        self._w_last = self.twin.top_speed  # top speed at the start of the last stepped period
        self._err: list[float] = []  # real time: |top-speed error| of this growth window's periods
        self._err_n = max(1, int(round(0.05 / self.period_s)))
        self._err_prev: float | None = None
        self._growths = 0
        # state machine
        self.fallback_active = False
        self.fault: str | None = None
        self.conflict: str | None = None
        self.finished = False
        self.replies: list[float | None] = []  # this sample's replies (None = rejected)
        self._writers: set[Hashable] = set()  # writers that answered this sample
        self._locked: Hashable | None = None  # the writer that answered the previous sample (closed loop)
        self._sync = 0
        self._sync_writer: Hashable | None = None
        self.last_good_cmd = 0.0
        self._internal: PIController | None = None
        self._internal_live = False
        self._pending: dict[str, Any] = {}
        self._pending_cfg: TwinConfig | None = None
        self._sev: deque[float] = deque(maxlen=max(2, int(round(self.settings.severity_window_s / self.period_s)) + 1))
        self._sev.append(self.twin.bit_speed)

    # ------------------------------------------------------------------ settings and parameters
    @property
    def fallback(self) -> str:
        return self.settings.fallback

    def set_fallback(self, kind: str) -> None:
        self.settings = replace(self.settings, fallback=kind)
        self._internal_live = False

    def queue_params(self, cfg: TwinConfig, names: Iterable[str]) -> None:
        """Remember a new configuration (changed ``names``) to apply at the next step boundary."""
        self._pending_cfg = cfg
        for n in names:
            self._pending[n] = True

    def apply_pending(self) -> list[str]:
        """Apply the queued configuration now (a step boundary); the changed names, sorted."""
        if self._pending_cfg is None:
            return []
        cfg, names = self._pending_cfg, set(self._pending)
        self._pending_cfg, self._pending = None, {}
        tw = self.twin
        if "wob_kn" in names:
            tw.wob_n = cfg.wob_n
        if names & REBUILD_PARAMS:
            tw.dynamics = make_dynamics(cfg)  # same state, new bit-rock law
        tw.cfg = cfg
        self.cfg = cfg
        self._internal = None  # rebuilt (bumplessly) when next needed
        self._internal_live = False
        if "wob_kn" in names:
            self.log("info", f"WOB -> {cfg.wob_kn:g} kN from step {tw.steps} (t = {tw.t:.3f} s)")
        return sorted(names)

    # ------------------------------------------------------------------ commands
    def begin_sample(self, wall: float | None = None) -> None:
        """State k is being published (at wall time ``wall`` [s], for the watchdog's :meth:`silence`;
        None: not tracked): forget the replies to earlier samples."""
        self.replies = []
        self._writers = set()
        k = self._sample_idx = self.twin.steps
        u = self._unanswered
        # (a sample sent again keeps its first time; a full record keeps its oldest: that is the silence)
        if wall is not None and (not u or u[-1][0] != k) and len(u) < UNANSWERED_MAX:
            u.append((k, float(wall)))

    # ------------------------------------------------------------------ the watchdog's silence
    def watch_from(self, wall: float) -> None:
        """Real time: the clock starts at ``wall`` [s] (the controller answered once, or the start-up
        wait gave up): no silence counts from before it."""
        self._watch_from = float(wall)

    def excuse(self, seconds: float) -> None:
        """The plant itself stalled for ``seconds`` [s] (its periods slipped): neither receiving nor
        publishing, so that time is no silence of the controller's (its replies to the samples sent
        before the stall may still be on their way)."""
        s = float(seconds)
        if s > 0:
            self._unanswered = deque((k, w + s) for k, w in self._unanswered)
            self._last_reply_wall += s
            self._watch_from += s

    def silence(self, now: float) -> float:
        """Real time: how long [s, wall] the controller has left a published sample unanswered at ``now``.

        0 when every sample published (with its wall time, :meth:`begin_sample`) has been answered
        (replies answer the samples in order); else the time since the oldest unanswered one went out,
        but never more than since the last reply (a reply is a sign of life, whichever sample it
        answers) nor since :meth:`watch_from`, less any stall of the plant's own (:meth:`excuse`). A
        controller cannot answer samples that were never sent: a plant that published nothing for a
        while (descheduled, a GC pause, SIGSTOP) does not make its controller silent."""
        if not self._unanswered:
            return 0.0
        return max(0.0, now - max(self._unanswered[0][1], self._last_reply_wall, self._watch_from))

    def check_command(self, value: Any) -> float | None:
        """A commanded torque [N m] (speed mode: a speed reference [rad/s]) if acceptable, else None
        (rejected and counted)."""
        if self.speed_mode:
            name, unit, bound_name, bound, held = ("speed_ref", "rad/s", "max_speed_ref_rad_s",
                                                   self.settings.max_speed_ref_rad_s, "reference")
        else:
            name, unit, bound_name, bound, held = ("torque_cmd", "N m", "max_torque_cmd_nm",
                                                   self.settings.max_torque_cmd_nm, "command")
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)):
            self.rejected_commands += 1
            self.log("warning", f"rejected non-finite {name} {value!r} (held the last good {held})")
            return None
        if abs(value) > bound:
            self.rejected_commands += 1
            self.implausible_commands += 1
            self.log("warning", f"rejected implausible {name} {value:.6g} {unit} (beyond {bound_name} = "
                                f"{bound:g} {unit}; held the last good {held})")
            return None
        return float(value)

    def offer(self, value: Any, writer: Hashable | None = None, wall: float | None = None) -> None:
        """One ``torque_cmd`` reply to the current sample, from ``writer`` (None: unknown), received at
        wall time ``wall`` [s] (for :meth:`silence`; None: not tracked)."""
        if writer is not None:
            self._writers.add(writer)
            other = (not self.fallback_active and self._locked is not None and writer != self._locked)
            if len(self._writers) > 1 or other:
                self.set_conflict(f"{len(self._writers) if len(self._writers) > 1 else 2} writers answering")
        v = self.check_command(value)
        self.replies.append(v)
        j = self._sample_idx if self._next_ord is None else min(self._next_ord, self._sample_idx)
        self._next_ord = j + 1
        u = self._unanswered
        while u and u[0][0] <= j:  # this reply answers sample j, and so every one before it
            u.popleft()
        if wall is not None:
            self._last_reply_wall = float(wall)
        if v is not None:
            self.last_good_cmd = v
            self._slots[j] = v

    def set_conflict(self, detail: str) -> None:
        """Start (or keep) a conflict: more than one controller publishes torque commands."""
        if self.conflict is None:
            self.conflicts += 1
            self.conflict = f"{self.conflict_text} ({detail}): refusing its commands until one publisher is left"
            self.log("error", f"{self.conflict} at t = {self.twin.t:.3f} s (step {self.twin.steps})")

    def clear_conflict(self) -> bool:
        """The graph shows one publisher again: accept commands again (after a re-sync). True if one was active."""
        if self.conflict is None:
            return False
        self.conflict = None
        self._locked = None
        self._sync = 0
        self.replies = []
        self._writers = set()
        self.log("info", f"one publisher on {self.command_topic} again at t = {self.twin.t:.3f} s")
        return True

    def _lock(self) -> None:
        if len(self._writers) == 1:
            self._locked = next(iter(self._writers))

    def limit(self, torque: float) -> float:
        """Clamp to the drive's torque limit (counted)."""
        lim = self.cfg.controller.torque_limit_nm
        if abs(torque) > lim:
            self.clamped_commands += 1
            return math.copysign(lim, torque)
        return torque

    # ------------------------------------------------------------------ watchdog
    def trip(self, why: str) -> None:
        self.watchdog_trips += 1
        self.fallback_active = True
        self._sync = 0
        self._locked = None
        self._answers.clear()  # the delay line starts again, full of the first command after the resume
        self._next_ord = None  # real time, after a silence: the next reply answers the latest sample
        self.log("warning", f"watchdog: {why}; fallback '{self.fallback}' at t = {self.twin.t:.3f} s")

    def resume(self) -> None:
        self.fallback_active = False
        self._internal_live = False
        self._lock()
        self.log("info", f"controller answers again: closed loop resumed at t = {self.twin.t:.3f} s")

    def fallback_torque(self, kind: str | None = None) -> float:
        """The fallback's torque for the next period [N m] (``kind``: default the ``fallback`` setting).

        Speed mode: the fallback's speed reference [rad/s] (:meth:`fallback_reference`)."""
        kind = kind or self.fallback
        tw = self.twin
        if self.speed_mode:
            return self.fallback_reference(kind)
        if kind == "zero":
            self._internal_live = False
            return 0.0
        if kind == "hold":
            self._internal_live = False
            return tw.torque_nm
        if self._internal is None or not self._internal_live:
            c = self.cfg.controller
            self._internal = PIController(ControllerConfig(strategy=c.strategy, kp=c.kp, ki=c.ki,
                                                           torque_limit_nm=c.torque_limit_nm,
                                                           control_period_s=self.period_s,
                                                           mobility=c.mobility, hp_tau_s=c.hp_tau_s),
                                          self.cfg.omega_set, self.cfg.string.ir_kg_m2, self.cfg.string.pipe_impedance)
            # bumpless: the integral carries on the torque applied so far, as a PI that sent it would
            self._internal.z = bumpless_integral(c.kp, c.ki, tw.torque_nm, self.cfg.omega_set - self._w_last,
                                                 self.period_s)
            self._internal_live = True
        return self._internal.update(tw.top_speed, self.period_s)

    def fallback_reference(self, kind: str | None = None) -> float:
        """Speed mode: the fallback's reference for the next period [rad/s]. ``hold`` and ``internal``
        hold the last applied reference; ``zero`` ramps it to 0 at ``max(omega_set, 1) / SPEED_FALLBACK_STOP_S``
        rad/s per second (never past 0)."""
        kind = kind or self.fallback
        last = self.twin.speed_ref
        if kind != "zero":
            return last
        dv = max(abs(self.cfg.omega_set), 1.0) / SPEED_FALLBACK_STOP_S * self.period_s
        return math.copysign(max(0.0, abs(last) - dv), last) if last != 0.0 else 0.0

    # ------------------------------------------------------------------ choosing the torque
    def lockstep_command(self, answered: bool, why: str = "no torque_cmd reply") -> float:
        """Closed lock-step loop: the reply's torque (``answered``), or trip and take the fallback's."""
        if not answered:
            self.trip(why)
            return self.fallback_torque()
        self._lock()
        v = self.replies[0]
        return self._delayed(v if v is not None else self.last_good_cmd)

    def _delayed(self, cmd: float) -> float:
        """The latency rule: ``cmd`` answers sample k (the current state); apply the answer to sample k - delay.

        The line starts full of the first command (as the offline step's delay line does)."""
        if self.delay == 0:
            return cmd
        k = self.twin.steps
        if not self._answers:
            for j in range(k - self.delay, k):
                self._answers[j] = cmd
        self._answers[k] = cmd
        return self._answers.pop(k - self.delay)

    def paced_command(self) -> float:
        """Lock-step on the fallback, paced at real time: the newest good reply or the fallback; may resume."""
        good = [v for v in self.replies if v is not None]
        one = len(self.replies) == 1 and len(self._writers) <= 1
        w = next(iter(self._writers)) if self._writers else None
        if one and (self._sync == 0 or w == self._sync_writer):
            self._sync += 1
            self._sync_writer = w
        else:
            self._sync = 0
        if self.conflict is not None:
            return self.fallback_torque()
        torque = good[-1] if good else self.fallback_torque()
        if good:
            self._internal_live = False
        if self._sync >= self.settings.sync_to_resume:
            self.resume()
        return torque

    def realtime_command(self, silent_s: float, watchdog_timeout_s: float, first: bool) -> float:
        """Real time, the latency rule: the torque for the period from the current state k [N m].

        Replies answer the samples in order (one reply per sample, the contract; a second one to
        the same sample replaces the first); the answer to sample k - delay is applied if it came
        before this tick. A period whose answer is not there (late, rejected, or a catch-up
        period whose sample went out late) is *bridged* by the fallback (the internal
        loop, bumpless from the last applied torque; ``hold``: that torque), never by a stale
        command held over again (with the stiff gains at 100 Hz that is an unstable one-period
        delay). Too many such periods in ``degrade_window_s`` (a fraction above
        ``degrade_late_fraction``) hand over to the internal speed loop (:attr:`degraded`) until
        one whole window is answered in time again. No reply for ``watchdog_timeout_s`` trips the
        watchdog. ``silent_s`` [s]: the controller's silence (:meth:`silence`: wall time since the
        oldest sample still unanswered went out, 0 when all are answered); ``first``: the tick's first step.
        """
        if self.conflict is not None:
            if not self.fallback_active:
                self.trip(self.conflict)
            return self.fallback_torque()
        k = self.twin.steps
        if self._slots and not self._slots_started:  # the delay line starts full of the first answer
            j0 = min(self._slots)
            for j in range(j0 - self.delay, j0):
                self._slots[j] = self._slots[j0]
            self._slots_started = True
        if first and not self.replies:
            self.late_commands += 1
        cmd = self._slots.pop(k - self.delay, None)
        for j in [j for j in self._slots if j < k - self.delay]:  # came after their period: bridged, dropped
            del self._slots[j]
        self._health.append(cmd is not None)
        if cmd is None and silent_s > watchdog_timeout_s and (not self.fallback_active or self.degraded is not None):
            # no reply at all for the watchdog's time: the controller is gone. That is the watchdog's
            # verdict, whether or not its lateness had already handed over (then the trip replaces it)
            self.degraded = None
            self.trip(f"no torque_cmd for {silent_s:.3f} s")
            return self.fallback_torque()
        if self.degraded is not None:
            self.degraded_steps += 1
            if len(self._health) == self._health.maxlen and all(self._health):
                self.log("info", f"hand-back: the external controller answered every period in time for "
                                 f"{self.settings.degrade_window_s:g} s; closed loop resumed at "
                                 f"t = {self.twin.t:.3f} s")
                self.degraded = None
                self.resume()
            else:
                return self.fallback_torque("internal")
        elif not self.fallback_active and len(self._health) == self._health.maxlen:
            bad = self._health.count(False) / len(self._health)
            if bad > self.settings.degrade_late_fraction:
                self.handovers += 1
                self.degraded = (f"{bad:.0%} of the last {self.settings.degrade_window_s:g} s of periods had no "
                                 f"command in time (late or rejected)")
                self.log("warning", f"hand-over to the internal speed loop: {self.degraded} at t = {self.twin.t:.3f} s;"
                                    f" hand-back after {self.settings.degrade_window_s:g} s answered in time")
                return self._hand_over()
        if not self.fallback_active and self.degraded is None and not self.speed_mode and self._growing():
            self.handovers += 1
            self.degraded = ("the top-speed error more than doubled within 0.05 s, beyond 20 % of the set speed "
                             "(an unstable loop: more command delay than KP dt / Ir allows?)")
            self.log("warning", f"hand-over to the internal speed loop: {self.degraded} at t = {self.twin.t:.3f} s")
            return self._hand_over()
        if cmd is not None:
            if self.fallback_active:
                self.resume()
            self._lock()
            self._internal_live = False
            return cmd
        if not self.fallback_active:
            self.bridged_periods += 1
        return self.fallback_torque()

    def _hand_over(self) -> float:
        self._health.clear()
        self._err, self._err_prev, self._growths = [], None, 0
        self.fallback_active = True
        self.degraded_steps += 1
        return self.fallback_torque("internal")

    def _growing(self) -> bool:
        """The external loop's top-speed error grows fast: over 2x from one 0.05 s window to the next,
        beyond 20 % of the set speed (an unstable sampled loop grows 1.15x per period at KP dt / Ir = 1.33
        one period late, and a spin-up under it overshoots at once; stick-slip's swings, seconds long,
        and a healthy spin-up's decay do not: no 60 s run of stiff, SoftSpeed or ZTorque at 40-200 rpm
        and 100-300 kN triggers it)."""
        self._err.append(abs(self.cfg.omega_set - self.twin.top_speed))
        if len(self._err) < self._err_n:
            return False
        cur, self._err = max(self._err), []
        prev, self._err_prev = self._err_prev, cur
        if prev is not None and cur > 2.0 * prev and cur > 0.2 * self.cfg.omega_set:
            self._growths += 1
        else:
            self._growths = 0
        return self._growths >= 1

    # ------------------------------------------------------------------ stepping
    def step(self, torque: float) -> bool:
        """Advance one period with ``torque`` (clamped; speed mode: to the speed reference ``torque`` [rad/s],
        no clamp); False (and ``fault`` set) on a blow-up."""
        self._w_last = self.twin.top_speed
        if self.fallback_active:
            self.fallback_steps += 1
        try:
            if self.speed_mode:
                self.twin.step_speed(torque)
            else:
                self.twin.step(self.limit(torque))
        except BlowUpError as err:
            self.set_fault(str(err))
            return False
        self._sev.append(self.twin.bit_speed)
        return True

    def set_fault(self, why: str) -> None:
        if self.fault is None:
            self.fault = f"{why} at t = {self.twin.t:.3f} s (step {self.twin.steps})"
            self.log("error", f"FAULT: {self.fault}; holding, no more data published")

    def finish(self) -> None:
        """The run is complete; a severity beyond the physical bound is a fault, not a result."""
        self.finished = True
        s = self.severity()
        if self.fault is None and not (math.isnan(s) or s <= SEVERITY_BOUND):
            self.set_fault(f"severity {s:.6g} beyond the physical bound {SEVERITY_BOUND:g} (speeds over "
                           f"{SEVERITY_BOUND:g}x the set speed)")

    @property
    def exit_code(self) -> int:
        """The plant process's exit status for this run: 1 after a fault (a numerical blow-up, a
        severity beyond the physical bound, another twin's clock), else 0 (a bounded run that ended,
        or one ended on request: the report's ``complete`` tells the two apart)."""
        return 1 if self.fault is not None else 0

    # ------------------------------------------------------------------ results
    def severity(self) -> float:
        """Stick-slip severity (Eq. 33) over the window [-]; NaN before two states."""
        if len(self._sev) < 2 or not self.cfg.omega_set > 0:
            return float("nan")
        w = np.fromiter(self._sev, float)
        return float((w.max() - w.min()) / (2.0 * self.cfg.omega_set))

    @property
    def severity_window_s(self) -> float:
        return (len(self._sev) - 1) * self.period_s

    def counters(self) -> dict[str, int]:
        return {
            "watchdog_trips": self.watchdog_trips,
            "rejected_commands": self.rejected_commands,
            "implausible_commands": self.implausible_commands,
            "unsolicited_replies": self.unsolicited_replies,
            "clamped_commands": self.clamped_commands,
            "late_commands": self.late_commands,
            "deadline_misses": self.deadline_misses,
            "slipped_periods": self.slipped_periods,
            "conflicts": self.conflicts,
            "bridged_periods": self.bridged_periods,
            "handovers": self.handovers,
        }

    def report(self, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The run's report: state, severity, counters, flags (+ the host's ``extra`` timing figures)."""
        tw = self.twin
        r: dict[str, Any] = {
            "sim_time_s": tw.t,
            "steps": tw.steps,
            "wob_kn": tw.wob_n / 1e3,
            "set_speed_rpm": self.cfg.set_speed_rpm,
            "severity": self.severity(),
            "severity_window_s": self.severity_window_s,
            "fallback": self.fallback,
            "fallback_active": self.fallback_active,
            "command_delay_periods": self.delay,
            "degraded": self.degraded,
            "degraded_s": self.degraded_steps * self.period_s,
            "fallback_s": self.fallback_steps * self.period_s,
            "max_torque_cmd_nm": self.settings.max_torque_cmd_nm,
            "top_drive_mode": self.settings.command,
            "command_topic": self.command_topic,
            **self.counters(),
            "complete": self.finished,
            "conflict": self.conflict,
            "fault": self.fault,
        }
        if extra:
            r.update(extra)
        return r


def write_summary(path: str | os.PathLike[str], report: Mapping[str, Any]) -> None:
    """Write ``report`` as JSON to ``path`` atomically (readers never see half a file)."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(dict(report), indent=2, default=str))
    os.replace(tmp, p)
