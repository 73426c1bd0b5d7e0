"""The live view's pure parts: CDR decoding, the dashboard state, units, the page server,
the shipped Foxglove layout, the packaging of the assets, and the CLI's bad-input lines."""

from __future__ import annotations

import json
import math
import re
import socket
import struct
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from drill_twin.core.severity import severity
from drill_twin.view.cdr import CdrError, clock_ns, float64_data
from drill_twin.view.state import RPM_PER_RAD_S, StatusRecord, TwinView, display_units, split_topic

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


# --------------------------------------------------------------------------- CDR
@pytest.mark.parametrize("x", [0.0, -1.5, 12.566370614359172, 1e300, -0.0])
def test_float64_decoder_matches_rclpy_serialization(x):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    assert float64_data(serialize_message(Float64(data=x))) == x
    assert float64_data(b"\x00\x00\x00\x00" + struct.pack(">d", x)) == x  # big-endian CDR


def test_clock_decoder_matches_rclpy_serialization():
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    m = Clock()
    m.clock.sec, m.clock.nanosec = 1234, 567_890_123
    assert clock_ns(serialize_message(m)) == 1234 * 10**9 + 567_890_123


@pytest.mark.parametrize("buf", [b"", b"\x00\x01\x00\x00\x01", b"\x07\x01\x00\x00" + bytes(8), b"\x00\x09\x00\x00" + bytes(8)])
def test_bad_cdr_is_an_error_not_a_value(buf):
    with pytest.raises(CdrError):
        float64_data(buf)


# --------------------------------------------------------------------------- state
def test_split_topic_and_units():
    assert split_topic("/dmm/bit_speed") == ("", "dmm/bit_speed")
    assert split_topic("/rig1/a/top_drive/speed") == ("/rig1/a", "top_drive/speed")
    assert split_topic("/top_drive/torque") is None and split_topic("/chatter") is None
    assert display_units(6500.0, 245e3) == {"tob": "kN m", "tob_scale": 1e-3, "wob": "kN", "wob_scale": 1e-3}
    lab = display_units(3.2, 450.0)  # a lab rig: N m and N
    assert (lab["tob"], lab["tob_scale"], lab["wob"], lab["wob_scale"]) == ("N m", 1.0, "N", 1.0)
    assert display_units(100.0, 1000.0)["tob"] == "kN m"
    assert display_units(0.5, 245e3)["tob"] == "kN m"  # a field string at rest: still kN m
    assert display_units(50.0, 5e3) == {"tob": "N m", "tob_scale": 1.0, "wob": "kN", "wob_scale": 1e-3}


def _feed(view: TwinView, t: np.ndarray, w_bit: np.ndarray, wall0: float = 100.0, ns: str = "") -> None:
    """DMM samples on /clock time ``t`` [s] (one /clock each), arriving 1 ms of wall time apart."""
    for k, (tk, wk) in enumerate(zip(t, w_bit)):
        wall = wall0 + k * 1e-3
        view.on_clock(int(round(tk * 1e9)), wall)
        view.on_float(f"{ns}/top_drive/speed", 12.0, wall)
        view.on_float(f"{ns}/dmm/bit_speed", float(wk), wall)
        view.on_float(f"{ns}/dmm/tob", 1000.0 + k, wall)
        view.on_float(f"{ns}/dmm/wob", 245e3, wall)


def _diag(view: TwinView, wall: float, ns: str = "", rpm: float = 120.0) -> None:
    view.on_diagnostics([
        StatusRecord("plant_node: plant", 0, "running", f"drill_twin{ns}",
                     {"set_speed_rpm": str(rpm), "sim_time_s": "3.0", "wall_s": "0.3", "realtime_factor": "10.0",
                      "mode": "lockstep", "watchdog_trips": "0"}),
        StatusRecord("controller_node: controller", 1, "sampled", f"drill_twin{ns}",
                     {"strategy": "softspeed", "set_speed_rpm": str(rpm)}),
    ], wall)


