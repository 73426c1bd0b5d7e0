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
