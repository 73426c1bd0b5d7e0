"""Health of the node suite over real DDS: watchdog fallback, restart, bad parameters, clean exits, faults."""

from __future__ import annotations

import json
import math
import os
import signal

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock

from rosutil import RosProbe, diagnostics_values, start_controller, start_plant

pytestmark = pytest.mark.ros


def _sim_time(clock) -> float:
    c = clock.msgs[-1].clock
    return c.sec + 1e-9 * c.nanosec


def test_controller_killed_watchdog_fallback_then_restart_resumes(tmp_path, private_domain, ros_env):
    summary = tmp_path / "summary.json"
    with RosProbe() as probe:
        diag = probe.collect("/diagnostics", DiagnosticArray, depth=1000)
        clock = probe.collect("/clock", Clock, depth=10)
        top = probe.collect("top_drive/speed", depth=100000)
        plant_diag = lambda: diagnostics_values(diag, "plant")  # noqa: E731
        with start_plant({"wob_kn": 191.0, "reply_timeout_s": 0.3, "summary_path": str(summary)}) as plant:
            ctrl = start_controller({"wob_kn": 191.0})
            probe.spin_until(lambda: len(clock) and _sim_time(clock) > 2.0, 60.0, "2 s of sim time")
            ctrl.kill()  # SIGKILL: no goodbye on the graph
            probe.spin_until(lambda: any(d["fallback_active"] == "True" for d in plant_diag()), 30.0,
                             "the plant's watchdog to trip")
            tripped = [d for d in plant_diag() if d["fallback_active"] == "True"][0]
            assert int(tripped["watchdog_trips"]) >= 1 and tripped["level"] == "1"  # WARN
            t_trip = _sim_time(clock)
            probe.spin_until(lambda: _sim_time(clock) > t_trip + 0.5, 30.0, "sim time to go on in the fallback")
            n_fallback = len(top)
            with start_controller({"wob_kn": 191.0}) as ctrl2:
                probe.spin_until(lambda: plant_diag()[-1]["fallback_active"] == "False", 60.0,
                                 "the plant to resume closed loop with the restarted controller")
                t_resume = _sim_time(clock)
                probe.spin_until(lambda: any(int(d["replies"]) > 0 and d["strategy"] == "stiff"
                                             for d in diagnostics_values(diag, "controller")), 30.0,
                                 "the controller's diagnostics")
                probe.spin_until(lambda: _sim_time(clock) > t_resume + 1.0, 30.0, "1 s of lock-step after resuming")
                assert plant.alive() and ctrl2.alive()
                assert plant.stop(signal.SIGTERM) == 0, plant.output()  # SIGTERM: clean exit 0
                assert ctrl2.stop(signal.SIGINT) == 0, ctrl2.output()  # Ctrl-C: clean exit 0
    rep = json.loads(summary.read_text())  # the plant's final report, written on SIGTERM
    assert rep["watchdog_trips"] >= 1 and not rep["fallback_active"] and rep["fault"] is None
    speeds = top.data
    assert all(math.isfinite(w) for w in speeds) and len(speeds) > n_fallback
    # the internal speed loop kept the top drive near the set speed while the controller was away
    omega = 120 * math.pi / 30
    assert abs(sum(speeds[-50:]) / 50 - omega) < 0.2 * omega


