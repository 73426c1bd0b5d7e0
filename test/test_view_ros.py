"""The live view on the real graph: a real Foxglove WebSocket client against the real server,
fed by a real view_node process watching real plant and controller processes."""

from __future__ import annotations

import json
import signal
import struct
import time
import urllib.request

import pytest

from rosutil import RosProbe, start_controller, start_plant
from viewutil import SUBPROTOCOL, FoxgloveClient, start_view, view_urls

pytestmark = pytest.mark.ros


def _f64(payload: bytes) -> float:
    assert payload[:2] == b"\x00\x01", payload[:4]  # little-endian CDR
    return struct.unpack_from("<d", payload, 4)[0]


def _overlap(a: list[float], b: list[float], n: int) -> tuple[int, int] | None:
    """(i, j) with a[i:i+n] == b[j:j+n], where one stream's first sample is in the other
    (the two readers may have joined the DDS stream at different samples); None if not yet.
    Every place the first sample's value occurs is tried: a stalled bit repeats a value."""
    if len(a) < n or len(b) < n:
        return None
    for j in (j for j, v in enumerate(b[:len(b) - n + 1]) if v == a[0]):
        if b[j:j + n] == a[:n]:
            return 0, j
    for i in (i for i, v in enumerate(a[:len(a) - n + 1]) if v == b[0]):
        if a[i:i + n] == b[:n]:
            return i, 0
    return None


def _state(http: str, ns: str | None = None) -> dict:
    url = http + "state.json" + (f"?ns={ns}" if ns else "")
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.load(r)


