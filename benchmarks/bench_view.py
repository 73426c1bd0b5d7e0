"""Does the live view disturb the plant? The same runs without and with the view attached,
side by side in one process, alternating (A B A B ...).

    .venv/bin/python benchmarks/bench_view.py                     # 2 rounds, 30 s real time, 60 sim s lock-step
    .venv/bin/python benchmarks/bench_view.py --rounds 1 --seconds 10 --sim-seconds 30   # a quicker look
    .venv/bin/python benchmarks/bench_view.py --only realtime|lockstep

"With the view" = ``view_node`` (Foxglove WebSocket + dashboard) started before the twin,
a Foxglove WebSocket client subscribed to the topics of the shipped layout
(``config/foxglove_layout.json``; ``--foxglove-topics all``: every channel the view
advertises, /clock included, the heaviest client) and headless Chromium showing the
dashboard (12.5 updates a second), all on this machine. ``--attach`` picks which of the
two clients connect (``none``: the view alone), to see what each costs.

- realtime: plant_node (real-time mode) + controller_node; a subscriber in this process
  timestamps every ``dmm/bit_speed`` sample; period jitter = |interval - 20 ms| p50/p99/max,
  missed periods (intervals over 1.5 periods, counting the periods skipped), and the
  plant's own publish-side figures from its final report.
- lockstep: ``drill-twin up`` (lock-step) for ``--sim-seconds``; sim seconds per wall second
  (the plant's report). The issue's bar: at most 10 % slower with the view.

The CPU seconds the view and the browser used are printed beside each run. DDS stays on
loopback; the browser too (see test/viewutil.py).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "test"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from timing import cpu_description  # noqa: E402
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) of a process and its children so far."""
    import psutil

    try:
        p = psutil.Process(pid)
        procs = [p] + p.children(recursive=True)
    except psutil.Error:
        return 0.0
    total = 0.0
    for q in procs:
        try:
            t = q.cpu_times()
            total += t.user + t.system
        except psutil.Error:
            pass
    return total


ATTACH = ("foxglove", "browser")  # what connects to the view (--attach); the view itself always runs

# The floor of any live page: one number, 10 updates a second, nothing else (--attach floor). What
# headless Chromium showing it costs the plant is what ANY dashboard at >= 10 updates/s costs at least.
FLOOR_PAGE = b"""<!doctype html><html><body style="background:#111;color:#eee;font:40px sans-serif">
<div id="v">0</div><script>let n = 0; window.dashboardUpdates = 0;
setInterval(() => { document.getElementById("v").textContent = String(++n); window.dashboardUpdates = n; }, 100);
</script></body></html>"""


@contextlib.contextmanager
def floor_server() -> Iterator[str]:
    """The floor page on 127.0.0.1 (any free port); its URL."""
    import http.server
    import threading

    class H(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(FLOOR_PAGE)))
            self.end_headers()
            self.wfile.write(FLOOR_PAGE)

        def log_message(self, *a: Any) -> None:
            pass

    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), H)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    try:
        yield f"http://127.0.0.1:{srv.server_address[1]}/"
    finally:
        srv.shutdown()
        srv.server_close()


@contextlib.contextmanager
def attached(view: bool) -> Iterator[dict[str, Any]]:
    """Nothing, or the view + (by default) a Foxglove client on every channel + Chromium on the dashboard."""
    info: dict[str, Any] = {"view": view}
    if not view:
        yield info
        return
    from viewutil import Browser, FoxgloveClient, start_view, view_urls

    with start_view(*VIEW_ARGS) as v, contextlib.ExitStack() as stack:
        urls = view_urls(v)
        fg = br = None
        if "foxglove" in ATTACH:
            fg = stack.enter_context(FoxgloveClient(urls["ws"]))
            if FOXGLOVE_TOPICS == "all":
                fg.subscribe_all()
            else:
                fg.subscribe(*layout_topics())
        if "browser" in ATTACH:
            br = stack.enter_context(Browser(urls["http"], 1400, 900))
            br.wait_for("document.getElementById('probe').dataset.status === 'waiting'", 60, "the dashboard to load")
        elif "floor" in ATTACH:
            br = stack.enter_context(Browser(stack.enter_context(floor_server()), 1400, 900))
            br.wait_for("window.dashboardUpdates > 0", 60, "the floor page to run")
        info.update(view_pid=v.proc.pid, browser_pid=br.proc.pid if br else None)
        c0 = (_cpu_s(v.proc.pid), _cpu_s(br.proc.pid) if br else 0.0)
        try:
            yield info
        finally:
            info["fg_messages"] = sum(len(m) for m in fg.messages.values()) if fg else "-"
            info["fg_channels"] = len(fg.channels) if fg else "-"
            info["page_points"] = (br.evaluate("Number(document.getElementById('probe').dataset.speedTotal)")
                                   if br and "browser" in ATTACH else "-")
            info["page_updates"] = br.evaluate("window.dashboardUpdates") if br else "-"
            info["view_cpu_s"] = _cpu_s(v.proc.pid) - c0[0]
            info["browser_cpu_s"] = (_cpu_s(br.proc.pid) - c0[1]) if br else 0.0
            v.stop(signal.SIGINT)


