"""A stall of the real-time plant itself (SIGSTOP: as a descheduled process, a GC pause, a CPU hog)
over DDS, with the real controller node: the plant publishes no sample while it is stopped, so the
controller has nothing to answer; the watchdog must not call that silence. Behaviour, not timing."""

from __future__ import annotations

import json
import os
import signal
import textwrap

import pytest

from rosutil import RosProbe, start_controller, start_plant

pytestmark = pytest.mark.ros

STALL_S = 2.0  # each stop of the plant, 4x its watchdog_timeout_s
PERIOD_S = 0.01  # the default control period (100 Hz)

# The stiff PI as a plug-in law that holds its reply back while the file HOLD exists (the controller
# node keeps running and receiving: only its answer waits; SIGSTOPping the controller instead would
# leave its DDS reader to a reliable repair, seconds later, of whatever reached it while stopped).
# HOLD may name a process: then the law lets its reply go as soon as that process, once seen stopped,
# runs again. The release is the controller's own, about a millisecond after the SIGCONT: a release
# by the test process, after it has seen a sample of the woken plant, waits on the test's own
# scheduling, and on a loaded machine that wait alone can be the 20 late periods of a hand-over.
HOLDING_PI = textwrap.dedent("""
    import os, time
    import numpy as np

    HOLD = os.environ["DRILL_TWIN_TEST_HOLD"]

    def _state(pid):
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            return None

    _stopped = set()  # the processes seen stopped: once one runs again, HOLD naming it holds nothing

    def _hold():
        while True:
            try:
                with open(HOLD) as f:
                    text = f.read().strip()
            except FileNotFoundError:
                return
            if text:
                state = _state(int(text))
                if state in ("T", "t"):
                    _stopped.add(text)
                elif text in _stopped or state is None:
                    return
            time.sleep(0.001)

    def make_law(cfg):
        c, w_set = cfg.controller, cfg.omega_set
        def law(w_top, torque_top, t_s, state):
            _hold()
            e = w_set - w_top
            z = state.get("z", np.zeros_like(w_top)) + e * c.control_period_s
            state["z"] = z
            return np.clip(c.kp * e + c.ki * z, -c.torque_limit_nm, c.torque_limit_nm)
        return law
""")


def _stop(probe, proc, stall_s):
    """SIGSTOP ``proc`` for ``stall_s`` of the probe's spinning (the stimulus, not a synchronisation)."""
    os.kill(proc.proc.pid, signal.SIGSTOP)
    try:
        probe.spin_for(stall_s)
    finally:
        os.kill(proc.proc.pid, signal.SIGCONT)


def test_a_plant_stalled_for_longer_than_the_watchdog_timeout_does_not_trip_it(tmp_path, ros_env):
    """Two stops of 2 s (4x the watchdog's 0.5 s): the plant alone, mid-run, with every sample
    answered; then with the reply to its last samples held back until it runs again (the plant
    wakes to unanswered samples it published 2 s ago, by its clock, and to no reply: the one on its
    way, or one that reached it while it was stopped, is the same to the plant). Neither is the
    controller's silence: no trip, and the stops show as the plant's own slipped periods."""
    summary = tmp_path / "summary.json"
    law, hold = tmp_path / "holding_pi.py", tmp_path / "hold"
    law.write_text(HOLDING_PI)
    with RosProbe() as probe:
        speed = probe.collect("top_drive/speed")
        cmd = probe.collect("top_drive/torque_cmd")
        probe.collect("dmm/bit_speed")  # so the plant can await this probe
        with start_controller({"strategy": "plugin", "plugin": f"{law}:make_law"}, lockstep=False,
                              env={"DRILL_TWIN_TEST_HOLD": str(hold)}) as c, \
                start_plant({"mode": "realtime", "duration_s": 5.0, "watchdog_timeout_s": 0.5,
                             "summary_path": str(summary), "await_subscriber": probe.node.get_name()}) as plant:
            procs = [plant, c]

            def next_samples(m, what):
                n = len(speed)
                probe.spin_until(lambda: len(speed) >= n + m, 10.0, what, procs=procs)

            # the loop is closed and running (1 s of answered samples)
            probe.spin_until(lambda: len(cmd) >= 100, 60.0, "100 torque_cmd replies", procs=procs)
            # 1: the plant alone stops, just after a reply (none on its way)
            n = len(cmd)
            probe.spin_until(lambda: len(cmd) > n, 10.0, "the next reply", procs=procs)
            n = len(speed)
            _stop(probe, plant, STALL_S)
            assert len(speed) - n <= 1, "the plant kept publishing through its SIGSTOP"
            next_samples(100, "1 s of samples after the first stop")
            # 2: the controller holds its replies; two samples later the plant stops; the replies go
            # out only once the plant runs again (the law watches the plant's process state)
            hold.touch()
            try:
                next_samples(2, "two samples whose replies are held")
                named = tmp_path / "hold.new"
                named.write_text(str(plant.proc.pid))
                os.replace(named, hold)  # the law reads the whole pid or none
                _stop(probe, plant, STALL_S)
                next_samples(1, "a sample of the woken plant")
            finally:
                hold.unlink(missing_ok=True)
            probe.spin_until(lambda: not plant.alive(), 120.0, "the real-time run to end", procs=procs)
            assert plant.wait(10) == 0, plant.output()
            rep = json.loads(summary.read_text())
            out, cout = plant.output(), c.output()
    assert "plug-in law" in cout  # the holding law answered, not the built-in PI
    # the controller says the samples stopped coming (the plant's stall, not its own)
    assert "no top_drive/speed sample for" in cout and "(the plant or the transport stalled" in cout, cout[-3000:]
    assert rep["fault"] is None and rep["rejected_commands"] == 0
    assert rep["watchdog_trips"] == 0 and "watchdog:" not in out, (out[-3000:], cout[-3000:])
    assert not rep["fallback_active"] and rep["degraded"] is None, (rep, out[-3000:])
    # the stops show as the plant's own: deadline misses and (nearly) their length of slipped periods
    assert rep["deadline_misses"] >= 2
    assert rep["slipped_periods"] >= 0.8 * 2 * STALL_S / PERIOD_S, rep
    assert rep["wall_s"] - rep["sim_time_s"] >= 0.8 * 2 * STALL_S, rep
