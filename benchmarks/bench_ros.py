"""ROS-layer benchmarks: real-time jitter of the DMM stream, lock-step speed, control-rate choice.

    .venv/bin/python benchmarks/bench_ros.py                 # all three, 60 s real-time run
    .venv/bin/python benchmarks/bench_ros.py --seconds 10    # a quicker look
    .venv/bin/python benchmarks/bench_ros.py --only realtime|lockstep|rates
    # before/after, side by side in one run: the nodes of another tree (e.g. `git archive` of
    # the previous commit unpacked in /tmp/base) against this one, alternated --repeat times
    .venv/bin/python benchmarks/bench_ros.py --baseline /tmp/base --repeat 3 --seconds 20 --sim-seconds 30
    .venv/bin/python benchmarks/bench_ros.py --only lockstep --repeat 5 --sim-seconds 30   # floor, run, alternated

- realtime: plant_node (real-time mode) + controller_node as processes; a subscriber in a
  third process (this one) timestamps every ``dmm/bit_speed`` sample on arrival. Period
  jitter = |interval - 20 ms|, p50/p99/max; missed periods = intervals over 1.5 periods
  (counting the periods skipped); max gap in periods. The plant's own publish-side
  figures (from its final report) are printed next to them, with the load average.
- lockstep: ``drill-twin up`` in lock-step for ``--sim-seconds`` of sim time; sim-seconds
  per wall-second at the default control rate (the plant's report: from the handshake to
  the last step).
- floors, measured in the same run: a bare Python loop sleeping to a 10 ms grid (lateness
  p50/p99/max; the real-time jitter is printed as a ratio to it) and two plain rclpy
  processes ping-ponging a Float64 with spin_once (round trips/s; lock-step as a ratio to it,
  at the twin's control QoS). ``--only lockstep --repeat N`` alternates floor and twin N times and
  with ``--baseline`` each repeat measures its floor first and swaps the trees' order; every run
  is divided by the floor measured next to it, and a step is split into the reply's round trip
  (the controller's side plus DDS both ways) and the plant's own time between replies.
  The CPU (model, vector extensions, numba target) is printed with the load.
- ``--hogs N``: N busy processes run during the measurements; ``--soak RUNS``: RUNS default
  real-time runs of ``--seconds`` (faults, rejected commands, watchdog trips, hand-overs,
  DMM p99 against two floors measured before each run: the sleep loop, and a bare rclpy
  publisher sleeping to the DMM's 20 ms grid received the same way, ``stream_floor.py``).
  ``--cpus plant=1,controller=1,probe=1,hogs=0``: CPU affinity, every thread of each named
  process on one CPU (the twin's from its second DMM sample on; the floors stay unpinned).
- rates: offline (no DDS), stiff controller, severity after spin-up (150 s, last 60 s)
  at 245 and 191 kN: continuous (the paper's) vs sampled at 200, 100 and 50 Hz.

DDS stays on loopback: ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST here.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "test"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
sys.path.insert(0, str(ROOT))
from drill_twin.ros.transport import use_twin_profile  # noqa: E402

use_twin_profile()  # the twin's DDS transport defaults for this process and its children (the floors too)


def _tree_env(tree: Path | None) -> dict[str, str]:
    """Environment that makes child processes import drill_twin from ``tree`` (default: this one)."""
    return {"PYTHONPATH": str(tree or ROOT)}


def set_rt_priority(pid: int, priority: int) -> int:
    """SCHED_FIFO ``priority`` for every thread of process ``pid`` (its DDS threads too); threads set.

    Raises PermissionError with what to do where the policy is not permitted."""
    n = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
        except PermissionError as err:
            raise PermissionError(f"SCHED_FIFO {priority} not permitted here ({err}): run as root, or give the "
                                  "user an rtprio limit (/etc/security/limits.conf), or drop --rt-priority") from None
        except ProcessLookupError:  # a thread that ended meanwhile
            continue
        n += 1
    return n


RT_PROCESSES = ("plant", "controller", "probe")
#: ``--cpus``: process name (plant, controller, probe, hogs) -> the one CPU every thread of it runs on
CPUS: dict[str, int] = {}
#: the CPUs this process may run on at its start (the probe's affinity is put back to these after a run)
START_CPUS = frozenset(os.sched_getaffinity(0))


def set_affinity(pid: int, cpus: set[int]) -> int:
    """Every thread of process ``pid`` (its DDS threads too) on ``cpus``; threads set."""
    n = 0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            os.sched_setaffinity(int(tid), cpus)
        except ProcessLookupError:  # a thread that ended meanwhile
            continue
        n += 1
    return n


def parse_cpus(value: str) -> dict[str, int]:
    """``plant=1,controller=1,probe=1,hogs=0`` as {name: cpu}; ValueError naming what is wrong."""
    out = {}
    for entry in (e.strip() for e in value.split(",") if e.strip()):
        name, _, cpu = entry.partition("=")
        if name not in (*RT_PROCESSES, "hogs") or not cpu.isdigit() or int(cpu) not in START_CPUS:
            raise ValueError(f"--cpus entry '{entry}': give NAME=CPU with NAME one of "
                             f"{', '.join((*RT_PROCESSES, 'hogs'))} and CPU one of {sorted(START_CPUS)}")
        out[name] = int(cpu)
    return out


def bench_realtime(seconds: float, tree: Path | None = None, rt_priority: int = 0,
                   rt_processes: tuple[str, ...] = RT_PROCESSES) -> dict:
    from rosutil import RosProbe, start_controller, start_plant
    from std_msgs.msg import Float64

    summary = Path(tempfile.mkdtemp(prefix="bench_ros_")) / "summary.json"
    load0 = os.getloadavg()
    env = _tree_env(tree)
    with RosProbe("bench_probe") as probe:
        bit = probe.collect("dmm/bit_speed", depth=100000)
        # the same samples stamped by DDS as they reach this process, before its executor wakes (the
        # probe's own scheduling under a hog is then out of the figure)
        dds_rx: list[int] = []
        probe.node.create_subscription(Float64, "dmm/bit_speed",
                                       lambda m, info: dds_rx.append(int(info["received_timestamp"])), 100000)
        # this tree's nodes take rt_priority as their own parameter (what `up --rt-priority` does); a
        # baseline tree's nodes may predate it and are set from outside once they run, as the probe is
        by_param = {name: ({"rt_priority": rt_priority} if rt_priority and tree is None and name in rt_processes
                           else {}) for name in ("plant", "controller")}
        with start_plant({"mode": "realtime", "summary_path": str(summary), "wob_kn": 191.0, **by_param["plant"]},
                         env=env) as plant, \
                start_controller({"wob_kn": 191.0, **by_param["controller"]}, lockstep=False, env=env) as ctrl:
            # (the second DMM sample: the clock has started; sample 0 goes out before the first reply and the
            # discovery settle)
            probe.spin_until(lambda: len(bit) > 1, 60.0, "the DMM stream")
            if rt_priority:  # the twin and its consumer here (the probe's DDS threads too), back after the run
                pids = {"plant": plant.proc.pid, "controller": ctrl.proc.pid, "probe": os.getpid()}
                for name in rt_processes:
                    if not by_param.get(name):
                        set_rt_priority(pids[name], rt_priority)
                for name, proc in (("plant", plant), ("controller", ctrl)):
                    if by_param[name] and f"real time on SCHED_FIFO {rt_priority}" not in proc.output():
                        raise RuntimeError(f"the {name} did not take rt_priority {rt_priority}:\n{proc.output()[-2000:]}")
            pins = {"plant": plant.proc.pid, "controller": ctrl.proc.pid, "probe": os.getpid()}
            for name, cpu in CPUS.items():  # --cpus (back after the run, for this process)
                if name in pins:
                    set_affinity(pins[name], {cpu})
            probe.spin_for(1.0)  # start-up transient of the processes
            n0, d0 = len(bit), len(dds_rx)
            probe.spin_for(seconds)
            t = np.array(bit.t[n0:])
            td = np.array(dds_rx[d0:d0 + len(t)], dtype=float) * 1e-9
            plant.stop(signal.SIGINT)
            # why the watchdog tripped, if it did: the plant's own lines (its log goes with the process)
            watchdog = [line.strip() for line in plant.output().splitlines() if "watchdog:" in line]
            # and the controller's view of it: samples that came late to it (no line: its replies were late)
            watchdog += [line.strip() for line in ctrl.output().splitlines() if "no top_drive/speed sample" in line]
    if "probe" in CPUS:
        set_affinity(os.getpid(), set(START_CPUS))
    if rt_priority and "probe" in rt_processes:
        for tid in os.listdir(f"/proc/{os.getpid()}/task"):
            try:
                os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
            except ProcessLookupError:
                pass
    rep = json.loads(summary.read_text())
    iv = np.diff(t)
    nominal = 0.02
    jit = np.abs(iv - nominal) * 1e3
    jd = np.abs(np.diff(td) - nominal) * 1e3 if len(td) > 1 else np.zeros(1)
    gaps = iv / nominal
    return {
        "rt_priority": rt_priority,
        "rt_processes": list(rt_processes) if rt_priority else [],
        "dds_rx_jitter_p50_ms": float(np.percentile(jd, 50)),
        "dds_rx_jitter_p99_ms": float(np.percentile(jd, 99)),
        "dds_rx_jitter_max_ms": float(jd.max()),
        "seconds": float(t[-1] - t[0]),
        "samples": int(len(t)),
        "rx_jitter_p50_ms": float(np.percentile(jit, 50)),
        "rx_jitter_p99_ms": float(np.percentile(jit, 99)),
        "rx_jitter_max_ms": float(jit.max()),
        "rx_missed_periods": int(sum(int(round(g)) - 1 for g in gaps if g > 1.5)),
        "rx_max_gap_periods": float(gaps.max()),
        "plant_pub_jitter_p50_ms": rep["dmm_jitter_p50_ms"],
        "plant_pub_jitter_p99_ms": rep["dmm_jitter_p99_ms"],
        "plant_pub_jitter_max_ms": rep["dmm_jitter_max_ms"],
        "plant_missed_periods": rep["dmm_missed_periods"],
        "plant_late_commands": rep["late_commands"],
        "plant_watchdog_trips": rep["watchdog_trips"],
        "plant_watchdog_lines": watchdog,
        "report": rep,
        "loadavg_before": load0,
        "loadavg_after": os.getloadavg(),
    }


_LOCKSTEP = """
import json, subprocess, sys
from drill_twin.cli.up import closed_loop
r = closed_loop("stiff", "lockstep", float(sys.argv[1]), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
print(json.dumps({"exit_code": r.exit_code, "report": r.report}))
"""


def bench_lockstep(sim_seconds: float, tree: Path | None = None) -> dict:
    import subprocess

    from rosutil import loopback_env

    load0 = os.getloadavg()
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", _LOCKSTEP, repr(float(sim_seconds))], env=loopback_env(_tree_env(tree)),
                         capture_output=True, text=True, check=True, cwd=tree or ROOT)
    wall = time.monotonic() - t0
    r = json.loads(out.stdout.strip().splitlines()[-1])
    rep = r["report"] or {}
    return {
        "sim_seconds": rep.get("sim_time_s"),
        "plant_wall_s": rep.get("wall_s"),
        "sim_s_per_wall_s": rep.get("realtime_factor"),
        "steps_per_wall_s": rep.get("steps", 0) / rep["wall_s"] if rep.get("wall_s") else None,
        "reply_rtt_p50_ms": rep.get("reply_rtt_p50_ms"),
        "reply_rtt_p99_ms": rep.get("reply_rtt_p99_ms"),
        "up_total_wall_s": wall,
        "exit_code": r["exit_code"],
        "loadavg_before": load0,
    }


_FLOOR_GRID = """
import sys, time
import numpy as np
period, seconds, prio = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
if prio:
    import os
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
n = int(seconds / period)
late = np.empty(n)
t0 = time.monotonic() + period
for k in range(n):
    deadline = t0 + k * period
    d = deadline - time.monotonic()
    if d > 0:
        time.sleep(d)
    late[k] = time.monotonic() - deadline
print(" ".join(f"{v:.6f}" for v in late))
"""

_PINGPONG = """
import sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
role, n = sys.argv[1], int(sys.argv[2])
rclpy.init()
node = rclpy.create_node("floor_" + role)
qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)  # the twin's CONTROL_QOS
out = node.create_publisher(Float64, "floor/" + ("ping" if role == "ping" else "pong"), qos)
got = []
node.create_subscription(Float64, "floor/" + ("pong" if role == "ping" else "ping"), lambda m: got.append(m.data), qos)
while out.get_subscription_count() < 1 or node.count_publishers("floor/" + ("pong" if role == "ping" else "ping")) < 1:
    rclpy.spin_once(node, timeout_sec=0.01)
