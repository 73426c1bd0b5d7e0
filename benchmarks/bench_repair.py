"""How long a reliable reader delivers nothing after a lost sample: Fast DDS's default heartbeat vs the twin's.

A reliable reader delivers in order: once it has lost a sample it delivers nothing after it until
the writer repairs it, on the writer's next heartbeat (Fast DDS: every 3 s by default). The twin's
nodes run with ``drill_twin/ros/fastdds_profile.xml`` (a heartbeat every 50 ms, ``ros.transport``).
Each trial: a bare rclpy writer publishes a Float64 (its publication time) at 1 kHz at the twin's
control QoS to a reader in another process; the reader is stopped with SIGSTOP for ``--stop-s``
(its shared-memory port fills and samples are lost) and continued. Reported per trial: the
longest gap between deliveries after the SIGCONT (the repair stall; the backlog itself is
delivered at callback speed), and when the first sample published after the SIGCONT arrived.
Both transports alternate, trial by trial, in the same command; the ratio is default / twin.

    .venv/bin/python benchmarks/bench_repair.py [--trials 3] [--stop-s 2]

DDS stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from timing import cpu_description  # noqa: E402
from drill_twin.ros.transport import PROFILE  # noqa: E402

_NODE = """
import sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy, DurabilityPolicy
from std_msgs.msg import Float64
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)  # the twin's CONTROL_QOS
rclpy.init()
node = rclpy.create_node("repair_" + sys.argv[1])
if sys.argv[1] == "writer":
    pub = node.create_publisher(Float64, "repair/x", qos)
    while pub.get_subscription_count() == 0:
        time.sleep(0.01)
    print("matched", flush=True)
    t_end = time.time() + float(sys.argv[2])
    while time.time() < t_end:
        pub.publish(Float64(data=time.time()))
        time.sleep(0.001)
    time.sleep(1.0)
else:
    out = open(sys.argv[2], "w")
    node.create_subscription(Float64, "repair/x", lambda m: out.write(f"{time.time()} {m.data}\\n"), qos)
    try:
        rclpy.spin(node)
    except BaseException:
        pass
    out.close()
"""


def trial(profile: str | None, stop_s: float, domain: int, workdir: Path) -> tuple[float, float]:
    """(longest delivery gap after the SIGCONT [s], arrival of the first sample published after it [s])."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if profile:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    recv = workdir / f"recv_{domain}.txt"
    reader = subprocess.Popen([sys.executable, "-c", _NODE, "reader", str(recv)], env=env, cwd=workdir)
    writer = subprocess.Popen([sys.executable, "-c", _NODE, "writer", str(3.0 + stop_s + 3.0)], env=env, cwd=workdir,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout is not None
        if writer.stdout.readline().strip() != "matched":
            raise RuntimeError("the writer never matched the reader")
        time.sleep(2.0)  # 2 s of the stream, then the stop
        os.kill(reader.pid, signal.SIGSTOP)
        time.sleep(stop_s)
        t_cont = time.time()
        os.kill(reader.pid, signal.SIGCONT)
        writer.wait(60)
    finally:
        os.kill(reader.pid, signal.SIGCONT)
        reader.send_signal(signal.SIGINT)
        reader.wait(30)
        if writer.poll() is None:
            writer.kill()
    rows = np.loadtxt(recv, ndmin=2)
    arrived, published = rows[:, 0], rows[:, 1]
    gaps = np.diff(arrived[arrived >= t_cont])  # deliveries after the SIGCONT (none while stopped)
    first = arrived[published > t_cont]
    return float(gaps.max()) if gaps.size else float("nan"), float(first[0] - t_cont) if first.size else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=3, help="trials of each transport (default 3)")
    ap.add_argument("--stop-s", type=float, default=2.0, help="how long the reader is stopped [s] (default 2)")
    a = ap.parse_args(argv)
    print(f"cpu: {cpu_description()}")
    base = 1 + os.getpid() % 80
    res: dict[str, list[tuple[float, float]]] = {"default": [], "twin": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.trials):
            for name, profile in (("default", None), ("twin", str(PROFILE))):
                res[name].append(trial(profile, a.stop_s, base + (2 * i + (name == "twin")) % 20, Path(tmp)))
    for name, rows in res.items():
        gaps = ", ".join(f"{g:.3f}" for g, _ in rows)
        firsts = ", ".join(f"{f:.3f}" for _, f in rows)
        print(f"{name:8s} longest gap after SIGCONT [s]: {gaps}; first new sample after [s]: {firsts}")
    g_def = float(np.median([g for g, _ in res["default"]]))
    g_twin = float(np.median([g for g, _ in res["twin"]]))
    print(f"median longest gap: default {g_def:.3f} s, twin profile {g_twin:.3f} s: {g_def / g_twin:.0f}x shorter "
          f"with the twin's {PROFILE.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
