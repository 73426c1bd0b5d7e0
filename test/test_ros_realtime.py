"""Real-time mode and `drill-twin up`: closed loop on a wall-clock timer, watchdog, clean exits, recording."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess

import pytest
from diagnostic_msgs.msg import DiagnosticArray

from rosutil import PY, RosProbe, diagnostics_values, start_controller, start_plant

pytestmark = pytest.mark.ros


def test_up_realtime_closed_loop_prints_severity(ros_env):
    r = subprocess.run([PY, "-m", "drill_twin", "up", "--mode", "realtime", "--duration", "2",
                        "--controller", "softspeed", "-p", "wob_kn:=191"],
                       env=ros_env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "severity" in r.stdout and "realtime" in r.stdout, r.stdout
    # (no assertion on watchdog trips: on a loaded machine a scheduler stall over 0.2 s is a real trip)


def test_realtime_watchdog_and_clean_exit_on_sigterm_and_sigint(tmp_path, ros_env):
    summary = tmp_path / "summary.json"
    with RosProbe() as probe:
        bit = probe.collect("dmm/bit_speed")
        diag = probe.collect("/diagnostics", DiagnosticArray, depth=1000)
        with start_plant({"mode": "realtime", "summary_path": str(summary), "fallback": "hold"}) as plant:
            ctrl = start_controller(lockstep=False)
            probe.spin_until(lambda: len(bit) > 25, 60.0, "0.5 s of the DMM stream")
            assert ctrl.stop(signal.SIGTERM) == 0, ctrl.output()  # SIGTERM: exit 0
            probe.spin_until(lambda: any(d["fallback_active"] == "True" for d in diagnostics_values(diag, "plant")),
                             30.0, "the real-time watchdog to trip")
            n = len(bit)
            probe.spin_until(lambda: len(bit) > n + 10, 30.0, "the plant to keep publishing on the fallback")
            assert plant.stop(signal.SIGINT) == 0, plant.output()  # Ctrl-C: exit 0
    rep = json.loads(summary.read_text())
    assert rep["mode"] == "realtime" and rep["watchdog_trips"] >= 1 and rep["fallback_active"]
    assert rep["fault"] is None and all(math.isfinite(w) for w in bit.data)


def test_up_record_spawns_the_recorder_first_and_stops_it_last(tmp_path, ros_env):
    from drill_twin.cli.up import closed_loop

    bag = tmp_path / "bag"
    r = closed_loop("stiff", "lockstep", 1.0, record_dir=str(bag), env=ros_env,
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert r.exit_code == 0 and r.returncodes.get("recorder") == 0, r
    from drill_twin.io.bags import bag_info

    counts = {t.name: t.count for t in bag_info(bag).topics}
    # every sample from step 0 to the end is in the bag, exactly once: the plant and the
    # controller start once they have matched the recorder, writers wait for every reader's
    # acknowledgement before they exit, and the recorder takes what it holds before closing
    assert counts["/dmm/bit_speed"] == 51 and counts["/top_drive/speed"] == 100
    assert counts["/top_drive/torque_cmd"] == 100 and counts["/top_drive/torque"] == 101
    # and the bag starts at step 0: its first DMM samples are the core's
    from drill_twin.config import load_twin_config
    from drill_twin.core.simulate import simulate
    from drill_twin.io.bags import read_float_series

    got = read_float_series(bag, ["/dmm/bit_speed"])["/dmm/bit_speed"].values
    ref = simulate(load_twin_config(), 1.0, start="spinup").w_bit[::2]
    assert list(got) == list(ref)


def test_up_rejects_bad_input_with_one_line(ros_env):
    r = subprocess.run([PY, "-m", "drill_twin", "up", "--duration", "1", "-p", "wob_kn:=-3"],
                       env=ros_env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.startswith("error: ") and r.stderr.count("\n") == 1, r.stderr
    assert "wob_kn" in r.stderr


def test_up_ctrl_c_stops_plant_controller_then_recorder_exit_0(tmp_path, ros_env):
    """Ctrl-C on `up` (SIGINT to it alone: children live in their own sessions) stops all, bag closed,
    and the bag holds every DMM sample the plant published: `up` first asks the plant to finish
    (PLANT_FINISH_SIGNAL), which waits for its readers' acknowledgements (CI's bag once held 25 of
    the 26 or more this probe had seen: the plant, stopped by SIGINT, took the last ones with it).
    The probe is the witness of the bag's tail, not of its start (CI's probe once had fewer samples
    than the 27 in the bag, most likely the first ones: nothing makes the plant wait for it)."""
    from drill_twin.io.bags import bag_info, read_float_series

    bag = tmp_path / "bag"
    with RosProbe() as probe:  # before `up`: a DMM reader whose acknowledgements the plant's finish awaits
        bit = probe.collect("dmm/bit_speed")
        log = tmp_path / "up.log"
        with open(log, "w") as f:
            up = subprocess.Popen([PY, "-m", "drill_twin", "up", "--mode", "realtime", "--record", str(bag)],
                                  env=ros_env, stdout=f, stderr=subprocess.STDOUT, text=True)
        try:
            try:
                probe.spin_until(lambda: len(bit) > 25, 60.0, "the twin to run")
            except AssertionError as err:
                raise AssertionError(f"{err}\n{log.read_text()[-3000:]}") from None
            up.send_signal(signal.SIGINT)
            try:
                up.wait(300)
            except subprocess.TimeoutExpired:
                raise AssertionError(f"up did not stop within 300 s of SIGINT:\n{log.read_text()[-4000:]}") from None
            out = log.read_text()
            info = bag_info(bag)
            got = list(read_float_series(bag, ["/dmm/bit_speed"])["/dmm/bit_speed"].values)
            # the plant waited for this probe's acknowledgements too: its reader holds the bag's tail
            try:
                probe.spin_until(lambda: len(bit) > 0 and bit.data == got[-len(bit):], 30.0,
                                 "the probe's DMM samples to be the bag's last ones")
            except AssertionError as err:
                raise AssertionError(f"{err}: bag {len(got)} samples, ends {got[-5:]}; probe {len(bit)}, "
                                     f"ends {bit.data[-5:]}\n{out[-3000:]}") from None
            probe.spin_for(0.2)
        finally:
            if up.poll() is None:
                up.kill()
    assert up.returncode == 0, out[-3000:]
    assert "severity" in out and "recorded" in out, out[-3000:]
    assert "did not stop on" not in out, out[-3000:]  # the plant finished on the first signal
    assert info.damage is None and len(got) > 25
    # every sample the probe saw is in the bag, up to the last the plant published (the probe may
    # have missed the first ones: the plant waits for its recorder, not for this probe, and a reader
    # already on the graph can be discovered after step 0; the bag's start is checked by
    # test_up_record_spawns_the_recorder_first_and_stops_it_last)
    assert bit.data == got[len(got) - len(bit):] and len(bit) <= len(got), (len(got), len(bit), out[-3000:])


def _proc_stat(pid: int) -> tuple[int, str, int] | None:
    """(parent pid, state, start time) of a process from /proc, None when it is gone."""
    try:
        text = open(f"/proc/{pid}/stat").read()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return int(fields[1]), fields[0], int(fields[19])


def _children(pid: int) -> dict[int, tuple[int, str]]:
    """{child pid: (start time, command line)} of the direct children of ``pid``."""
    out = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            st = _proc_stat(int(d))
            if st is not None and st[0] == pid:
                try:
                    cmd = open(f"/proc/{d}/cmdline").read().replace("\0", " ")
                except OSError:
                    continue
                out[int(d)] = (st[2], cmd)
    return out


def _running(pid: int, start: int) -> bool:
    st = _proc_stat(pid)
    return st is not None and st[2] == start and st[1] != "Z"  # a zombie has exited


def test_kill_9_of_up_takes_plant_controller_and_recorder_with_it(tmp_path, private_domain, ros_env):
    """`kill -9` of `up` leaves no child running: each dies with its parent (PR_SET_PDEATHSIG -> SIGTERM)."""
    from drill_twin.io.bags import bag_info

    bag = tmp_path / "bag"
    with RosProbe() as probe:
        bit = probe.collect("dmm/bit_speed")
        up = subprocess.Popen([PY, "-m", "drill_twin", "up", "--mode", "realtime", "--record", str(bag)],
                              env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        kids: dict[int, tuple[int, str]] = {}
        try:
            probe.spin_until(lambda: len(bit) > 25, 90.0, "the twin to run")
            kids = _children(up.pid)
            names = " ".join(cmd for _, cmd in kids.values())
            assert all(n in names for n in ("plant_node", "controller_node", "recorder_node")), names
            up.kill()  # SIGKILL: up runs no clean-up at all
            up.wait(10)
            probe.spin_until(lambda: not any(_running(p, st) for p, (st, _) in kids.items()), 60.0,
                             "every child of the killed `up` to exit")
        finally:
            if up.poll() is None:
                up.kill()
            for p, (st, _) in kids.items():
                if _running(p, st):
                    os.kill(p, signal.SIGKILL)
    # SIGTERM is a clean stop for the recorder: the bag is closed, whole
    assert bag_info(bag).damage is None


def test_rt_priority_puts_the_real_time_nodes_on_sched_fifo(tmp_path, ros_env):
    """``rt_priority``: every thread of the real-time plant and controller on SCHED_FIFO at that
    priority (where this machine permits it; else each says so and runs at the normal policy), and
    the plant's report says which. A lock-step plant ignores it, with a warning."""
    from rosutil import may_use_fifo

    fifo = may_use_fifo(7)
    summary = tmp_path / "summary.json"
    with start_plant({"mode": "realtime", "rt_priority": 7, "summary_path": str(summary)}) as plant, \
            start_controller({"rt_priority": 7}, lockstep=False) as ctrl:
        with RosProbe() as probe:
            said = "real time on SCHED_FIFO 7" if fifo else "rt_priority: SCHED_FIFO 7 not permitted here"
            probe.spin_until(lambda: said in plant.output() and said in ctrl.output(), 60.0, repr(said),
                             procs=[plant, ctrl])
            for proc in (plant, ctrl):
                tids = [int(t) for t in os.listdir(f"/proc/{proc.proc.pid}/task")]
                policies = {os.sched_getscheduler(t) for t in tids}
                prios = {os.sched_getparam(t).sched_priority for t in tids}
                assert (policies, prios) == (({os.SCHED_FIFO}, {7}) if fifo else ({os.SCHED_OTHER}, {0})), proc.name
        assert plant.stop(signal.SIGINT) == 0, plant.output()
    assert json.loads(summary.read_text())["rt_priority"] == (7 if fifo else 0)

    with start_plant({"rt_priority": 7, "duration_s": 0.5}) as lockstep, start_controller():
        assert lockstep.wait(60) == 0, lockstep.output()
        assert "rt_priority 7 ignored: the node runs on sim time" in lockstep.output()


