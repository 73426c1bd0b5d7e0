"""What a twin's graph is: which nodes run, with which per-node parameters.

One source for ``drill-twin up`` (:mod:`drill_twin.cli.up`) and the launch file
(``launch/twin_launch.py``), so the two cannot disagree. No ROS import here.

Time: in lock-step the plant *is* the clock (it publishes ``/clock`` and drives its own
clock from its sim time: no ``use_sim_time`` on the plant, which would make it subscribe
to its own ``/clock`` and cost a third of each step); the controller and the recorder run
on sim time (``use_sim_time: true``). In real time nobody uses sim time.
"""

from __future__ import annotations

import signal
from typing import Any

from ..errors import ConfigError
from ..params import STRATEGIES

__all__ = ["MODES", "CONTROLLERS", "PLANT_FINISH_SIGNAL", "twin_node_params", "recorder_params"]

MODES = ("lockstep", "realtime")
CONTROLLERS = STRATEGIES + ("none",)
# the plant ends its run on it as a bounded run ends (its readers acknowledge the last samples);
# `up` sends it on Ctrl-C before anything else (a SIGINT shuts the plant's DDS down at once)
PLANT_FINISH_SIGNAL = signal.SIGUSR1


def _check(mode: str, controller: str) -> None:
    if mode not in MODES:
        raise ConfigError(f"unknown mode '{mode}': choose one of {', '.join(MODES)}")
    if controller not in CONTROLLERS:
        raise ConfigError(f"unknown controller '{controller}': choose one of {', '.join(CONTROLLERS)}")


def twin_node_params(mode: str, controller: str) -> dict[str, dict[str, Any]]:
    """{node name: its own parameters} of the twin's plant and (unless ``controller='none'``) controller.

    These come on top of the shared params file. ``strategy`` goes to the plant too: it is
    its internal fallback loop's.
    """
    _check(mode, controller)
    strategy = {} if controller == "none" else {"strategy": controller}
    nodes: dict[str, dict[str, Any]] = {"plant_node": {**strategy, "mode": mode}}
    if controller != "none":
        nodes["controller_node"] = {**strategy, "use_sim_time": mode == "lockstep"}
    return nodes


def recorder_params(mode: str) -> dict[str, Any]:
    """The recorder's parameters in a twin of this ``mode`` (stamps on sim time in lock-step)."""
    _check(mode, "none")
    return {"use_sim_time": mode == "lockstep"}