def test_rows_pair_each_dmm_sample_and_severity_is_the_cores():
    view = TwinView(window_s=2.0, stale_s=5.0)
    t = np.arange(200) * 0.02
    w = 12.566 + 8.0 * np.sin(2 * np.pi * t / 1.7)
    _diag(view, 100.0)
    _feed(view, t, w)
    view.tick(100.5)  # finalizes the last row (pending over 0.1 s), adds a severity point
    s = view.snapshot(wall_s=100.5)
    assert s["status"] == "live" and s["reset"] and s["ns"] == ""
    rows = s["rows"]
    # the last 2 s (+5 %) of sim time are kept, one row per bit-speed sample, its own TOB / WOB
    assert rows[-1][1] == pytest.approx(t[-1]) and rows[0][1] >= t[-1] - 2.1 - 1e-9
    k = len(t) - len(rows)
    for r, tk, wk, tob in zip(rows, t[k:], w[k:], 1000.0 + np.arange(k, len(t))):
        assert r[1] == pytest.approx(tk) and r[2] == pytest.approx(wk * RPM_PER_RAD_S)
        assert r[3] == pytest.approx(12.0 * RPM_PER_RAD_S) and r[4] == tob and r[5] == 245e3
    omega = 120.0 / RPM_PER_RAD_S
    assert s["latest"]["severity"] == pytest.approx(severity(t, w, omega, 2.0), rel=1e-12)
    assert s["controller"]["strategy"] == "softspeed" and s["plant"]["level"] == "OK"
    assert s["controller"]["level"] == "WARN"
    assert s["time"]["base"] == "clock" and s["time"]["sim_s"] == pytest.approx(t[-1])
    assert s["time"]["realtime_factor"] == 10.0
    # a delta carries only what is new
    d = view.snapshot(since_seq=s["seq"], epoch=s["epoch"], wall_s=100.5)
    assert not d["reset"] and d["rows"] == [] and d["severity"] == []
    _feed(view, np.array([t[-1] + 0.02]), np.array([13.0]), wall0=100.6)
    view.tick(100.8)
    d = view.snapshot(since_seq=s["seq"], epoch=s["epoch"], wall_s=100.8)
    assert [r[1] for r in d["rows"]] == [pytest.approx(t[-1] + 0.02)] and len(d["severity"]) == 1


def test_waiting_when_stale_and_a_new_epoch_on_restart_or_time_going_back():
    view = TwinView(window_s=60.0, stale_s=1.0)
    assert view.snapshot(wall_s=0.0)["status"] == "waiting"
    _feed(view, np.arange(50) * 0.02, np.full(50, 12.0), wall0=10.0)
    view.tick(10.1)
    s = view.snapshot(wall_s=10.1)
    assert s["status"] == "live"
    view.tick(12.0)  # 1.95 s without a sample
    w = view.snapshot(since_seq=s["seq"], epoch=s["epoch"], wall_s=12.0)
    assert w["status"] == "waiting" and "no DMM sample" in w["reason"]
    _feed(view, np.arange(5) * 0.02 + 20.0, np.full(5, 12.0), wall0=12.5)  # the twin is back
    r = view.snapshot(since_seq=s["seq"], epoch=s["epoch"], wall_s=12.6)
    assert r["status"] == "live" and r["epoch"] != s["epoch"] and r["reset"]
    assert [row[1] for row in r["rows"][:4]] == pytest.approx([20.0, 20.02, 20.04, 20.06])  # /clock origin + k / 50 Hz
    # sim time going far back (a lock-step twin restarted within stale_s) is a new run too
    _feed(view, np.arange(5) * 0.02, np.full(5, 12.0), wall0=12.7)
    view.tick(13.0)
    b = view.snapshot(since_seq=r["seq"], epoch=r["epoch"], wall_s=13.0)
    assert b["epoch"] != r["epoch"] and [row[1] for row in b["rows"]] == pytest.approx(list(np.arange(5) * 0.02))