if role == "ping":
    t0 = time.monotonic()
    for i in range(n):
        out.publish(Float64(data=float(i)))
        while len(got) <= i:
            rclpy.spin_once(node, timeout_sec=1.0)
    print(n / (time.monotonic() - t0))
else:
    sent = 0
    while sent < n:
        rclpy.spin_once(node, timeout_sec=1.0)
        while sent < len(got):
            out.publish(Float64(data=got[sent]))
            sent += 1
    out.wait_for_all_acked()
node.destroy_node()
rclpy.try_shutdown()
"""


def floor_grid(period_s: float, seconds: float, rt_priority: int = 0) -> dict:
    """The floor of the machine: a bare Python loop sleeping to a ``period_s`` grid (absolute deadlines),
    at SCHED_FIFO ``rt_priority`` when the twin's processes get it (0: the normal policy)."""
    import subprocess

    out = subprocess.run([sys.executable, "-c", _FLOOR_GRID, repr(period_s), repr(seconds), str(rt_priority)],
                         capture_output=True, text=True, check=True)
    late = np.array([float(v) for v in out.stdout.split()]) * 1e3
    return {"floor_late_p50_ms": float(np.percentile(late, 50)), "floor_late_p99_ms": float(np.percentile(late, 99)),
            "floor_late_max_ms": float(late.max())}


