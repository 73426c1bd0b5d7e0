"""The shipped Foxglove layout opens in Lichtblick too: plain message paths only (Lichtblick's
grammar has no message-path functions such as ``.@mul(...)``), each one topic + ``.data``."""

from __future__ import annotations

import json
import re
from pathlib import Path

from drill_twin.view.layout import layout

ROOT = Path(__file__).resolve().parent.parent
# topic, then field names; an optional [index] or {filter} is all the two apps share
PLAIN = re.compile(r"^(/[A-Za-z_][\w]*)+(\.[A-Za-z_]\w*)+$")


def _paths(lay: dict) -> list[str]:
    return [p["value"] for c in lay["configById"].values() for p in c.get("paths", [])]


def test_shipped_layout_uses_plain_message_paths() -> None:
    shipped = json.loads((ROOT / "config" / "foxglove_layout.json").read_text())
    for lay in (shipped, layout("/rig1")):
        paths = _paths(lay)
        assert len(paths) == 10  # 6 of the plant and the controller, 4 of the estimator
        for p in paths:
            assert "@" not in p and PLAIN.match(p), p
            assert p.endswith(".data")


def test_titles_state_the_units_the_topics_carry() -> None:
    titles = {k: c["foxglovePanelTitle"] for k, c in layout("")["configById"].items()}
    assert "[rad/s]" in titles["Plot!speed"] and "[N m]" in titles["Plot!tob"] and "[N]" in titles["Plot!wob"]
    assert "[N m]" in titles["Plot!top"]
    assert "[rad/s]" in titles["Plot!estimate"]
    assert "[rad/s]" in titles["Plot!estimate_spread"] and "severity [-]" in titles["Plot!estimate_spread"]