def test_namespaces_are_separate_twins_and_bad_values_are_rejected():
    view = TwinView(stale_s=5.0)
    _feed(view, np.arange(10) * 0.02, np.full(10, 10.0), ns="/rig1")
    _feed(view, np.arange(10) * 0.02, np.full(10, 20.0), ns="/rig2")
    _diag(view, 100.0, ns="/rig2", rpm=60.0)
    view.on_float("/rig1/dmm/bit_speed", math.nan, 100.5)
    view.on_float("/rig1/dmm/tob", math.inf, 100.5)
    view.tick(100.3)
    assert view.namespaces() == ["/rig1", "/rig2"] and view.rejected == 2
    a, b = view.snapshot("/rig1", wall_s=100.3), view.snapshot("/rig2", wall_s=100.3)
    assert a["ns"] == "/rig1" and all(r[2] == pytest.approx(10.0 * RPM_PER_RAD_S) for r in a["rows"])
    assert b["controller"]["set_speed_rpm"] == "60.0" and a["controller"] == {}
    assert "severity" not in a["latest"]  # no set speed known for rig1: no severity, not a guess
    assert view.snapshot("/nope", wall_s=100.3)["ns"] == "/rig1"  # unknown: the first twin
    json.dumps(a, allow_nan=False)  # strict JSON: the page parses it


# --------------------------------------------------------------------------- page server
@pytest.fixture
def dashboard():
    from drill_twin.view.dashboard import DashboardServer

    view = TwinView(stale_s=5.0)
    srv = DashboardServer(view, "127.0.0.1", 0).start()
    yield view, srv
    srv.stop()


def _get(url: str) -> tuple[int, str, bytes]:
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.status, r.headers["Content-Type"], r.read()


def test_page_and_assets_are_self_contained(dashboard):
    _, srv = dashboard
    code, ctype, html = _get(srv.url)
    assert code == 200 and ctype.startswith("text/html") and b"Waiting for the twin" in html
    refs = re.findall(rb'(?:src|href)="([^"]+)"', html)
    assert refs and all(not re.match(rb"[a-z]+:|//", r) for r in refs), refs  # relative: served here
    for name in refs:
        assert _get(srv.url + name.decode())[0] == 200
    for name in ("index.html", "app.js", "style.css", "favicon.svg"):
        body = _get(srv.url + name)[2].replace(b'xmlns="http://www.w3.org/2000/svg"', b"")  # a name, not a fetch
        assert not re.search(rb"https?://|//cdn|@import|fonts\.google", body), name  # no asset from elsewhere


@pytest.mark.slow
def test_events_stream_and_read_only(dashboard):
    view, srv = dashboard
    _feed(view, np.arange(20) * 0.02, np.full(20, 12.0), wall0=__import__("time").monotonic())
    with urllib.request.urlopen(srv.url + "events", timeout=10) as r:
        assert r.headers["Content-Type"] == "text/event-stream"
        events = []
        for line in r:
            if line.startswith(b"data: "):
                events.append(json.loads(line[6:]))
                if len(events) == 3:
                    break
        assert srv.clients == 1  # this stream, counted while it is open
    assert events[0]["reset"] and len(events[0]["rows"]) >= 19
    assert all(not e["reset"] for e in events[1:]) and sum(len(e["rows"]) for e in events[1:]) <= 1
    # a closed stream is noticed at the server's next event (one a second at the least)
    bound = time.monotonic() + 30
    while srv.clients != 0:
        assert time.monotonic() < bound, f"{srv.clients} client(s) still counted after the close"
        time.sleep(0.02)
    for method in ("POST", "PUT", "DELETE"):
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(urllib.request.Request(srv.url, method=method, data=b"x"), timeout=10)
        assert e.value.code == 405
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(srv.url + "nope", timeout=10)
    assert e.value.code == 404


def test_assets_ship_as_package_data():
    import importlib.resources

    text = (ROOT / "setup.py").read_text()
    assert '"view/assets/*"' in text and "view_node = drill_twin.ros.view_node:main" in text
    files = {p.name for p in importlib.resources.files("drill_twin.view").joinpath("assets").iterdir()}
    assert {"index.html", "app.js", "style.css", "favicon.svg"} <= files