VIEW_ARGS: list[str] = []
FOXGLOVE_TOPICS = "layout"


def layout_topics() -> list[str]:
    """The topics the shipped Foxglove layout's panels show (what a user opening it subscribes to)."""
    import re

    text = (ROOT / "config" / "foxglove_layout.json").read_text()
    return sorted(set(re.findall(r'"(/[a-z_]+(?:/[a-z_]+)*)[".\[]', text)))


def realtime_run(seconds: float, view: bool) -> dict[str, Any]:
    from rosutil import RosProbe, start_controller, start_plant

    summary = Path(tempfile.mkdtemp(prefix="bench_view_")) / "summary.json"
    with attached(view) as att, RosProbe("bench_view_probe") as probe:
        bit = probe.collect("dmm/bit_speed", depth=100000)
        with start_plant({"mode": "realtime", "summary_path": str(summary), "wob_kn": 191.0}) as plant, \
                start_controller({"wob_kn": 191.0}, lockstep=False):
            probe.spin_until(lambda: len(bit) > 0, 60.0, "the DMM stream")
            probe.spin_for(1.0)  # start-up transient of the processes
            n0 = len(bit)
            probe.spin_for(seconds)
            t = np.array(bit.t[n0:])
            plant.stop(signal.SIGINT)
    rep = json.loads(summary.read_text())
    if len(t) < 3:
        print(f"warning: only {len(t)} DMM samples in {seconds:g} s (view {view}): the plant stalled; "
              f"its report: {rep.get('slipped_periods')} slipped periods, load {os.getloadavg()[0]:.1f}")
    iv = np.diff(t) if len(t) >= 3 else np.full(2, np.nan)  # nan: no figure, never a made-up one
    jit = np.abs(iv - 0.02) * 1e3
    gaps = np.nan_to_num(iv / 0.02)
    out = {"view": view, "samples": int(len(t)), "rx_jitter_p50_ms": float(np.percentile(jit, 50)),
           "rx_jitter_p99_ms": float(np.percentile(jit, 99)), "rx_jitter_max_ms": float(np.max(jit)),
           "rx_missed_periods": int(sum(int(round(g)) - 1 for g in gaps if g > 1.5)),
           "plant_jitter_p99_ms": rep["dmm_jitter_p99_ms"], "plant_missed_periods": rep["dmm_missed_periods"],
           "plant_deadline_misses": rep["deadline_misses"], "load": os.getloadavg()[0]}
    out.update({k: v for k, v in att.items() if k not in ("fg", "browser", "view")})
    return out


