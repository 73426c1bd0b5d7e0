"""The Foxglove layout for the twin, live or from our bags (``config/foxglove_layout.json``).

The file is what the Foxglove app imports with *Layouts > Import from file* (its
``configById`` / ``layout`` export format), and what Lichtblick (the open-source fork) opens
too: the plots read the SI topics' ``.data`` as they are (rad/s, N m, N), because
message-path functions such as ``.@mul(...)`` / ``.@div(...)`` are Foxglove's alone and
Lichtblick's path grammar rejects them (every plot fails there).
The estimator's panels (``estimate/*`` of an ``estimator_node``) stay empty where none runs:
the estimate of the bit speed over the DMM's, and its spread and severity on a plot of
their own (the two apps' plots draw no band: mean +- 2 std is the dashboard's).
The same topic names are in the bags ``drill-twin up --record`` writes, so one layout
serves both. :func:`layout` builds it for any namespace; the shipped file is
``layout('')`` (a test keeps the two equal).
"""

from __future__ import annotations

import json
from typing import Any

from .. import topics

__all__ = ["layout", "layout_json"]

def _plot(title: str, series: list[tuple[str, str]], ymin: float | None = None) -> dict[str, Any]:
    cfg: dict[str, Any] = {
        "foxglovePanelTitle": title,
        "paths": [{"value": v, "label": lab, "enabled": True, "timestampMethod": "receiveTime"} for v, lab in series],
        "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
        "showPlotValuesInLegend": True, "isSynced": True, "xAxisVal": "timestamp", "followingViewWidth": 60,
        "sidebarDimension": 240,
    }
    if ymin is not None:
        cfg["minYValue"] = ymin
    return cfg


def layout(namespace: str = "") -> dict[str, Any]:
    """The layout as a dict, for the twin in ``namespace`` ('' or e.g. '/rig1')."""
    ns = ("/" + namespace.strip("/")) if namespace.strip("/") else ""
    t = lambda rel: f"{ns}/{rel}"  # noqa: E731
    d = ".data"  # plain message paths: Foxglove and Lichtblick alike (no .@mul / .@div)
    config = {
        "Plot!speed": _plot("Speed [rad/s] (x 9.549 = rpm)", [(t(topics.BIT_SPEED) + d, "bit"),
                                                             (t(topics.TOP_SPEED) + d, "top")], 0.0),
        "Plot!tob": _plot("Torque on bit [N m]", [(t(topics.TOB) + d, "TOB")], 0.0),
        "Plot!wob": _plot("Weight on bit [N]", [(t(topics.WOB) + d, "WOB")], 0.0),
        "Plot!top": _plot("Top drive torque [N m]", [(t(topics.TOP_TORQUE) + d, "applied"),
                                                      (t(topics.TORQUE_CMD) + d, "command")]),
        "Plot!estimate": _plot("Bit speed: estimate over DMM [rad/s]", [(t(topics.ESTIMATE_BIT_SPEED) + d, "estimate"),
                                                                        (t(topics.BIT_SPEED) + d, "DMM")], 0.0),
        "Plot!estimate_spread": _plot("Estimate: bit speed std [rad/s], severity [-]",
                                      [(t(topics.ESTIMATE_BIT_SPEED_STD) + d, "std"),
                                       (t(topics.ESTIMATE_SEVERITY) + d, "severity")], 0.0),
        "DiagnosticSummary!diag": {"foxglovePanelTitle": "Health", "topicToRender": topics.DIAGNOSTICS,
                                   "minLevel": 0, "pinnedIds": [], "hardwareIdFilter": f"drill_twin{ns}",
                                   "sortByLevel": True},
        "DiagnosticStatusPanel!plant": {"foxglovePanelTitle": "Plant", "topicToRender": topics.DIAGNOSTICS,
                                        "selectedHardwareId": f"drill_twin{ns}",
                                        "selectedName": "plant_node: plant", "collapsedSections": []},
        "RawMessages!raw": {"foxglovePanelTitle": "Raw: bit speed [rad/s]", "topicPath": t(topics.BIT_SPEED),
                            "diffEnabled": False, "diffMethod": "custom", "diffTopicPath": "", "showFullMessageForDiff": False,
                            "expansion": "all"},
    }
    tree = {
        "direction": "row", "splitPercentage": 68,
        "first": {"direction": "column", "splitPercentage": 34,
                  "first": {"direction": "row", "first": "Plot!speed", "second": "Plot!tob", "splitPercentage": 50},
                  "second": {"direction": "column", "splitPercentage": 50,
                             "first": {"direction": "row", "first": "Plot!wob", "second": "Plot!top",
                                       "splitPercentage": 50},
                             "second": {"direction": "row", "first": "Plot!estimate",
                                        "second": "Plot!estimate_spread", "splitPercentage": 50}}},
        "second": {"direction": "column", "splitPercentage": 45, "first": "DiagnosticSummary!diag",
                   "second": {"direction": "column", "first": "DiagnosticStatusPanel!plant", "second": "RawMessages!raw",
                              "splitPercentage": 65}},
    }
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1.0},
            "layout": tree}


def layout_json(namespace: str = "") -> str:
    """:func:`layout` as the text of the shipped file (2-space indent, trailing newline)."""
    return json.dumps(layout(namespace), indent=2) + "\n"