# --------------------------------------------------------------------------- layout
def test_shipped_foxglove_layout_is_the_generated_one_and_names_real_topics():
    from drill_twin import topics
    from drill_twin.view.layout import layout, layout_json

    assert (ROOT / "config" / "foxglove_layout.json").read_text() == layout_json("")
    lay = layout("/rig1")
    known = {"/rig1/" + t for t in topics.PLANT_TOPICS + topics.CONTROLLER_TOPICS + topics.ESTIMATE_TOPICS}
    known |= {topics.DIAGNOSTICS}
    paths = [p["value"].split(".", 1)[0] for c in lay["configById"].values() for p in c.get("paths", [])]
    paths += [c[k] for c in lay["configById"].values() for k in ("topicPath", "topicToRender") if k in c]
    assert paths and set(paths) <= known, set(paths) - known

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(lay["layout"])) == sorted(lay["configById"])
    # the estimate over the DMM truth on one plot; its spread and severity on their own
    series = {k: [p["value"] for p in c.get("paths", [])] for k, c in lay["configById"].items()}
    assert series["Plot!estimate"] == ["/rig1/estimate/bit_speed.data", "/rig1/dmm/bit_speed.data"]
    assert series["Plot!estimate_spread"] == ["/rig1/estimate/bit_speed_std.data", "/rig1/estimate/severity.data"]