def test_bad_parameters_rejected_with_a_reason_nodes_survive(ros_env):
    with RosProbe() as probe:
        top = probe.collect("top_drive/speed", depth=100000)
        cmd = probe.collect("top_drive/torque_cmd", depth=100000)
        # not a watchdog test: a reply later than 0.5 s of wall time (a loaded machine) must not put the
        # plant on its fallback (which holds the plant's own 120 rpm) while the drive is to follow 90 rpm
        with start_plant({"wob_kn": 191.0, "reply_timeout_s": 10.0}) as plant, \
                start_controller({"wob_kn": 191.0}) as ctrl:
            probe.spin_until(lambda: len(top) > 10, 60.0, "the closed loop to run")
            (r,) = probe.set_params("/plant_node", {"stochastic": True})  # rock turns stochastic while running
            assert r.successful, r.reason
            bad_plant = [({"wob_kn": -5.0}, ""), ({"nu2": 1.0}, "nu2"), ({"seed": 3}, "read-only"),
                         ({"fallback": "bogus"}, "fallback"), ({"wob_kn": 200}, "type"),
                         ({"ir_kg_m2": 1000.0}, "read-only")]
            for values, why in bad_plant:
                (r,) = probe.set_params("/plant_node", values)
                assert not r.successful and r.reason, (values, r)
                assert why.lower() in r.reason.lower(), (values, r.reason)
            for values, why in [({"set_speed_rpm": math.nan}, "range"), ({"strategy": "bogus"}, "stiff"),
                                ({"stiff.kp": -1.0}, "")]:
                (r,) = probe.set_params("/controller_node", values)
                assert not r.successful and r.reason, (values, r)
                assert why in r.reason, (values, r.reason)
            assert probe.get_params("/plant_node", ["wob_kn", "seed"]) == {"wob_kn": 191.0, "seed": 0}
            # a good change still works: set speed 120 -> 90 rpm, bumpless, and the drive follows
            probe.spin_until(lambda: len(cmd) > 150, 60.0, "the torque commands to flow to the probe")
            n_before = len(cmd)
            (r,) = probe.set_params("/controller_node", {"set_speed_rpm": 90.0})
            assert r.successful, r.reason
            n = len(top)
            probe.spin_until(lambda: len(top) > n + 800, 60.0, "8 s more sim time")
            tail = top.data[-100:]
            # (the logs say why if not: the plant on its fallback holds its own 120 rpm)
            assert abs(sum(tail) / len(tail) - 90 * math.pi / 30) < 0.5, \
                (sum(tail) / len(tail), plant.output()[-3000:], ctrl.output()[-2000:])
            # bumpless: no step in the command (a plain PI would jump by KP x 30 rpm = 377 kN m;
            # the bumpless one moves 4 kN m in that period)
            u = cmd.data[n_before - 50:]
            assert max(abs(b - a) for a, b in zip(u, u[1:])) < 50e3
            assert plant.alive() and ctrl.alive()
            assert plant.stop(signal.SIGINT) == 0 and ctrl.stop(signal.SIGTERM) == 0


def test_blow_up_is_a_fault_the_plant_holds_and_reports(ros_env, capfd):
    """50 Hz control is unstable for the stiff gains (KP dt / Ir = 2.67 > 2): the plant must fault cleanly."""
    from drill_twin.cli.up import run_closed_loop

    code = run_closed_loop("stiff", "lockstep", 60.0, overrides={"control_rate_hz": 50.0}, env=ros_env)
    out, err = capfd.readouterr()  # the children's logs too
    assert code == 1
    assert "FAULT" in out and "blow-up" in out
    assert "severity not reported" in out  # a faulted run prints no severity number
    assert "UNSTABLE" in out + err  # controller_node warned at start: KP dt / Ir >= 2


def _plant_errors(diag):
    return [d for d in diagnostics_values(diag, "plant") if d["level"] == "2"]