def test_foxglove_stream_equals_what_an_rclpy_subscriber_receives(ros_env):
    """serverInfo, advertise (ROS 2 schemas), subscribe, messageData at 50 Hz == the DDS samples."""
    with RosProbe("view_test_probe") as probe, start_view() as view:
        urls = view_urls(view)
        bit = probe.collect("dmm/bit_speed")
        with FoxgloveClient(urls["ws"]) as fg:
            fg.wait_for(lambda: fg.server_info is not None, 30, "serverInfo")
            info = fg.server_info
            assert fg.ws.subprotocol == SUBPROTOCOL
            assert info["capabilities"] == [] and info["supportedEncodings"] == ["cdr"]  # read-only: no publishing
            fg.subscribe("/dmm/bit_speed")
            with start_plant({"mode": "realtime", "wob_kn": 191.0}), start_controller({"wob_kn": 191.0}, lockstep=False):
                # the overlap of both streams (either may have joined the DDS stream first): the probe's
                # first 100 samples, and the same run in what the Foxglove client got
                fgvals = lambda: [_f64(p) for _, p in fg.messages.get("/dmm/bit_speed", [])]  # noqa: E731
                try:
                    probe.spin_until(lambda: _overlap(bit.data, fgvals(), 100) is not None,
                                     20, "100 DMM samples at the probe, the same 100 in order over Foxglove")
                except AssertionError as err:
                    got_all, ref_all = fgvals(), set(bit.data[:100])
                    raise AssertionError(f"{err}; publishers of dmm/bit_speed on this domain: "
                                         f"{probe.node.count_publishers('dmm/bit_speed')} (1 expected); of the probe's "
                                         f"first 100, {sum(v in ref_all for v in got_all)} reached the client, "
                                         f"which got {len(got_all)}; the probe got {len(bit.data)}") from None
                i, j = _overlap(bit.data, fgvals(), 100)
                ref = bit.data[i:i + 100]
                got = [(t, _f64(p)) for t, p in fg.messages["/dmm/bit_speed"][j:j + 100]]
                fg.wait_for(lambda: {"/diagnostics", "/top_drive/speed", "/top_drive/torque_cmd"} <= set(fg.channels),
                            30, "diagnostics and top-drive channels")
                chans = dict(fg.channels)
                # the applied torque comes from the plant's monitor, the command from its own topic (read on demand)
                fg.subscribe("/top_drive/torque", "/top_drive/torque_cmd")
                fg.wait_for(lambda: len(fg.messages.get("/top_drive/torque", [])) > 10
                            and len(fg.messages.get("/top_drive/torque_cmd", [])) > 10, 60,
                            "messages on /top_drive/torque and /top_drive/torque_cmd")
        # the view node publishes nothing and has no publisher at all
        names = {n for n, _ in probe.node.get_node_names_and_namespaces()}
        assert {"view", "view_reader"} <= names
        assert probe.node.get_publisher_names_and_types_by_node("view", "/") == []
        assert probe.node.get_publisher_names_and_types_by_node("view_reader", "/") == []
    assert [v for _, v in got] == ref  # bit-identical values, none missing, same order
    dt = sorted(b[0] - a[0] for a, b in zip(got, got[1:]))
    assert 0.015 < dt[len(dt) // 2] * 1e-9 < 0.025, dt[len(dt) // 2]  # 50 Hz: median log-time step 20 ms
    ch = chans["/dmm/bit_speed"]
    assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == ("cdr", "std_msgs/msg/Float64", "ros2msg")
    assert ch["schema"].strip() == "float64 data"
    d = chans["/diagnostics"]
    assert d["schemaName"] == "diagnostic_msgs/msg/DiagnosticArray" and "MSG: diagnostic_msgs/DiagnosticStatus" in d["schema"]


def test_old_subprotocol_name_alone_is_refused(ros_env):
    """The SDK speaks the protocol under foxglove.sdk.v1; a client offering only the old name is refused."""
    from websockets.exceptions import InvalidStatus

    with start_view("--no-dashboard") as view:
        urls = view_urls(view)
        with pytest.raises(InvalidStatus):
            FoxgloveClient(urls["ws"], subprotocols=("foxglove.websocket.v1",))
        with FoxgloveClient(urls["ws"], subprotocols=("foxglove.websocket.v1", SUBPROTOCOL)) as fg:
            fg.wait_for(lambda: fg.server_info is not None, 30, "serverInfo")
        assert view.stop(signal.SIGINT) == 0, view.output()


def _until(cond, timeout: float, what: str) -> None:
    """Poll ``cond`` (an HTTP read of the view's state) until true; AssertionError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.05)


def test_dashboard_state_namespaced_twin_and_waiting(ros_env):
    """A twin under /rig1 in lock-step: live with sim time, severity and controller; waiting when it stops."""
    with start_view("--no-foxglove", "--namespace", "/rig1", "--stale-s", "1.0") as view:
        http = view_urls(view)["http"]
        assert _state(http)["status"] == "waiting"
        with start_controller({"strategy": "softspeed"}, namespace="/rig1"), start_plant(namespace="/rig1") as plant:
            # (until the plant's twin/monitor reaches the view, its single topics and /clock feed it:
            # the wait includes the monitor's time base, or a slow monitor match reads as 'clock')
            last: list[dict] = []

            def live_on_sim_time() -> bool:
                s = _state(http)
                last[:] = [s]
                t = s["time"]
                # sim time on the axis: at some moment the rows' last time and the plant's own sim time
                # (its /diagnostics, every 1 s of sim time) agree within a few s; the two topics arrive
                # apart (CI read 5.7 s of sim between them at 13x real time, 0.44 s of wall)
                return (s["status"] == "live" and len(s["rows"]) > 50 and s["latest"].get("severity") is not None
                        and bool(s["controller"].get("strategy")) and t.get("base") == "monitor"
                        and t.get("sim_time_s") is not None and t["sim_time_s"] >= 5.0
                        and abs(s["rows"][-1][1] - t["sim_time_s"]) < 3.0)

            _until(live_on_sim_time, 60, "the dashboard state to go live on the plant's twin/monitor with severity, "
                                         "the controller and its sim time, the rows' time axis within 3 s of it")
            s = last[0]  # the state that met it
            assert plant.stop(signal.SIGINT) == 0, plant.output()
        assert s["ns"] == "/rig1" and s["namespaces"] == ["/rig1"]
        assert s["controller"]["strategy"] == "softspeed" and float(s["controller"]["set_speed_rpm"]) == 120.0
        assert s["time"]["base"] == "monitor"  # the time axis is the plant's sim time, from its twin/monitor
        ts = [r[1] for r in s["rows"]]
        assert ts == sorted(ts) and ts[-1] > ts[0]
        assert s["units"]["tob"] == "kN m" and s["units"]["wob"] == "kN"
        assert s["rows"][-1][5] == 245000.0  # WOB [N]
        _until(lambda: _state(http)["status"] == "waiting", 30, "'waiting' after the twin stopped")
        # (recovery on a restart: test_view_browser.py, and the epochs in test_view.py)
        assert view.stop(signal.SIGINT) == 0, view.output()


def test_up_view_starts_and_stops_the_view_beside_the_twin(tmp_path, ros_env):
    import subprocess

    from drill_twin.cli.up import closed_loop

    log = tmp_path / "up.log"
    with open(log, "w") as out:
        r = closed_loop("stiff", "lockstep", 2.0, env=ros_env, stdout=out, stderr=subprocess.STDOUT,
                        view_args=["--foxglove-port", "0", "--http-port", "0"])
    text = log.read_text()
    assert r.exit_code == 0 and r.returncodes.get("view") == 0, (r, text[-3000:])
    assert "view: dashboard http://127.0.0.1:" in text and "view: read-only" in text


def test_play_view_streams_the_bag_values(tmp_path, ros_env):
    """`play BAG --view`: the view is up before playback, and Foxglove gets the bag's own values."""
    import subprocess

    import numpy as np

    from drill_twin.io.bagwrite import write_float_bag

    from rosutil import PY

    t = np.arange(100, dtype=np.int64) * 20_000_000 + 1_000_000_000
    ref = [float(v) for v in np.sin(np.arange(100) * 0.1) * 10.0 + 12.0]
    bag = write_float_bag(tmp_path / "bag", {"/dmm/bit_speed": (t, np.array(ref))})
    code = ("import sys; from drill_twin.cli import build_parser; a = build_parser().parse_args(sys.argv[1:]); "
            "a.view_args = ['--foxglove-port', '0', '--http-port', '0']; sys.exit(a.func(a))")
    play = subprocess.Popen([PY, "-c", code, "play", str(bag), "--loop", "--wait-s", "5"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines: list[str] = []
    try:
        assert play.stdout is not None
        for line in play.stdout:  # the view's lines, relayed before playback starts
            lines.append(line)
            if line.startswith("view: read-only"):
                break
        ws = next((ln.split()[3] for ln in lines if ln.startswith("view: Foxglove WebSocket")), None)
        assert ws is not None, "".join(lines)
        with FoxgloveClient(ws) as fg:
            fg.subscribe("/dmm/bit_speed")
            try:
                fg.wait_for(lambda: len(fg.messages.get("/dmm/bit_speed", [])) >= 30, 60, "the recording over Foxglove")
            except AssertionError:
                http = next((ln.split()[2] for ln in lines if ln.startswith("view: dashboard")), "")
                play.send_signal(signal.SIGINT)
                raise AssertionError(f"{fg.channels} {_state(http) if http else ''} {play.communicate(timeout=30)[0]}")
            got = [_f64(p) for _, p in fg.messages["/dmm/bit_speed"][:30]]
        play.send_signal(signal.SIGINT)
        rest, _ = play.communicate(timeout=60)
    finally:
        if play.poll() is None:
            play.kill()
    assert play.returncode == 0, "".join(lines) + rest
    i = ref.index(got[0])
    assert got == (ref + ref)[i:i + 30]  # the bag's values, in order (looping)


def test_plant_monitor_has_every_step_and_the_view_reads_only_it(ros_env):
    """twin/monitor: one row per control step (sim time, top speed, every DMM sample) equal to the
    single topics; a view watching a monitored plant holds no reader of dmm/*, top_drive/speed or /clock."""
    import math

    from std_msgs.msg import Float64MultiArray

    from drill_twin import topics

    with RosProbe("monitor_probe") as probe, start_view("--no-foxglove") as view:
        http = view_urls(view)["http"]
        mon = probe.collect(topics.MONITOR, Float64MultiArray)
        bit = probe.collect(topics.BIT_SPEED)
        top = probe.collect(topics.TOP_SPEED)
        # both readers of the monitor awaited: a 3 s lock-step run can end before the plant has even discovered
        # a reader it was not told to wait for (seen once, the view left without the run's samples)
        with start_controller(), start_plant({"duration_s": 3.0, "await_subscriber": "monitor_probe,view_reader"}) \
                as plant:
            probe.spin_until(lambda: not plant.alive(), 120, "the bounded run to end", procs=[plant])
            assert plant.proc.returncode == 0, plant.output()
            # it found both (the view keeps its dmm/bit_speed reader until the monitor's first batch), not a
            # start-up timeout with a view that had dropped it on seeing the monitor
            assert "controller matched after" in plant.output(), plant.output()
            probe.spin_until(lambda: len(bit.msgs) == 151 and sum(len(m.data) for m in mon.msgs) == 301 * 7,
                             30, "151 DMM samples and 301 monitor rows at the probe")
        _until(lambda: _state(http).get("samples") == 151, 30, "the view to have all 151 DMM samples from the monitor")
        s = _state(http)
        # this run's messages (the probe keeps collecting below)
        mons, bits, tops = list(mon.msgs), [m.data for m in bit.msgs], [m.data for m in top.msgs]

        def view_subs() -> set[str]:
            return {n for n, _ in probe.node.get_subscriber_names_and_types_by_node("view_reader", "/")}

        def direct(subs: set[str]) -> bool:
            return topics.CLOCK in subs or any(x in n for n in subs for x in ("dmm/", "top_drive/"))
        # a monitored twin running: the view drops its single-topic readers (found within its discovery period)
        with start_controller(), start_plant() as plant:
            probe.spin_until(lambda: "/" + topics.MONITOR in (subs := view_subs()) and not direct(subs), 60,
                             "the view to read the running plant from its monitor alone", procs=[plant, view])
            assert plant.stop(signal.SIGINT) == 0, plant.output()
        # the monitor gone: the single topics are read again (a bag played next would be seen from its start),
        # the control-rate ones once the twin has been without a monitor for a second
        every = {"/dmm/bit_speed", "/dmm/tob", "/dmm/wob", "/top_drive/speed", topics.CLOCK, topics.DIAGNOSTICS,
                 "/" + topics.MONITOR}
        probe.spin_until(lambda: every <= view_subs(), 60, "the view to subscribe the single topics again")
        subs = view_subs()
    rows = [tuple(m.data[i:i + 7]) for m in mons for i in range(0, len(m.data), 7)]
    assert all(m.layout.dim[1].label == ",".join(topics.MONITOR_COLUMNS) for m in mons)
    t = [r[0] for r in rows]
    assert t == pytest.approx([k * 0.01 for k in range(301)], abs=1e-9)  # every step, in order, from step 0
    assert [r[2] for r in rows[:-1]] == tops  # top speed of each step, bit for bit
    dmm = [r for k, r in enumerate(rows) if k % 2 == 0]
    assert all(not math.isnan(r[4]) for r in dmm) and all(math.isnan(r[4]) for r in rows[1::2])
    assert [r[4] for r in dmm] == bits  # every DMM sample, bit for bit
    assert s["time"]["base"] == "monitor" and s["samples"] == 151, s.get("samples")
    assert every <= subs, subs


def test_foxglove_hands_back_to_the_topics_after_a_monitored_twin(tmp_path, ros_env):
    """A monitored plant runs, then a bag is played in the same namespace: Foxglove gets the plant's DMM
    samples (from its monitor), then the bag's own values (from the topic again)."""
    import subprocess

    import numpy as np

    from drill_twin.io.bagwrite import write_float_bag

    from rosutil import PY

    t = np.arange(100, dtype=np.int64) * 20_000_000 + 1_000_000_000
    ref = [float(v) for v in np.cos(np.arange(100) * 0.1) * 3.0 + 50.0]  # values no plant run makes
    bag = write_float_bag(tmp_path / "bag", {"/dmm/bit_speed": (t, np.array(ref))})
    with start_view("--no-dashboard") as view, FoxgloveClient(view_urls(view)["ws"]) as fg:
        fg.subscribe("/dmm/bit_speed")
        fg.wait_for(lambda: "/dmm/bit_speed" in fg.channels, 30, "the /dmm/bit_speed channel")
        # (the plant waits until the view's readers are matched: a 0.1 s run could end before discovery)
        with start_controller(), start_plant({"duration_s": 1.0, "await_subscriber": "view_reader"}) as plant:
            _until(lambda: not plant.alive(), 120, "the bounded plant run to end")
            assert plant.proc.returncode == 0, plant.output()
            assert "controller matched after" in plant.output(), plant.output()  # the view's reader found
        fg.wait_for(lambda: len(fg.messages.get("/dmm/bit_speed", [])) >= 51, 60, "the plant's 51 DMM samples")
        n_plant = len(fg.messages["/dmm/bit_speed"])
        assert n_plant == 51, n_plant  # from the monitor, none twice
        code = "import sys; from drill_twin.cli import build_parser; a = build_parser().parse_args(sys.argv[1:]); sys.exit(a.func(a))"
        play = subprocess.Popen([PY, "-c", code, "play", str(bag), "--loop"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:
            fg.wait_for(lambda: len(fg.messages["/dmm/bit_speed"]) >= n_plant + 30, 60, "the bag over Foxglove")
            got = [_f64(p) for _, p in fg.messages["/dmm/bit_speed"][n_plant:n_plant + 30]]
        finally:
            play.send_signal(signal.SIGINT)
            out, _ = play.communicate(timeout=60)
    assert play.returncode == 0, out
    i = ref.index(got[0])
    assert got == (ref + ref)[i:i + 30]  # the bag's values, in order