def floor_pingpong(n: int) -> float:
    """The DDS floor: two plain rclpy processes ping-ponging a Float64 with spin_once [round trips/s]."""
    import subprocess

    from rosutil import loopback_env

    env = loopback_env()
    pong = subprocess.Popen([sys.executable, "-c", _PINGPONG, "pong", str(n)], env=env, stdout=subprocess.DEVNULL)
    try:
        out = subprocess.run([sys.executable, "-c", _PINGPONG, "ping", str(n)], env=env, capture_output=True,
                             text=True, check=True, timeout=600)
    finally:
        pong.wait(30)
    return float(out.stdout.strip().splitlines()[-1])


def start_hogs(n: int) -> list:
    """``n`` busy processes (CPU hogs) for a loaded-machine measurement; stop them with :func:`stop_hogs`."""
    import subprocess

    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    for h in hogs:
        if "hogs" in CPUS:
            os.sched_setaffinity(h.pid, {CPUS["hogs"]})
    return hogs


def stop_hogs(hogs: list) -> None:
    for h in hogs:
        h.terminate()
        h.wait(10)


def soak(runs: int, seconds: float, rt_priority: int = 0, rt_processes: tuple[str, ...] = RT_PROCESSES) -> dict:
    """``runs`` default real-time runs of ``seconds``: faults, rejected commands, watchdog trips, hand-overs,
    DMM p99 against two floors measured before each run: the bare sleep loop (pacing alone) and a bare
    rclpy stream on the DMM's grid and QoS received the same way (pacing, DDS and the consumer's wake-up:
    ``stream_floor.py``). With ``rt_priority`` the twin's ``rt_processes`` run on SCHED_FIFO (the plant and
    the controller through their ``rt_priority`` parameter), and both floors are measured at it too (the
    sleep loop; the bare stream's publisher and its subscriber here)."""
    from stream_floor import floor_stream

    rows = []
    for i in range(runs):
        fl = floor_grid(0.01, min(5.0, seconds))  # (5 s each: 500 and 250 periods)
        st = floor_stream(0.02, min(5.0, seconds), rt_priority)
        r = bench_realtime(seconds, rt_priority=rt_priority, rt_processes=rt_processes)
        rep = r["report"]
        if rt_priority:
            fl["floor_late_p99_ms"] = floor_grid(0.01, min(5.0, seconds), rt_priority)["floor_late_p99_ms"]
        row = {"floor_p99_ms": fl["floor_late_p99_ms"], "dmm_p99_ms": r["rx_jitter_p99_ms"],
               "stream_p99_ms": st["stream_rx_p99_ms"], "stream_dds_p99_ms": st["stream_dds_rx_p99_ms"],
               "dmm_dds_p99_ms": r["dds_rx_jitter_p99_ms"], "plant_pub_p99_ms": r["plant_pub_jitter_p99_ms"],
               "fault": rep["fault"], "rejected": rep["rejected_commands"], "watchdog_trips": rep["watchdog_trips"],
               "late": rep["late_commands"], "bridged": rep.get("bridged_periods"), "handovers": rep.get("handovers"),
               "slipped": rep.get("slipped_periods"), "deadline_misses": rep.get("deadline_misses"),
               "watchdog": r["plant_watchdog_lines"]}
        rows.append(row)
        print(f"  soak run {i + 1}: floor p99 {row['floor_p99_ms']:.2f} ms, DMM p99 {row['dmm_p99_ms']:.2f} ms "
              f"({row['dmm_p99_ms'] / row['floor_p99_ms']:.2f}x; a bare rclpy stream {row['stream_p99_ms']:.2f} ms: "
              f"{row['dmm_p99_ms'] / row['stream_p99_ms']:.2f}x; DDS-stamped {row['dmm_dds_p99_ms']:.2f} against "
              f"{row['stream_dds_p99_ms']:.2f} ms; the plant's publish p99 {row['plant_pub_p99_ms']:.2f} ms), "
              f"fault {row['fault']}, rejected {row['rejected']}, "
              f"watchdog trips {row['watchdog_trips']}, late {row['late']}, bridged {row['bridged']}, "
              f"hand-overs {row['handovers']}, slipped {row['slipped']}", flush=True)
        for line in row["watchdog"]:
            print(f"    plant: {line}", flush=True)

    def med(a: str, b: str) -> float:
        return float(np.median([r[a] / r[b] for r in rows]))

    return {"runs": rows, "faults": sum(r["fault"] is not None for r in rows),
            "rejected": sum(r["rejected"] for r in rows), "watchdog_trips": sum(r["watchdog_trips"] for r in rows),
            "median_ratio_to_floor": med("dmm_p99_ms", "floor_p99_ms"),
            "median_ratio_to_stream": med("dmm_p99_ms", "stream_p99_ms"),
            "median_dds_ratio_to_stream": med("dmm_dds_p99_ms", "stream_dds_p99_ms"),
            "median_pub_ratio_to_floor": med("plant_pub_p99_ms", "floor_p99_ms")}


