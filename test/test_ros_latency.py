"""The latency rule over DDS: a controller that answers late on purpose, the spin-up bound
of a default real-time run, a second sim-time twin in one domain. Behaviour, not timing."""

from __future__ import annotations

import json
import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray

from rosutil import ExternalController, RosProbe, diagnostics_values, start_controller, start_plant

pytestmark = pytest.mark.ros

KP_OMEGA = 120e3 * 120 * math.pi / 30  # the stiff PI's spin-up command [N m]


def test_a_controller_answering_one_sample_late_is_handed_over_and_the_run_stays_bounded(tmp_path, ros_env):
    """Sample 0 is answered at once (the real-time clock starts on the first reply, as a drive is
    enabled); every later reply is sent only when the next sample comes: no period after the first
    has its answer in time.

    (The plant waits for the controller as long as it takes: a short ``startup_timeout_s`` made the
    handshake a race with discovery, and a run that started on the fallback before this probe's
    readers matched lost its first samples.)"""
    from drill_twin.core.simulate import make_controller
    from drill_twin.config import load_twin_config

    summary = tmp_path / "summary.json"
    ctrl = make_controller(load_twin_config())
    pending: list[float] = []
    calls = [0]

    def late_law(w: float) -> float | None:
        u = ctrl.update(w, 0.01)
        calls[0] += 1
        if calls[0] == 1:
            return u  # sample 0: the first reply, in time
        pending.append(u)
        return pending.pop(0) if len(pending) > 1 else None  # the previous sample's command

    with RosProbe() as probe:
        diag = probe.collect("/diagnostics", DiagnosticArray, depth=1000)
        torque = probe.collect("top_drive/torque")
        ExternalController(probe, late_law)
        # created last: the plant awaits it (await_subscriber), and so every reader of this probe is
        # matched before state 0's samples go out (a reader matched later never gets them)
        probe.collect("dmm/bit_speed")
        with start_plant({"mode": "realtime", "duration_s": 3.0, "summary_path": str(summary),
                          "await_subscriber": probe.node.get_name()}) as plant:
            probe.spin_until(lambda: not plant.alive(), 120.0, "the 3 s real-time run to end", procs=[plant])
            assert plant.wait(10) == 0, plant.output()
            assert "controller matched after" in plant.output(), plant.output()  # not a start on the fallback
            rep = json.loads(summary.read_text())
            # every state's torque, 0..N (the plant exits once its readers acknowledged them)
            probe.spin_until(lambda: len(torque) == rep["steps"] + 1, 10.0, "every top_drive/torque sample")
    assert rep["fault"] is None and rep["rejected_commands"] == 0
    assert rep["handovers"] >= 1 and rep["degraded_s"] > 0.5 and rep["bridged_periods"] >= 50
    warn = [d for d in diagnostics_values(diag, "plant") if "handed over to the internal speed loop" in d["message"]]
    assert warn and all(d["level"] == "1" for d in warn)  # WARN
    assert torque.data and max(abs(t) for t in torque.data) <= 1.01 * KP_OMEGA


def test_the_wait_for_the_first_reply_is_no_period_of_the_dmm_statistics(tmp_path, ros_env):
    """State 0 goes out before the plant waits for the first reply; the clock (and the DMM's period
    statistics) start when it comes. Here it comes 2 s late on purpose: an interval across that
    wait would read as a 2000 ms period, 100 missed (a healthy run's summary said "missed periods
    6, max 122 ms" from it)."""
    from drill_twin.core.simulate import make_controller
    from drill_twin.config import load_twin_config

    summary = tmp_path / "summary.json"
    ctrl = make_controller(load_twin_config())
    first: list[float] = []

    def law(w: float) -> float | None:
        u = ctrl.update(w, 0.01)
        if not first:
            first.append(u)
            return None  # held back: sent by hand below
        return u

    with RosProbe() as probe:
        ext = ExternalController(probe, law)
        probe.collect("dmm/bit_speed")
        with start_plant({"mode": "realtime", "duration_s": 2.0, "summary_path": str(summary),
                          "await_subscriber": probe.node.get_name()}) as plant:
            probe.spin_until(lambda: bool(first), 120.0, "sample 0", procs=[plant])
            probe.spin_for(2.0)  # the hold under test, not a wait for an event
            ext._held.append(first[0])
            ext._flush()
            probe.spin_until(lambda: not plant.alive(), 120.0, "the 2 s real-time run to end", procs=[plant])
            assert plant.wait(10) == 0, plant.output()
    rep = json.loads(summary.read_text())
    assert rep["fault"] is None and rep["steps"] == 200
    assert rep["dmm_jitter_max_ms"] < 1000.0 and rep["dmm_missed_periods"] < 50, rep


def test_a_default_realtime_run_never_commands_beyond_the_spin_up(tmp_path, ros_env):
    summary = tmp_path / "summary.json"
    with RosProbe() as probe:
        torque = probe.collect("top_drive/torque")
        cmd = probe.collect("top_drive/torque_cmd")
        probe.collect("dmm/bit_speed")  # so the plant can await this probe: every sample must reach it
        with start_controller(lockstep=False) as c, \
                start_plant({"mode": "realtime", "duration_s": 3.0, "summary_path": str(summary),
                             "await_subscriber": probe.node.get_name()}) as plant:
            probe.spin_until(lambda: not plant.alive(), 120.0, "the 3 s real-time run to end", procs=[plant, c])
            assert plant.wait(10) == 0, plant.output()
            rep = json.loads(summary.read_text())
            probe.spin_until(lambda: len(torque) == rep["steps"] + 1, 10.0, "every top_drive/torque sample")
            assert rep["kernels_ready_s"] >= 0 and "kernels ready in" in plant.output()
            assert "kernels ready in" in c.output()
    assert rep["fault"] is None and rep["rejected_commands"] == 0 and rep["implausible_commands"] == 0
    # from rest, the stiff PI's largest command is its first; bridged periods never push past it
    assert cmd.data and max(abs(u) for u in cmd.data) <= 1.01 * KP_OMEGA
    assert max(abs(t) for t in torque.data) <= 1.01 * KP_OMEGA


def test_a_second_sim_time_twin_in_one_domain_refuses_to_start(tmp_path, ros_env):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    summary = tmp_path / "summary.json"
    with RosProbe() as probe:
        probe.node.create_publisher(Clock, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        # a controller created after the /clock writer: the plant's handshake ends once it has matched
        # this one, and a participant announces its endpoints in order, so the /clock writer is on the
        # plant's graph by then (a start-up timeout instead raced discovery)
        ExternalController(probe, lambda w: 0.0)
        with start_plant({"duration_s": 1.0, "summary_path": str(summary)}) as plant:
            probe.spin_until(lambda: not plant.alive(), 60.0, "the plant to refuse", procs=[plant])
            assert plant.wait(10) == 1, plant.output()
    rep = json.loads(summary.read_text())
    assert "another sim-time source publishes /clock" in rep["fault"] and rep["steps"] == 0


# A real-time run from a cold kernel cache (every kernel compiled before the clock starts) is
# test_kernel_cache.py's: its edited copy of the package is that cold cache, so one compile serves
# both that test and the stale-cache one.