def test_second_controller_lockstep_refuses_to_step_reports_and_resumes(tmp_path, ros_env):
    """Two controllers on top_drive/torque_cmd: ERROR, no step taken, until one of them is gone."""
    from drill_twin.runtime.supervisor import CONFLICT_TEXT

    summary = tmp_path / "summary.json"
    with RosProbe() as probe:
        diag = probe.collect("/diagnostics", DiagnosticArray, depth=1000)
        clock = probe.collect("/clock", Clock, depth=100000)
        with start_plant({"wob_kn": 191.0, "summary_path": str(summary)}) as plant, \
                start_controller({"wob_kn": 191.0}):
            probe.spin_until(lambda: len(clock) and _sim_time(clock) > 1.0, 60.0, "1 s of sim time")
            with start_controller({"wob_kn": 191.0}, ros_args=["-r", "__node:=second_controller"],
                                  name="controller2") as second:
                probe.spin_until(lambda: len(_plant_errors(diag)) >= 3, 60.0, "three ERROR diagnostics")
                errors = _plant_errors(diag)
                assert all(CONFLICT_TEXT in d["message"] for d in errors), errors
                assert len({d["steps"] for d in errors}) == 1  # not one step while the conflict lasts
                n_clock = len(clock)
                probe.spin_until(lambda: CONFLICT_TEXT in plant.output(), 30.0, "the plant's log line")
                assert len(clock) == n_clock  # no /clock tick either
                stuck = int(errors[-1]["steps"])
                assert second.stop(signal.SIGINT) == 0, second.output()
            probe.spin_until(lambda: _sim_time(clock) > stuck * 0.01 + 1.0, 60.0, "lock-step to go on with one")
            assert plant.stop(signal.SIGINT) == 0, plant.output()
    rep = json.loads(summary.read_text())
    assert rep["conflicts"] == 1 and rep["conflict"] is None and rep["fault"] is None


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_up_with_an_orphan_controller_on_the_graph_exits_non_zero(mode, ros_env):
    """A controller left over (an orphan of an earlier twin) + `up`: `up` says so and exits 1.

    (Lock-step refuses to step; real time falls back: either way the plant reports the
    conflict once it sees the orphan's replies, and `up` stops the twin.) `up` runs with no
    duration: it ends only on the conflict. Whether the plant has discovered the orphan when
    its handshake ends is up to DDS discovery (here the orphan was found at the start in half
    of the runs, else 1-2 s of wall later); a bounded run (60 s of sim time, 6 s of wall in
    lock-step) could end before that on a loaded machine, and did once in CI."""
    import subprocess

    from rosutil import PY
    from drill_twin.runtime.supervisor import CONFLICT_TEXT

    with start_controller({"wob_kn": 191.0}, lockstep=mode == "lockstep", ros_args=["-r", "__node:=orphan_controller"],
                          name="orphan") as orphan:
        up = subprocess.Popen([PY, "-m", "drill_twin", "up", "--mode", mode, "-p", "wob_kn:=191.0"], env=ros_env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            stdout, stderr = up.communicate(timeout=300)
        except subprocess.TimeoutExpired:  # never saw the conflict: stop the twin (up and its nodes) first
            os.killpg(up.pid, signal.SIGINT)
            stdout, stderr = up.communicate(timeout=60)
            raise AssertionError("up never saw the orphan's conflict in 300 s:\n" + stdout[-3000:] + stderr[-3000:])
        assert orphan.alive()
    assert up.returncode == 1, stdout[-3000:] + stderr[-3000:]
    assert CONFLICT_TEXT in stderr and CONFLICT_TEXT in stdout, stderr[-3000:]


_FROZEN_READER = """
import sys, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
rclpy.init()
n = Node("frozen_reader")
n.create_subscription(Float64, "dmm/bit_speed", lambda m: None, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
rclpy.spin(n)
"""


_LONG_LEASE_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="frozen_reader" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>3600</sec></leaseDuration>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def test_a_reader_that_never_acknowledges_is_reported_and_not_waited_for_forever(tmp_path, private_domain, ros_env):
    """The end of a bounded run waits for every reader's acknowledgement, bounded by ack_timeout_s, and says who did not."""
    import subprocess

    from rosutil import PY, loopback_env

    summary = tmp_path / "summary.json"
    # A stopped process stops announcing itself: after its participant's lease (20 s by default)
    # the plant would drop the frozen reader as gone, and on a slow machine the run can outlast
    # that. A lease of an hour keeps it matched however long the run takes (a condition, not a race).
    profile = tmp_path / "frozen_reader_profile.xml"
    profile.write_text(_LONG_LEASE_PROFILE)
    env = loopback_env({"FASTDDS_DEFAULT_PROFILES_FILE": str(profile), "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)})
    reader = subprocess.Popen([PY, "-c", _FROZEN_READER], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        with RosProbe() as probe:
            clock = probe.collect("/clock", Clock, depth=100000)
            probe.wait_for_subscribers("dmm/bit_speed", timeout=60)
            with start_controller({"wob_kn": 191.0}), \
                    start_plant({"wob_kn": 191.0, "duration_s": 30.0, "ack_timeout_s": 2.0, "min_dmm_subscribers": 1,
                                 "summary_path": str(summary), "reply_timeout_s": 5.0}) as plant:
                probe.spin_until(lambda: len(clock) and _sim_time(clock) > 0.5, 60.0, "the run to start")
                reader.send_signal(signal.SIGSTOP)  # alive and matched, but it acknowledges nothing more
                probe.spin_until(lambda: not plant.alive(), 120.0, "the plant to end its run", procs=[plant])
                assert plant.wait(5) == 0, plant.output()
                log = plant.output()
    finally:
        reader.kill()
        reader.wait(10)
    rep = json.loads(summary.read_text())
    assert rep["complete"] and "/dmm/bit_speed" in rep["unacked_topics"], rep["unacked_topics"]
    assert "not every reader acknowledged" in log and "ack_timeout_s" in log