def bench_rates() -> list[dict]:
    from drill_twin.config import load_twin_config
    from drill_twin.core.controllers import check_sampled_stability
    from drill_twin.core.simulate import simulate
    from drill_twin.errors import BlowUpError

    rows = []
    for rate in (None, 200.0, 100.0, 50.0):
        for wob in (245.0, 191.0):
            ov = {"wob_kn": wob}
            if rate:
                ov["control_rate_hz"] = rate
            cfg = load_twin_config(overrides=ov, continuous=rate is None)
            ratio = 120e3 * (1.0 / rate) / cfg.string.ir_kg_m2 if rate else 0.0
            try:
                sss = simulate(cfg, 150.0, start="spinup").severity
            except BlowUpError:
                sss = math.nan
            rows.append({"control": "continuous" if rate is None else f"{rate:g} Hz", "wob_kn": wob,
                         "kp_dt_over_ir": ratio, "severity": sss,
                         "warning": check_sampled_stability(cfg.controller, cfg.string.ir_kg_m2) or ""})
    return rows


def _lockstep_line(ls: dict, pp: float | None) -> str:
    """One lock-step run with the DDS floor of its repeat beside it, and where a step's time goes."""
    if not ls.get("steps_per_wall_s"):
        return f"lock-step FAILED: no steps (exit {ls['exit_code']})"
    text = (f"lock-step {ls['sim_s_per_wall_s']:.2f}x real time, {ls['steps_per_wall_s']:.0f} steps/s, reply RTT "
            f"p50/p99 {ls['reply_rtt_p50_ms']:.2f}/{ls['reply_rtt_p99_ms']:.2f} ms (exit {ls['exit_code']})")
    if pp:
        step_ms, trip_ms = 1e3 / ls["steps_per_wall_s"], 1e3 / pp
        text += (f"; floor {pp:.0f} round trips/s ({trip_ms:.2f} ms): ratio {ls['steps_per_wall_s'] / pp:.2f}x; "
                 f"a step {step_ms:.2f} ms = reply RTT p50 {ls['reply_rtt_p50_ms']:.2f} + plant between replies "
                 f"{step_ms - ls['reply_rtt_p50_ms']:.2f}")
    return text