# --------------------------------------------------------------------------- CLI
def _view(*args: str) -> subprocess.CompletedProcess:
    import os

    env = dict(os.environ)
    return subprocess.run([PY, "-m", "drill_twin", "view", *args], env=env, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("args, word", [(["--http-port", "70000"], "--http-port"),
                                        (["--foxglove-port", "-2"], "--foxglove-port"),
                                        (["--stale-s", "0"], "--stale-s"),
                                        (["--http-port", "x"], "--http-port")])
def test_cli_bad_input_is_one_error_line(args, word):
    r = _view(*args)
    assert r.returncode == 2 and r.stderr.startswith("error: ") and r.stderr.count("\n") == 1, r.stderr
    assert word in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("which", ["--http-port", "--foxglove-port"])
def test_cli_port_in_use_is_one_error_line(which):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        other = "--foxglove-port" if which == "--http-port" else "--http-port"
        r = _view(which, str(port), other, "0")
    assert r.returncode == 2 and r.stderr.startswith("error: ") and r.stderr.count("\n") == 1, r.stderr
    assert which in r.stderr


def test_write_layout_and_loopback_check(tmp_path):
    from drill_twin.ros.view_node import is_loopback, wanted_topic

    r = _view("--write-layout", str(tmp_path / "l.json"), "--namespace", "rig2")
    assert r.returncode == 0, r.stderr
    assert "/rig2/dmm/bit_speed" in (tmp_path / "l.json").read_text()
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.20")
    f64 = ["std_msgs/msg/Float64"]
    assert wanted_topic("/rig1/dmm/bit_speed", f64) == ("std_msgs/msg/Float64", "float", True)
    assert wanted_topic("/top_drive/torque_cmd", f64) == ("std_msgs/msg/Float64", "other", False)
    assert wanted_topic("/rig1/dmm/bit_speed", f64, "/rig2") is None
    assert wanted_topic("/dmm/bit_speed", ["std_msgs/msg/String"]) is None
    assert wanted_topic("/clock", ["rosgraph_msgs/msg/Clock"])[1] == "clock"
    # the estimator's topics: always read (the dashboard draws them, Foxglove gets them)
    assert wanted_topic("/rig1/estimate/bit_speed", f64) == ("std_msgs/msg/Float64", "estimate", True)
    assert wanted_topic("/estimate/severity", f64, "") == ("std_msgs/msg/Float64", "estimate", True)
    assert wanted_topic("/rig1/estimate/tob", f64, "/rig2") is None
    assert wanted_topic("/estimate/other", f64) is None


# --------------------------------------------------------------------------- the plant's twin/monitor batches
def _monitor_bytes(rows: np.ndarray, label: str | None = None) -> bytes:
    from rclpy.serialization import serialize_message

    from drill_twin.ros.plant_node import monitor_message

    m = monitor_message(rows.ravel().tolist())
    if label is not None:
        m.layout.dim[1].label = label
    return serialize_message(m)


def test_monitor_batch_round_trips_through_rclpy_serialization():
    from drill_twin.ros.view_node import monitor_rows
    from drill_twin.topics import MONITOR_COLUMNS

    rows = np.arange(21.0).reshape(3, len(MONITOR_COLUMNS))
    rows[1, 4:] = np.nan  # a step without a DMM sample
    got = monitor_rows(_monitor_bytes(rows))
    assert got.shape == rows.shape and np.array_equal(got, rows, equal_nan=True)
    assert monitor_rows(_monitor_bytes(np.zeros((0, len(MONITOR_COLUMNS))))).shape == (0, len(MONITOR_COLUMNS))


@pytest.mark.parametrize("bad", ["columns", "garbage", "float64"])
def test_a_foreign_monitor_batch_is_an_error_not_rows(bad):
    from drill_twin.ros.view_node import monitor_rows

    if bad == "columns":  # another writer's Float64MultiArray on the same name
        buf = _monitor_bytes(np.zeros((2, 7)), label="a,b,c,d,e,f,g")
    elif bad == "garbage":
        buf = b"\x00\x01\x00\x00\xff\xff\xff\x7f"
    else:
        buf = b"\x00\x01\x00\x00" + struct.pack("<d", 1.0)
    with pytest.raises(CdrError):
        monitor_rows(buf)


def test_monitor_rows_use_the_plants_sim_time_and_mask_the_single_topics():
    view = TwinView(stale_s=1.0)
    t = np.arange(10) * 0.02 + 3.0
    view.on_float("/dmm/bit_speed", 1.0, 0.0)  # a single-topic sample before the monitor showed up
    view.on_monitor("", zip(t, np.full(10, 12.0), np.full(10, 12.5), np.full(10, 9e3), np.full(10, 2.4e5)), 0.1)
    view.on_float("/dmm/bit_speed", 99.0, 0.15)  # the same twin's topic while the monitor feeds it: ignored
    view.tick(0.2)
    s = view.snapshot(wall_s=0.2)
    assert s["time"]["base"] == "monitor" and s["status"] == "live"
    assert [r[1] for r in s["rows"]] == pytest.approx(list(t))  # the plant's sim time, not a count or wall time
    assert [r[2] for r in s["rows"]] == pytest.approx([12.0 * RPM_PER_RAD_S] * 10)
    assert s["rows"][-1][3] == pytest.approx(12.5 * RPM_PER_RAD_S) and s["rows"][-1][5] == 2.4e5
    e1 = s["epoch"]
    # a restart (sim time back to 0): a new epoch
    view.on_monitor("", [(0.0, 5.0, 5.0, 1e3, 2.4e5)], 0.3)
    assert view.snapshot(wall_s=0.3)["epoch"] != e1
    # a non-finite row is rejected and counted, never shown
    view.on_monitor("", [(0.02, math.nan, 5.0, 1e3, 2.4e5)], 0.31)
    assert view.snapshot(wall_s=0.31)["rejected"] == 1
    # once stale, the single topics count again (a bag played where the twin ran)
    view.tick(5.0)
    view.on_float("/dmm/bit_speed", 7.0, 5.1)
    view.on_float("/dmm/bit_speed", 7.5, 5.12)
    assert view.snapshot(wall_s=5.12)["time"]["base"] in ("wall", "clock")


# --------------------------------------------------------------------------- the estimator's estimate/*
def _estimate(view: TwinView, ns: str, vals: list[tuple[float, float, float, float]], srcs: list[float],
              arrival: float, drain_order: bool = True) -> None:
    """Estimates published at ``srcs`` [s, the writer's clock], taken at ``arrival`` [s, monotonic]:
    topic by topic (as the view's drain takes them: every bit speed first), or sample by sample."""
    names = [f"{ns}/estimate/bit_speed", f"{ns}/estimate/bit_speed_std", f"{ns}/estimate/tob", f"{ns}/estimate/severity"]
    order = [(c, k) for c in range(4) for k in range(len(vals))] if drain_order else \
        [(c, k) for k in range(len(vals)) for c in range(4)]
    for c, k in order:
        view.on_float(names[c], vals[k][c], arrival, srcs[k] + c * 1e-5)  # the four of a sample in this order


def test_estimate_is_placed_on_the_dmm_samples_it_follows_even_when_it_lags():
    """Monitor rows (plant at 10x real time) and a lagging estimator that joined at DMM sample 5: estimate j
    is drawn at sample 5 + j's sim time, whether it arrives before or after the batch holding that sample."""
    view = TwinView(stale_s=5.0, dmm_rate_hz=50.0)
    n = 100
    t = 3.0 + 0.02 * np.arange(n)
    pub = 1000.0 + 0.002 * np.arange(n)  # the plant's wall time of each DMM step [s since the epoch]
    rows = [(t[k], 10.0 + k, 12.0, 5e3, 2.4e5, pub[k]) for k in range(n)]
    est = [(20.0 + j, 0.5 + 0.01 * j, 4e3 + j, 0.1 * j) for j in range(n - 5)]
    src = [pub[5 + j] + 1e-4 + 0.003 * j for j in range(n - 5)]  # after its sample, later and later (it lags)
    arrival = 50.0
    view.on_monitor("", rows[:25], arrival)
    _estimate(view, "", est[:3], src[:3], arrival + 0.01)
    view.on_monitor("", rows[25:50], arrival + 0.05)
    _estimate(view, "", est[3:40], src[3:40], arrival + 0.06, drain_order=False)
    view.on_monitor("", rows[50:], arrival + 0.1)
    _estimate(view, "", est[40:], src[40:], arrival + 0.15)
    view.tick(arrival + 0.3)
    s = view.snapshot(wall_s=arrival + 0.3)
    assert s["status"] == "live" and s["estimate_columns"] == ["seq", "t_s", "bit_rad_s", "bit_std_rad_s", "tob_nm",
                                                                 "severity"]
    got = s["estimate"]
    assert len(got) == n - 5 and s["estimate_samples"] == n - 5 and view.rejected == 0
    assert [e[1] for e in got] == pytest.approx(list(t[5:]), abs=1e-9)  # the DMM rows' own time axis
    assert [tuple(e[2:]) for e in got] == est  # SI, each column with its own sample
    assert s["latest"]["estimate"] == dict(zip(["t_s", "bit_rad_s", "bit_std_rad_s", "tob_nm", "severity"],
                                               [pytest.approx(t[-1]), *est[-1]]))
    assert [r[1] for r in s["rows"]] == pytest.approx(list(t))  # the DMM rows are untouched
    json.dumps(s, allow_nan=False)
    # a delta carries only the new points
    d = view.snapshot(since_seq=s["seq"], epoch=s["epoch"], wall_s=arrival + 0.3)
    assert d["estimate"] == [] and not d["reset"]


def test_estimate_over_single_dmm_topics_on_clock_time():
    """A twin read from its topics (a bag with /clock): the estimate follows the DMM sample published before it."""
    view = TwinView(stale_s=5.0)
    t = np.arange(30) * 0.02 + 7.0
    _feed(view, t, np.full(30, 12.0), wall0=100.0)  # DMM sample k arrives (and is stamped) at 100 + k ms
    # no source timestamps (a writer that gives none): the arrival stands in on both sides
    _estimate(view, "", [(11.0 + j, 0.3, 1e3, 0.2) for j in range(20)], [100.0105 + j * 1e-3 for j in range(20)],
              0.0)  # (arrival unused where src is given)
    view.tick(100.5)
    s = view.snapshot(wall_s=100.5)
    assert [e[1] for e in s["estimate"]] == pytest.approx(list(t[10:30]))  # estimate 0 after sample 10
    assert s["time"]["base"] == "clock"


def test_estimate_alone_is_the_bit_speed_of_a_rig_without_dmm():
    """No DMM stream: the estimate has its own time base and keeps the twin live; nothing waits for it."""
    view = TwinView(stale_s=1.0)
    for k in range(20):  # wall time: one estimate every 20 ms
        _estimate(view, "/rig", [(10.0 + k, 0.4, 2e3, 0.3)], [500.0 + 0.02 * k], 10.0 + 0.02 * k)
    view.tick(10.5)
    s = view.snapshot(wall_s=10.5)
    assert s["ns"] == "/rig" and s["status"] == "live" and s["rows"] == [] and s["time"]["base"] == "wall"
    assert [e[1] for e in s["estimate"]] == pytest.approx([0.02 * k for k in range(20)])
    assert [e[2] for e in s["estimate"]] == [10.0 + k for k in range(20)]
    view.tick(12.0)
    assert view.snapshot(wall_s=12.0)["status"] == "waiting"  # the estimator stopped
    # on a /clock (a played rig log): sim time from the clock origin plus the count
    clocked = TwinView(stale_s=1.0)
    clocked.on_clock(40 * 10**9, 20.0)
    for k in range(5):
        _estimate(clocked, "", [(10.0, 0.4, 2e3, 0.3)], [600.0 + 0.02 * k], 20.0 + 0.001 * k)
    clocked.tick(20.2)
    c = clocked.snapshot(wall_s=20.2)
    assert c["time"]["base"] == "clock" and [e[1] for e in c["estimate"]] == pytest.approx([40.0, 40.02, 40.04,
                                                                                              40.06, 40.08])
    assert c["time"]["sim_s"] == pytest.approx(40.08)


def test_dmm_without_estimate_has_no_estimate_and_bad_estimates_are_rejected_not_drawn():
    view = TwinView(stale_s=5.0)
    t = np.arange(40) * 0.02
    _feed(view, t, np.full(40, 12.0), wall0=100.0)
    view.tick(100.5)
    s = view.snapshot(wall_s=100.5)
    assert s["status"] == "live" and s["estimate"] == [] and "estimate" not in s["latest"]
    assert s["estimate_samples"] == 0
    # non-finite estimates: rejected and counted; the point keeps its place, that column null
    vals = [(11.0, 0.3, 1e3, 0.2), (math.nan, 0.3, 1e3, 0.2), (11.2, math.inf, -math.inf, math.nan), (11.3, 0.3, 1e3, 0.2)]
    _estimate(view, "", vals, [100.0205 + j * 1e-3 for j in range(4)], 100.6)
    view.tick(100.7)
    s = view.snapshot(wall_s=100.7)
    assert view.rejected == 4 and s["rejected"] == 4
    e = s["estimate"]
    assert [x[1] for x in e] == pytest.approx(list(t[20:24]))
    assert [list(x[2:]) for x in e] == [[11.0, 0.3, 1e3, 0.2], [None, 0.3, 1e3, 0.2], [11.2, None, None, None],
                                        [11.3, 0.3, 1e3, 0.2]]
    json.dumps(s, allow_nan=False)  # strict JSON: nothing non-finite reaches the page
    # a lost estimate/bit_speed_std: that point's std is null, the next ones keep theirs
    view.on_float("/estimate/bit_speed", 12.0, 100.8, 100.0245)
    view.on_float("/estimate/bit_speed", 12.1, 100.8, 100.0255)
    view.on_float("/estimate/bit_speed_std", 0.7, 100.8, 100.02551)
    for name in ("/estimate/tob", "/estimate/severity"):
        view.on_float(name, 1.0, 100.8, 100.02451)
        view.on_float(name, 2.0, 100.8, 100.02552)
    view.tick(101.0)
    e = view.snapshot(wall_s=101.0)["estimate"]
    assert [list(x[2:]) for x in e[-2:]] == [[12.0, None, 1.0, 1.0], [12.1, 0.7, 2.0, 2.0]]
    # a lost estimate/bit_speed: the rest of its sample is dropped, not taken for the next sample's
    for name in ("/estimate/bit_speed_std", "/estimate/tob", "/estimate/severity"):
        view.on_float(name, -1.0, 101.1, 100.02651)
    view.on_float("/estimate/bit_speed", 12.3, 101.1, 100.0275)
    for name in ("/estimate/bit_speed_std", "/estimate/tob", "/estimate/severity"):
        view.on_float(name, 3.0, 101.1, 100.02751)
    view.tick(101.3)
    e = view.snapshot(wall_s=101.3)["estimate"]
    assert list(e[-1][2:]) == [12.3, 3.0, 3.0, 3.0]