def test_the_real_time_clock_starts_after_the_discovery_settle(tmp_path):
    """The plant's clock starts ``discovery_settle_s`` after the controller matched (every participant
    on the graph is discovered first: docs/ros.md, "What the trips are"): sample 0 goes out at the
    handshake, sample 1 one period after the clock starts, both stamped by the plant's writer; the
    interval is the settle, which the controller counts as no deadline miss."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from drill_twin.runtime.handshake import DISCOVERY_SETTLE_S

    summary = tmp_path / "summary.json"
    with RosProbe() as probe:
        diag = probe.collect("/diagnostics", DiagnosticArray)
        src: list[int] = []  # (created last: the plant awaits it, and sample 0 reaches it)
        probe.node.create_subscription(Float64, "top_drive/speed", lambda m, info: src.append(int(info["source_timestamp"])),
                                       QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
        with start_plant({"mode": "realtime", "summary_path": str(summary),
                          "await_subscriber": f"{probe.node.get_name()}:top_drive/speed"}) as plant, \
                start_controller({}, lockstep=False) as ctrl:
            probe.spin_until(lambda: len(src) >= 150, 60.0, "top_drive/speed after the clock started",
                             procs=[plant, ctrl])
            probe.spin_until(lambda: any(int(v.get("replies", 0) or 0) > 100
                                         for v in diagnostics_values(diag, "controller")), 30.0,
                             "the controller's diagnostics", procs=[plant, ctrl])
            assert plant.stop(signal.SIGINT) == 0, plant.output()
            out_plant, out_ctrl = plant.output(), ctrl.output()
    gaps = [(b - a) * 1e-9 for a, b in zip(src[:5], src[1:6])]
    assert gaps[0] >= DISCOVERY_SETTLE_S - 0.5, (gaps, out_plant)  # counted from the match, before sample 0
    assert "clock starts in" in out_plant and "discovery_settle_s" in out_plant
    rep = json.loads(summary.read_text())
    assert rep["watchdog_trips"] == 0 and rep["fallback_active"] is False, rep
    ctrl_v = diagnostics_values(diag, "controller")[-1]
    assert "no top_drive/speed sample" not in out_ctrl, out_ctrl  # the settle is no stall
    assert float(ctrl_v["speed_jitter_max_ms"]) < 1000.0 * (DISCOVERY_SETTLE_S - 0.5), ctrl_v  # nor a period