def _ratio_summary(label: str, rs: list[dict], floors: list[float]) -> str:
    ok = [(r, f) for r, f in zip(rs, floors) if r["lockstep"].get("steps_per_wall_s")]
    failed = f"; {len(rs) - len(ok)} run(s) FAILED" if len(ok) < len(rs) else ""
    if not ok:
        return f"  {label:6s} lock-step: every run FAILED"
    rs, floors = [r for r, _ in ok], [f for _, f in ok]
    ratios = [r["lockstep"]["steps_per_wall_s"] / f for r, f in zip(rs, floors)]
    return (f"  {label:6s} lock-step {np.median([r['lockstep']['sim_s_per_wall_s'] for r in rs]):.2f}x real time, "
            f"{np.median([r['lockstep']['steps_per_wall_s'] for r in rs]):.0f} steps/s, reply RTT p50 "
            f"{np.median([r['lockstep']['reply_rtt_p50_ms'] for r in rs]):.2f} ms; ratio to the floor of its repeat: "
            f"median {np.median(ratios):.2f}x (runs: {', '.join(f'{x:.2f}' for x in ratios)}; floor median "
            f"{np.median(floors):.0f} round trips/s){failed}")


def side_by_side(a: argparse.Namespace) -> int:
    """Baseline tree and this tree, alternated ``--repeat`` times: lock-step speed and real-time jitter.

    Each repeat measures its own DDS floor first (the machine's load drifts) and swaps the order of
    the two trees (before/after, then after/before), so neither always runs first."""
    trees = [("before", a.baseline.resolve()), ("after", ROOT)]
    rows: dict[str, list[dict]] = {"before": [], "after": []}
    floors: list[float] = []
    floors_rt: list[float] = []
    for i in range(a.repeat):
        pp = fl = None
        if a.only in (None, "realtime"):
            fl = floor_grid(0.01, min(10.0, a.seconds))
            floors_rt.append(fl["floor_late_p99_ms"])
            print(f"run {i + 1} floor: a bare Python loop sleeping to a 10 ms grid, lateness p50/p99/max "
                  f"{fl['floor_late_p50_ms']:.2f}/{fl['floor_late_p99_ms']:.2f}/{fl['floor_late_max_ms']:.2f} ms",
                  flush=True)
        if a.only in (None, "lockstep"):
            pp = floor_pingpong(a.pingpong)
            floors.append(pp)
            print(f"run {i + 1} floor: two plain rclpy processes ping-ponging a Float64 (spin_once): "
                  f"{pp:.0f} round trips/s; load {os.getloadavg()[0]:.2f}", flush=True)
        for label, tree in (trees if i % 2 == 0 else trees[::-1]):
            row: dict = {}
            if a.only in (None, "lockstep"):
                row["lockstep"] = bench_lockstep(a.sim_seconds, tree)
            if a.only in (None, "realtime"):
                row["realtime"] = bench_realtime(a.seconds, tree, a.rt_priority, a.rt_processes)
            rows[label].append(row)
            ls, rt = row.get("lockstep"), row.get("realtime")
            parts = [f"run {i + 1} {label:6s} ({tree})"]
            if ls:
                parts.append(_lockstep_line(ls, pp))
            if rt:
                parts.append(f"50 Hz rx jitter p50/p99/max {rt['rx_jitter_p50_ms']:.2f}/{rt['rx_jitter_p99_ms']:.2f}/"
                             f"{rt['rx_jitter_max_ms']:.2f} ms, max gap {rt['rx_max_gap_periods']:.2f} periods, "
                             f"missed {rt['rx_missed_periods']}; fault {rt['report'].get('fault')}, rejected "
                             f"{rt['report'].get('rejected_commands')}, watchdog trips "
                             f"{rt['report'].get('watchdog_trips')}, late {rt['report'].get('late_commands')}; "
                             f"DDS-stamped p99 {rt['dds_rx_jitter_p99_ms']:.2f} ms; p99 / floor p99 "
                             f"{rt['rx_jitter_p99_ms'] / fl['floor_late_p99_ms']:.2f}x")
            parts.append(f"load {os.getloadavg()[0]:.2f}")
            print("; ".join(parts), flush=True)
    print("summary (median over runs):")
    for label, _ in trees:
        rs = rows[label]
        if a.only in (None, "lockstep"):
            print(_ratio_summary(label, rs, floors))
        if a.only in (None, "realtime"):
            ratio = [r["realtime"]["rx_jitter_p99_ms"] / f for r, f in zip(rs, floors_rt)]
            print(f"  {label:6s} rx jitter p99 {np.median([r['realtime']['rx_jitter_p99_ms'] for r in rs]):.2f} ms "
                  f"(DDS-stamped {np.median([r['realtime']['dds_rx_jitter_p99_ms'] for r in rs]):.2f} ms), "
                  f"max gap {np.median([r['realtime']['rx_max_gap_periods'] for r in rs]):.2f} periods, late commands "
                  f"{np.median([r['realtime']['plant_late_commands'] for r in rs]):.0f}; p99 / floor p99 of its repeat "
                  f"median {np.median(ratio):.2f}x (runs: {', '.join(f'{x:.2f}' for x in ratio)}; floor p99 median "
                  f"{np.median(floors_rt):.2f} ms)")
    print("  json:", json.dumps({"rows": rows, "pingpong_floors": floors, "grid_floor_p99_ms": floors_rt}))
    return 0