def lockstep_run(sim_seconds: float, view: bool) -> dict[str, Any]:
    from drill_twin.cli.up import closed_loop

    with attached(view) as att:
        r = closed_loop("stiff", "lockstep", sim_seconds, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rep = r.report or {}
    out = {"view": view, "exit_code": r.exit_code, "sim_s": rep.get("sim_time_s"), "wall_s": rep.get("wall_s"),
           "sim_s_per_wall_s": rep.get("realtime_factor"), "rtt_p99_ms": rep.get("reply_rtt_p99_ms"),
           "load": os.getloadavg()[0]}
    out.update({k: v for k, v in att.items() if k not in ("fg", "browser", "view")})
    return out


def _fmt_cpu(r: dict[str, Any]) -> str:
    if not r["view"]:
        return "-"
    return f"view {r['view_cpu_s']:.1f} s, browser {r['browser_cpu_s']:.1f} s"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2, help="alternating without/with pairs (default 2)")
    ap.add_argument("--seconds", type=float, default=30.0, help="real-time run length [s] (default 30)")
    ap.add_argument("--sim-seconds", type=float, default=60.0, help="lock-step sim time [s] (default 60)")
    ap.add_argument("--only", choices=("realtime", "lockstep"), default=None)
    ap.add_argument("--attach", default="foxglove,browser",
                    help="what connects to the view: a comma list of foxglove, browser, or 'none' (default both); "
                         "'floor' instead of browser: headless Chromium on a page that only changes one number "
                         "10 times a second (what any live page costs at least)")
    ap.add_argument("--foxglove-topics", choices=("layout", "all"), default="layout",
                    help="the Foxglove client subscribes to the shipped layout's topics (default) or to every "
                         "channel the view advertises (the heaviest client: /clock and torque_cmd included)")
    ap.add_argument("--view-args", default="", help="extra arguments for the view, e.g. '--cpu-priority low'")
    a = ap.parse_args()
    global ATTACH, FOXGLOVE_TOPICS
    FOXGLOVE_TOPICS = a.foxglove_topics
    ATTACH = tuple(x for x in a.attach.split(",") if x in ("foxglove", "browser", "floor"))
    VIEW_ARGS.extend(a.view_args.split())
    print(f"command: {' '.join([os.path.relpath(sys.executable, ROOT)] + sys.argv)}")
    print(f"machine: {cpu_description()}, load average {os.getloadavg()}")
    if a.only in (None, "realtime"):
        rows = [realtime_run(a.seconds, view) for _ in range(a.rounds) for view in (False, True)]
        print(f"\nreal time, DMM 50 Hz, {a.seconds:g} s per run, received in another process:")
        print("| view | samples | rx jitter p50 / p99 / max [ms] | rx missed periods | plant p99 [ms] | plant missed "
              "| WS msgs | page points | CPU (view, browser) | load |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {'with' if r['view'] else 'without'} | {r['samples']} | {r['rx_jitter_p50_ms']:.2f} / "
                  f"{r['rx_jitter_p99_ms']:.2f} / {r['rx_jitter_max_ms']:.1f} | {r['rx_missed_periods']} | "
                  f"{r['plant_jitter_p99_ms']:.2f} | {r['plant_missed_periods']} | {r.get('fg_messages', '-')} | "
                  f"{r.get('page_points', '-')} | {_fmt_cpu(r)} | {r['load']:.2f} |")
        for view in (False, True):
            sel = [r for r in rows if r["view"] == view]
            print(f"  {'with   ' if view else 'without'} the view: rx jitter p99 median of runs "
                  f"{np.nanmedian([r['rx_jitter_p99_ms'] for r in sel]):.2f} ms, missed periods "
                  f"{sum(r['rx_missed_periods'] for r in sel)} in {sum(r['samples'] for r in sel)} samples")
        print("  json:", json.dumps(rows))
    if a.only in (None, "lockstep"):
        rows = [lockstep_run(a.sim_seconds, view) for _ in range(a.rounds) for view in (False, True)]
        print(f"\nlock-step, {a.sim_seconds:g} sim s per run (stiff, 100 Hz control):")
        print("| view | sim s / wall s | reply RTT p99 [ms] | WS msgs | page points | CPU (view, browser) | load |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {'with' if r['view'] else 'without'} | {r['sim_s_per_wall_s']:.2f} | {r['rtt_p99_ms']:.2f} | "
                  f"{r.get('fg_messages', '-')} | {r.get('page_points', '-')} | {_fmt_cpu(r)} | {r['load']:.2f} |")
        base = np.median([r["sim_s_per_wall_s"] for r in rows if not r["view"]])
        withv = np.median([r["sim_s_per_wall_s"] for r in rows if r["view"]])
        drop = 1.0 - withv / base
        print(f"  lock-step speed with the view: {withv:.2f} vs {base:.2f} sim s per wall s without "
              f"(ratio {withv / base:.3f}, {100 * drop:+.1f} % slower)")
        if drop > 0.10:
            print(f"warning: the view slows lock-step by {100 * drop:.1f} %, more than the 10 % budget")
        if any(r["exit_code"] for r in rows):
            print("warning: a lock-step run did not exit 0: " + ", ".join(str(r["exit_code"]) for r in rows))
        print("  json:", json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
