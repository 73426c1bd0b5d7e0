"""The DDS floor of a periodic stream: a bare rclpy publisher sleeping to a grid, received by a probe.

The plant's DMM stream reaches a consumer through the plant's pacing, DDS and the consumer's own
wake-up. A bare Python loop sleeping to the grid (``bench_ros.floor_grid``) is the floor of the
pacing alone; this is the floor of the whole path: one process sleeping to absolute deadlines
on the same grid and publishing a Float64 at the DMM topic's QoS, no physics, no controller; a
subscriber in the calling process stamps each sample on arrival (its callback) and at DDS
reception (the message info's ``received_timestamp``), exactly as ``bench_ros.bench_realtime``
stamps ``dmm/bit_speed``.

    .venv/bin/python benchmarks/stream_floor.py --seconds 20 [--hogs 1]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "test"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
sys.path.insert(0, str(ROOT))
from drill_twin.ros.transport import use_twin_profile  # noqa: E402

use_twin_profile()  # the twin's DDS transport defaults for this process and its children (the floors too)

_PUBLISHER = """
import sys, time
import rclpy
from std_msgs.msg import Float64
from drill_twin.ros.common import DMM_QOS
period, seconds = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("floor_stream")
pub = node.create_publisher(Float64, "floor/stream", DMM_QOS)  # the twin's dmm/* QoS
while pub.get_subscription_count() < 1:
    time.sleep(0.01)
t0 = time.monotonic() + period
for k in range(int(seconds / period)):
    d = t0 + k * period - time.monotonic()
    if d > 0:
        time.sleep(d)
    pub.publish(Float64(data=float(k)))
pub.wait_for_all_acked()
node.destroy_node()
rclpy.try_shutdown()
"""


def floor_stream(period_s: float, seconds: float, rt_priority: int = 0) -> dict:
    """Interval jitter |interval - period| [ms] of a bare rclpy stream at a subscriber: p50/p99/max at the
    callback (``rx``) and at DDS reception (``dds_rx``), as bench_ros measures the DMM stream. With
    ``rt_priority``, the publisher and this process (the subscriber) on SCHED_FIFO, as bench_ros puts
    the twin and its probe (this process's threads back to the normal policy after)."""
    from rosutil import RosProbe, loopback_env
    from std_msgs.msg import Float64

    with RosProbe() as probe:
        cb = probe.collect("floor/stream", depth=100000)
        dds: list[int] = []
        probe.node.create_subscription(Float64, "floor/stream",
                                       lambda m, info: dds.append(int(info["received_timestamp"])), 100000)
        pub = subprocess.Popen([sys.executable, "-c", _PUBLISHER, repr(period_s), repr(seconds)], env=loopback_env(),
                               cwd=ROOT)
        n = int(seconds / period_s)
        try:
            if rt_priority:  # once the publisher is on the graph (its DDS threads made), before its first sample
                from bench_ros import set_rt_priority

                probe.spin_until(lambda: probe.node.count_publishers("floor/stream") >= 1, 60.0, "the stream's writer")
                set_rt_priority(pub.pid, rt_priority)
                set_rt_priority(os.getpid(), rt_priority)
            probe.spin_until(lambda: len(cb) >= n and len(dds) >= n, seconds + 60.0, "the bare stream", procs=[])
        finally:
            pub.wait(30)
            if rt_priority:
                for tid in os.listdir(f"/proc/{os.getpid()}/task"):
                    try:
                        os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
                    except ProcessLookupError:
                        pass
        t_cb = np.array(cb.t)
        t_dds = np.array(dds[:len(t_cb)], dtype=float) * 1e-9
    out = {}
    for name, t in (("rx", t_cb), ("dds_rx", t_dds)):
        j = np.abs(np.diff(t[50:]) - period_s) * 1e3  # after a second of start-up, as bench_ros skips
        out.update({f"stream_{name}_p50_ms": float(np.percentile(j, 50)),
                    f"stream_{name}_p99_ms": float(np.percentile(j, 99)), f"stream_{name}_max_ms": float(j.max())})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--hogs", type=int, default=0)
    a = ap.parse_args()
    from bench_ros import floor_grid, start_hogs, stop_hogs

    hogs = start_hogs(a.hogs)
    try:
        print("sleep-loop floor (10 ms grid):", floor_grid(0.01, min(10.0, a.seconds)))
        print("bare rclpy stream (20 ms grid):", floor_stream(0.02, a.seconds))
    finally:
        stop_hogs(hogs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