def lockstep_repeated(a: argparse.Namespace) -> int:
    """``--only lockstep --repeat N``: the DDS floor and a lock-step run alternated N times (the floor
    first in odd repeats, second in even ones); each run's ratio is to the floor measured next to it."""
    rows: list[dict] = []
    floors: list[float] = []
    for i in range(a.repeat):
        order = ("floor", "twin") if i % 2 == 0 else ("twin", "floor")
        for what in order:
            if what == "floor":
                floors.append(floor_pingpong(a.pingpong))
            else:
                rows.append({"lockstep": bench_lockstep(a.sim_seconds)})
        print(f"run {i + 1}: {_lockstep_line(rows[-1]['lockstep'], floors[-1])}; load {os.getloadavg()[0]:.2f}",
              flush=True)
    print("summary (median over runs):")
    print(_ratio_summary("this", rows, floors))
    print("  json:", json.dumps({"rows": rows, "pingpong_floors": floors}))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="real-time run length [s] (default 60)")
    ap.add_argument("--sim-seconds", type=float, default=60.0, help="lock-step sim time [s] (default 60)")
    ap.add_argument("--only", choices=("realtime", "lockstep", "rates"), default=None)
    ap.add_argument("--baseline", type=Path, default=None, metavar="DIR",
                    help="also run the nodes of the drill_twin tree in DIR, alternating with this one (before/after)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each tree (alternated) (default 1)")
    ap.add_argument("--hogs", type=int, default=0, help="CPU hogs (busy processes) running during the measurements")
    ap.add_argument("--soak", type=int, default=0, metavar="RUNS",
                    help="RUNS real-time runs of --seconds each (e.g. 20 x 60 s with --hogs 1, then 2, on a quiet "
                         "machine): faults, rejected commands, watchdog trips, DMM p99 against the floor")
    ap.add_argument("--rt-priority", type=int, default=0, metavar="N",
                    help="real time: SCHED_FIFO N for every thread of the plant, the controller and the probe once "
                         "they run; the grid floor is measured at it too (root or an rtprio limit needed; default 0: "
                         "the normal policy)")
    ap.add_argument("--rt-processes", type=lambda v: tuple(x for x in v.split(",") if x), default=RT_PROCESSES,
                    metavar="LIST", help="which processes --rt-priority applies to, comma-separated from "
                                         f"{','.join(RT_PROCESSES)} (default all)")
    ap.add_argument("--pingpong", type=int, default=3000, help="round trips of the DDS floor (default 3000)")
    ap.add_argument("--cpus", default="", metavar="LIST",
                    help="real time: pin every thread of these processes to one CPU each, e.g. "
                         "plant=1,controller=1,probe=1,hogs=0 (the floors stay unpinned; default: none)")
    a = ap.parse_args()
    try:
        CPUS.update(parse_cpus(a.cpus))
    except ValueError as err:
        ap.error(str(err))

    def on_term(signum: int, frame: object) -> None:  # `kill` as Ctrl-C: the twin's processes are stopped too
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    if set(a.rt_processes) - set(RT_PROCESSES):
        ap.error(f"--rt-processes: choose from {', '.join(RT_PROCESSES)}")
    print(f"command: {' '.join([os.path.relpath(sys.executable, ROOT)] + sys.argv)}")
    from timing import cpu_description

    print(f"machine: {cpu_description()}; load average {os.getloadavg()}, CPU hogs {a.hogs}"
          + (f"; pinned (--cpus): {', '.join(f'{k} on CPU {v}' for k, v in CPUS.items())}" if CPUS else ""))
    hogs = start_hogs(a.hogs)
    try:
        return _measure(a)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the `with` blocks have stopped the twin's processes
        print("bench_ros: interrupted; no figures", file=sys.stderr)
        return 130
    finally:
        stop_hogs(hogs)


