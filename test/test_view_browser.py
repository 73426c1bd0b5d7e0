"""The dashboard page in a real browser (Debian's chromium, headless): it renders, its charts
receive points over time, it shows "waiting" when the twin stops and recovers when it restarts.

Chromium missing is a failure, not a skip (``make browser`` installs it). Screenshots go
to a temporary folder, or to ``$DRILL_TWIN_SCREENSHOT_DIR`` when set (to look at them).
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from rosutil import start_controller, start_plant
from viewutil import Browser, chromium_path, start_view, view_urls

pytestmark = pytest.mark.ros

_TOTAL = "Number(document.getElementById('probe').dataset.speedTotal)"
_STATUS = "document.getElementById('probe').dataset.status"


def _png_ok(p: Path) -> None:
    b = p.read_bytes()
    assert b[:8] == b"\x89PNG\r\n\x1a\n" and len(b) > 10_000, (p, len(b))


def test_chromium_is_installed():
    """Fails loudly (never skips) where the set-up could not install chromium."""
    assert Path(chromium_path()).is_file()


def test_dashboard_in_chromium_live_waiting_recovery(tmp_path, ros_env):
    shots = Path(os.environ.get("DRILL_TWIN_SCREENSHOT_DIR") or tmp_path)
    shots.mkdir(parents=True, exist_ok=True)
    with start_view("--no-foxglove", "--stale-s", "1.5") as view:
        url = view_urls(view)["http"]
        with Browser(url, 1400, 900) as br:
            # nothing publishes yet: the page renders and says it waits
            br.wait_for(f"{_STATUS} === 'waiting' && !document.getElementById('waiting').hidden", 60,
                        "'waiting for the twin' before any twin runs")
            assert br.evaluate("document.querySelector('.overlay .big').textContent") == "Waiting for the twin"
            assert br.evaluate("document.querySelectorAll('canvas').length") == 4
            _png_ok(br.screenshot(shots / "dashboard_waiting.png"))
            with start_plant(), start_controller():  # lock-step: fast, so the charts fill quickly
                br.wait_for(f"{_STATUS} === 'live' && {_TOTAL} > 50", 60, "the speed chart to receive points")
                n1 = br.evaluate(_TOTAL)
                _png_ok(br.screenshot(shots / "dashboard_live_1.png"))
                br.wait_for(f"{_TOTAL} > {n1} + 50 && Number(document.getElementById('probe').dataset.sevTotal) > 5", 60,
                            "more points over time, and severity points")
                _png_ok(br.screenshot(shots / "dashboard_live_2.png"))
                updates = br.evaluate("window.dashboardUpdates")
                assert updates > 10
                assert br.evaluate("document.getElementById('v-bit').textContent") not in ("", "—")
                # no estimator on the graph: no estimate series, no band, no estimate readout
                assert br.evaluate("[document.getElementById('probe').dataset.speedSeries, "
                                   "document.getElementById('probe').dataset.estBands, "
                                   "document.getElementById('u-est-sev').hidden]") == ["2", "0", True]
                # the strategy comes with the controller's /diagnostics (1 Hz of sim time): wait for it
                br.wait_for("document.getElementById('v-ctrl').textContent === 'stiff'", 60,
                            "the controller's strategy from its /diagnostics")
                assert br.evaluate("document.getElementById('u-tob').textContent") == "kN m"
                br.wait_for("document.getElementById('base').textContent === 'sim time'", 60, "sim time from /clock")
                epoch = br.evaluate("document.getElementById('probe').dataset.epoch")
            # the twin stopped: the page says so
            br.wait_for(f"{_STATUS} === 'waiting' && !document.getElementById('waiting').hidden", 30,
                        "'waiting' after the twin stopped")
            _png_ok(br.screenshot(shots / "dashboard_stopped.png"))
            # and recovers, with fresh charts, when it starts again
            with start_plant(), start_controller():  # lock-step: fast, so the charts fill quickly
                br.wait_for(f"{_STATUS} === 'live' && document.getElementById('probe').dataset.epoch !== '{epoch}' && "
                            "Number(document.getElementById('probe').dataset.speedPoints) > 10", 60,
                            "the page to recover when the twin restarts")
        assert view.stop(signal.SIGINT) == 0, view.output()


def test_dashboard_draws_the_estimate_band_over_the_dmm(tmp_path):
    """The page on a view fed an estimate beside the DMM: the estimate's line and its band (mean +- 2 std)
    on the speed chart, its severity beside the DMM's; fed the estimate alone (a rig), the same, live."""
    import math
    import time

    from drill_twin.view.dashboard import DashboardServer
    from drill_twin.view.state import TwinView

    shots = Path(os.environ.get("DRILL_TWIN_SCREENSHOT_DIR") or tmp_path)
    shots.mkdir(parents=True, exist_ok=True)
    for ns, dmm in (("/sim", True), ("/rig", False)):
        view = TwinView(stale_s=30.0)
        now = time.monotonic()
        for k in range(500):  # 10 s of sim time at 50 Hz
            w = 12.0 + 6.0 * math.sin(k * 0.05)
            if dmm:
                view.on_monitor(ns, [(k * 0.02, w, 12.5, 8e3, 2.4e5, 1000.0 + k * 1e-3)], now)
            for rel, v in (("bit_speed", w + 0.3), ("bit_speed_std", 0.8), ("tob", 8e3), ("severity", 0.9)):
                view.on_float(f"{ns}/estimate/{rel}", v, now, 1000.0 + k * 1e-3 + 1e-4)
        view.tick(now + 0.2)
        srv = DashboardServer(view, "127.0.0.1", 0).start()
        try:
            with Browser(srv.url, 1400, 900) as br:
                probe = "document.getElementById('probe').dataset"
                br.wait_for(f"{probe}.status === 'live' && Number({probe}.estTotal) === 500 && "
                            f"Number({probe}.estBands) >= 1", 60, f"the estimate and its band drawn ({ns})")
                assert br.evaluate(f"{probe}.speedSeries") == "3"
                assert not br.evaluate("document.getElementById('k-est').hidden")
                # beside the DMM's readouts, shown whole (not cut off by the tile)
                assert br.evaluate("document.getElementById('t-sev').querySelector('.unit').textContent") == \
                    "SSS · estimate 0.90"
                assert br.evaluate("document.getElementById('u-est-bit').textContent") == " · est %.1f ± %.1f" % (
                    (12.0 + 6.0 * math.sin(499 * 0.05) + 0.3) * 60 / (2 * math.pi), 1.6 * 60 / (2 * math.pi))
                assert br.evaluate("[...document.querySelectorAll('.tile .unit')].every((u) => !u.querySelector('.est') "
                                   "|| (u.scrollWidth <= u.clientWidth && u.querySelector('.est').offsetParent))")
                assert (br.evaluate("document.getElementById('v-bit').textContent") != "—") == dmm  # DMM: its own readout
                _png_ok(br.screenshot(shots / f"dashboard_estimate{ns.replace('/', '_')}.png"))
        finally:
            srv.stop()
