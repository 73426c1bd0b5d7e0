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
    known = {"/rig1/" + t for t in topics.PLANT_TOPICS + topics.CONTROLLER_TOPICS} | {topics.DIAGNOSTICS}
    paths = [p["value"].split(".", 1)[0] for c in lay["configById"].values() for p in c.get("paths", [])]
    paths += [c[k] for c in lay["configById"].values() for k in ("topicPath", "topicToRender") if k in c]
    assert paths and set(paths) <= known, set(paths) - known

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(lay["layout"])) == sorted(lay["configById"])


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