def _measure(a: argparse.Namespace) -> int:
    if a.soak:
        r = soak(a.soak, a.seconds, a.rt_priority, a.rt_processes)
        print(f"soak: {a.soak} real-time runs of {a.seconds:g} s with {a.hogs} CPU hogs: faults {r['faults']}, "
              f"rejected commands {r['rejected']}, watchdog trips {r['watchdog_trips']}; medians: DMM p99 / sleep-loop "
              f"floor p99 {r['median_ratio_to_floor']:.2f}x, / a bare rclpy stream's p99 {r['median_ratio_to_stream']:.2f}x "
              f"(DDS-stamped {r['median_dds_ratio_to_stream']:.2f}x), the plant's publish p99 / sleep-loop floor "
              f"{r['median_pub_ratio_to_floor']:.2f}x")
        print("  json:", json.dumps(r))
        return 0
    if a.baseline is not None:
        return side_by_side(a)
    if a.only in (None, "realtime"):  # the grid floor is the real-time jitter's; lock-step has its own floor
        fl = floor_grid(0.01, min(20.0, a.seconds))
        print(f"floor: a bare Python loop sleeping to a 10 ms grid, lateness p50/p99/max {fl['floor_late_p50_ms']:.2f}/"
              f"{fl['floor_late_p99_ms']:.2f}/{fl['floor_late_max_ms']:.2f} ms")
        if a.rt_priority:  # the floor of a loop with the twin's own policy too
            flr = floor_grid(0.01, min(20.0, a.seconds), a.rt_priority)
            print(f"floor at SCHED_FIFO {a.rt_priority}: lateness p50/p99/max {flr['floor_late_p50_ms']:.2f}/"
                  f"{flr['floor_late_p99_ms']:.2f}/{flr['floor_late_max_ms']:.2f} ms")
    if a.only == "lockstep" and a.repeat > 1:
        return lockstep_repeated(a)
    if a.only in (None, "lockstep"):
        pp = floor_pingpong(a.pingpong)
        print(f"floor: two plain rclpy processes ping-ponging a Float64 (spin_once): {pp:.0f} round trips/s")
    if a.only in (None, "realtime"):
        r = bench_realtime(a.seconds, rt_priority=a.rt_priority, rt_processes=a.rt_processes)
        rt = f"SCHED_FIFO {a.rt_priority} for {', '.join(a.rt_processes)}" if a.rt_priority else "SCHED_FIFO off"
        print(f"real-time ({rt}), DMM 50 Hz over {r['seconds']:.1f} s ({r['samples']} samples), received in another process: "
              f"jitter p50/p99/max {r['rx_jitter_p50_ms']:.2f}/{r['rx_jitter_p99_ms']:.2f}/{r['rx_jitter_max_ms']:.2f} ms, "
              f"missed periods {r['rx_missed_periods']}, max gap {r['rx_max_gap_periods']:.2f} periods")
        print(f"  plant publish side: p50/p99/max {r['plant_pub_jitter_p50_ms']:.2f}/{r['plant_pub_jitter_p99_ms']:.2f}/"
              f"{r['plant_pub_jitter_max_ms']:.2f} ms, missed {r['plant_missed_periods']}, late commands "
              f"{r['plant_late_commands']}, watchdog trips {r['plant_watchdog_trips']}; load {r['loadavg_before']} -> "
              f"{r['loadavg_after']}")
        print(f"  stamped by DDS on arrival (the probe's own executor out of it): p50/p99/max "
              f"{r['dds_rx_jitter_p50_ms']:.2f}/{r['dds_rx_jitter_p99_ms']:.2f}/{r['dds_rx_jitter_max_ms']:.2f} ms "
              f"({r['dds_rx_jitter_p99_ms'] / fl['floor_late_p99_ms']:.2f}x the floor)")
        if a.rt_priority:
            print(f"  DMM p99 / SCHED_FIFO floor p99 = {r['rx_jitter_p99_ms'] / flr['floor_late_p99_ms']:.2f}x")
        print(f"  DMM p99 / floor p99 = {r['rx_jitter_p99_ms'] / fl['floor_late_p99_ms']:.2f}x; faults "
              f"{r['report']['fault']}, rejected {r['report']['rejected_commands']}, bridged periods "
              f"{r['report'].get('bridged_periods')}, hand-overs {r['report'].get('handovers')}")
        print("  json:", json.dumps(r))
    if a.only in (None, "lockstep"):
        r = bench_lockstep(a.sim_seconds)
        print(f"lock-step, 100 Hz control: {r['sim_seconds']} sim s in {r['plant_wall_s']:.2f} wall s = "
              f"{r['sim_s_per_wall_s']:.1f}x real time ({r['steps_per_wall_s']:.0f} round trips/s, reply RTT "
              f"p50/p99 {r['reply_rtt_p50_ms']:.2f}/{r['reply_rtt_p99_ms']:.2f} ms); load {r['loadavg_before']}")
        print(f"  lock-step round trips / DDS ping-pong floor = {r['steps_per_wall_s'] / pp:.2f}x")
        print(f"  {_lockstep_line(r, pp)}")
        print("  json:", json.dumps(r))
    if a.only in (None, "rates"):
        print("control rate (stiff, spin-up, 150 s, SSS over the last 60 s):")
        print("| control | KP dt / Ir | SSS 245 kN | SSS 191 kN |")
        print("|---|---|---|---|")
        rows = bench_rates()
        for i in range(0, len(rows), 2):
            a245, a191 = rows[i], rows[i + 1]
            f = lambda s: "blows up" if math.isnan(s) else f"{s:.3f}"  # noqa: E731
            print(f"| {a245['control']} | {a245['kp_dt_over_ir']:.2f} | {f(a245['severity'])} | {f(a191['severity'])} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
