"""``drill-twin up``: plant and controller as separate processes over DDS, started and stopped together.

Usable from Python too: :func:`run_closed_loop` (prints, returns an exit code) and
:func:`closed_loop` (returns a :class:`ClosedLoopResult` with the plant's final report).

Order: the recorder (``--record DIR``) first, waited on until its subscriptions are on
the graph; then the controller and the plant (the plant handshakes with the controller
before its first step). At the end of ``--duration`` (sim time in lock-step; the plant
exits by itself) or on Ctrl-C / SIGTERM: plant, then controller, then the recorder
last, each with SIGINT, so the bag closes after the last sample.

Children run in their own sessions: a terminal Ctrl-C reaches only ``up``, which then
stops them in that order. They also die with ``up``: each is started with
``prctl(PR_SET_PDEATHSIG, SIGTERM)``, so a ``kill -9`` of ``up`` (or its crash) sends
every child SIGTERM, which each node handles as a clean stop (the recorder closes its bag):
no orphan is left to corrupt the next twin.

The nodes' own parameters (``mode``, ``use_sim_time``...) come from
:func:`drill_twin.runtime.graph.twin_node_params`, as in ``launch/twin_launch.py``.
``up`` exits non-zero, printing ``FAULT: ...``, when the plant faults (a blow-up, or
speeds beyond the physical bound) or reports more than one publisher on
``top_drive/torque_cmd`` (a second controller: ``up`` stops the twin at once). When ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is unset, ``up`` sets
it to ``LOCALHOST`` for its children (a local twin's sane default, as the Makefile's);
a value you set is passed on unchanged.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Mapping, Sequence

from ..config import config_dir, load_params, twin_config
from ..errors import ConfigError, DrillTwinError
from ..params import NODE_ONLY_PARAMS, PARAMS_BY_NAME
from ..runtime.graph import CONTROLLERS, MODES, PLANT_FINISH_SIGNAL, recorder_params, twin_node_params
from ..topics import CONTROLLER_TOPICS, PLANT_TOPICS, TOP_SPEED

RECORDED = PLANT_TOPICS + CONTROLLER_TOPICS  # the recorder's default topics that up waits on
# the estimator's prior is snapshots of a running twin: it joins a run started from rest after the spin-up
ESTIMATOR_JOIN_S = 20.0
# how long the plant waits for a controller (and its first reply) before it starts on its fallback [s]
STARTUP_TIMEOUT_S = 60.0

__all__ = ["register", "run", "run_closed_loop", "closed_loop", "ClosedLoopResult", "CONTROLLERS", "MODES",
           "ros_value"]

_NODE_ONLY = NODE_ONLY_PARAMS


@dataclass
class ClosedLoopResult:
    """Exit code of the run, the plant's final report (None if it wrote none), children's exit codes."""

    exit_code: int
    report: dict[str, Any] | None
    returncodes: dict[str, int | None] = field(default_factory=dict)
    conflict: str | None = None  # "more than one publisher on top_drive/torque_cmd ..." when seen


def ros_value(v: Any) -> str:
    """A Python value as a ``-p name:=value`` literal (floats keep their decimal point)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    s = str(v)
    return s if s else "''"


def _typed_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in overrides.items():
        spec = PARAMS_BY_NAME.get(k)
        if spec is not None and spec.type is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)  # `-p wob_kn:=200` means 200.0: the node's parameter is a double
        out[k] = v
    return out


def _namespace(ns: str | None) -> str:
    if not ns:
        return ""
    ns = "/" + ns.strip("/")
    return "" if ns == "/" else ns


def _check_config(params_file: str | None, overrides: Mapping[str, Any], controller: str) -> None:
    params = load_params(params_file or config_dir() / "twin.yaml")
    params.update({k: v for k, v in overrides.items() if k not in _NODE_ONLY})
    if controller != "none":
        params["strategy"] = controller
    cfg = twin_config(params)  # ConfigError -> one error line, before any process starts
    ratio = cfg.dmm_rate_hz and (1.0 / cfg.dmm_rate_hz) / cfg.controller.control_period_s
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise ConfigError(f"dmm_rate_hz = {cfg.dmm_rate_hz:g} Hz must divide the control rate "
                          f"{1.0 / cfg.controller.control_period_s:g} Hz (one DMM sample every whole number of periods)")


def _params_file_arg(params_file: str | None, tmp: Path) -> list[str]:
    """``--params-file`` for the nodes; a plain (non-ROS) YAML mapping is wrapped in ``/**``."""
    if not params_file:
        return []
    import yaml

    from ..config import ros_params_document

    p = Path(params_file)
    if not p.is_file():
        raise ConfigError(f"params file not found: {p}")
    # plain files wrapped in /**, integer-valued floats (wob_kn: 245) made floats as --config takes them
    wrapped = tmp / "params.yaml"
    wrapped.write_text(yaml.safe_dump(ros_params_document(p), sort_keys=False))
    return ["--params-file", str(wrapped)]


def _p_args(values: Mapping[str, Any]) -> list[str]:
    return [a for k, v in values.items() for a in ("-p", f"{k}:={ros_value(v)}")]


def node_ros_args(mode: str, controller: str) -> dict[str, list[str]]:
    """{node: its own ``-p name:=value`` arguments}: :func:`drill_twin.runtime.graph.twin_node_params`,
    the per-node parameters ``launch/twin_launch.py`` sets too."""
    return {name: _p_args(values) for name, values in twin_node_params(mode, controller).items()}


def _die_with_parent() -> Any:
    """A ``preexec_fn``: the child gets SIGTERM when this process dies (Linux ``PR_SET_PDEATHSIG``).

    If this process is already gone when the child runs it (a race with ``kill -9``), the
    child exits at once. The child's SIGINT is reset to its default. Where prctl does not exist
    (not Linux), only the SIGINT reset.
    """
    if not sys.platform.startswith("linux"):
        return lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    prctl = libc.prctl
    parent = os.getpid()

    def preexec() -> None:  # runs in the child between fork and exec: no allocation-heavy work
        # `up` stops its children with SIGINT: an ignored SIGINT (inherited by `up` from a shell
        # that started it in the background) must not be inherited by them
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        if os.getppid() != parent:
            os._exit(1)

    return preexec


class _Proc:
    def __init__(self, name: str, cmd: list[str], env: dict[str, str], stdout: IO[Any] | None,
                 stderr: IO[Any] | None) -> None:
        self.name = name
        self.cmd = cmd
        # own session (a terminal Ctrl-C reaches only up), but dies with up (PR_SET_PDEATHSIG)
        self.p = subprocess.Popen(cmd, env=env, stdout=stdout, stderr=stderr, start_new_session=True,
                                  preexec_fn=_die_with_parent())

    def alive(self) -> bool:
        return self.p.poll() is None

    def stop(self, timeout_s: float, first: tuple[signal.Signals, float] | None = None) -> int | None:
        """``first`` (a signal and its wait [s], if given), then SIGINT, then SIGTERM, then SIGKILL; the
        exit code (negative: killed by a signal)."""
        steps = (first,) if first is not None else ()
        for sig, wait in (*steps, (signal.SIGINT, timeout_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            if self.p.poll() is not None:
                break
            try:
                self.p.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                self.p.wait(wait)
            except subprocess.TimeoutExpired:
                sys.stderr.write(f"warning: {self.name} did not stop on {sig.name}\n")
        return self.p.poll()


def _wait_for_recorder(ns: str, topic_names: Sequence[str], proc: _Proc, env: dict[str, str],
                       timeout_s: float) -> str:
    """Poll the graph until a node named like a recorder subscribes to every plant topic it records.

    (Any one of the topics when it records none of the plant's.) Returns the recorder's
    node name: the plant (before its first step) and the controller (before its first
    reply) wait until they see that node on their own graph and have matched it.
    """
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID") if k in env})
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = Node("drill_twin_up", context=ctx, start_parameter_services=False, enable_rosout=False)
    try:
        fq = [t if t.startswith("/") else f"{ns}/{t}" for t in topic_names]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not proc.alive():
                raise DrillTwinError(f"the recorder exited with code {proc.p.returncode} before it was ready")
            names = [{i.node_name for i in node.get_subscriptions_info_by_topic(t) if "recorder" in i.node_name}
                     for t in fq]
            need = [n for n, t in zip(names, topic_names) if t.lstrip("/") in RECORDED]
            if (all(need) if need else any(names)):
                return sorted(set.union(*names))[0]
            time.sleep(0.05)
        raise DrillTwinError(f"the recorder did not subscribe to {', '.join(fq)} within {timeout_s:g} s")
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _wait_for_estimator(ns: str, proc: _Proc, env: dict[str, str], timeout_s: float) -> None:
    """Poll the graph until estimator_node reads top_drive/speed (it subscribes once its kernels are ready)."""
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID") if k in env})
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = Node("drill_twin_up_estimator", context=ctx, start_parameter_services=False, enable_rosout=False)
    try:
        topic = f"{ns}/top_drive/speed"
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not proc.alive():
                raise DrillTwinError(f"the estimator exited with code {proc.p.returncode} before it was ready")
            if any(i.node_name == "estimator_node" for i in node.get_subscriptions_info_by_topic(topic)):
                return
            time.sleep(0.05)
        raise DrillTwinError(f"the estimator did not subscribe to {topic} within {timeout_s:g} s")
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _drain_estimator(ns: str, proc: _Proc, env: dict[str, str], periods: int | None, quiet_s: float = 10.0,
                     timeout_s: float = 120.0) -> int | None:
    """At the end of a bounded run: wait until estimator_node has taken every surface sample.

    It may still be working through the plant's last samples on a loaded machine. Done when its
    ``/diagnostics`` report (once a second) counts ``periods`` surface samples (the plant's steps:
    one per control period, a period's torque and the speed at its end; state 0 has no torque), so
    every estimate it will make has been published. Without that count (no plant report), or when
    it never gets there (a sample lost on the way), until the estimator has published nothing for
    ``quiet_s``; at most ``timeout_s`` in all. Returns the estimator's last reported count of
    surface samples (None: no report).
    """
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID") if k in env})
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from ..ros.common import DIAGNOSTICS_QOS, DMM_QOS
    from ..topics import DIAGNOSTICS, ESTIMATE_BIT_SPEED

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = Node("drill_twin_up_drain", context=ctx, start_parameter_services=False, enable_rosout=False)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    last = [time.monotonic()]
    taken = [-1]  # the estimator's last reported count of surface samples (periods)
    hardware_id = f"drill_twin{ns}"  # the estimator of this twin (another namespace's reports on /diagnostics too)

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == "estimator_node: estimator" and st.hardware_id == hardware_id:
                for kv in st.values:
                    if kv.key == "samples" and kv.value.isdigit():
                        taken[0] = int(kv.value)

    sub = node.create_subscription(Float64, f"{ns}/{ESTIMATE_BIT_SPEED}",
                                   lambda m: last.__setitem__(0, time.monotonic()), DMM_QOS)
    node.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diagnostics, DIAGNOSTICS_QOS)
    try:
        deadline = time.monotonic() + timeout_s
        match_by = time.monotonic() + 15.0  # a late joiner's discovery: up to seconds on a loaded machine
        while time.monotonic() < deadline and proc.alive():
            ex.spin_once(timeout_sec=0.05)
            if periods is not None and taken[0] >= periods:
                break
            matched = sub.get_publisher_count() > 0
            if not matched and time.monotonic() > match_by:
                break
            if matched and time.monotonic() - last[0] > quiet_s:
                break
        return taken[0] if taken[0] >= 0 else None
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def closed_loop(controller: str = "stiff", mode: str = "lockstep", duration_s: float | None = None,
                params_file: str | None = None, overrides: Mapping[str, Any] | None = None,
                record_dir: str | None = None, namespace: str | None = None,
                record_topics: Sequence[str] | None = None, env: Mapping[str, str] | None = None,
                stdout: IO[Any] | None = None, stderr: IO[Any] | None = None,
                startup_timeout_s: float | None = None, view_args: Sequence[str] | None = None,
                estimator: bool = False) -> ClosedLoopResult:
    """Start plant (and controller, and recorder) processes, wait for the end, stop them in order.

    ``duration_s`` is sim time (lock-step) or about wall time (real time); None runs until
    Ctrl-C. ``overrides`` are parameter values (``{'wob_kn': 191.0}``) given to both nodes
    after ``params_file``. ``controller='none'`` leaves the slot to an external controller.
    ``stdout``/``stderr`` receive the children's logs (default: inherited).
    ``view_args`` (a list, even empty) also starts the live view (``drill-twin view`` with them) first.
    ``estimator`` also starts ``estimator_node`` (the live twin on the surface topics, the same params),
    waited on until it reads them, before the plant; ``record_dir`` then records its topics too.
    ``startup_timeout_s``: how long the plant waits for a controller and its first reply before it
    starts on its fallback (0: forever); None takes the plant's ``startup_timeout_s`` from
    ``overrides`` or ``params_file`` when given there, else :data:`STARTUP_TIMEOUT_S`.
    """
    if controller not in CONTROLLERS:
        raise ConfigError(f"unknown controller '{controller}': choose one of {', '.join(CONTROLLERS)}")
    if mode not in MODES:
        raise ConfigError(f"unknown mode '{mode}': choose lockstep or realtime")
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"--duration must be a positive number of seconds, got {duration_s}")
    ov = _typed_overrides(dict(overrides or {}))
    _check_config(params_file, ov, controller)
    if startup_timeout_s is None:  # the plant's own parameter, when given (-p, params file), is not overridden
        given = ov.get("startup_timeout_s", load_params(params_file).get("startup_timeout_s") if params_file else None)
        try:
            startup_timeout_s = STARTUP_TIMEOUT_S if given is None else float(given)
        except (TypeError, ValueError):
            raise ConfigError(f"startup_timeout_s must be a number of seconds, got {given!r}") from None
    if not (math.isfinite(startup_timeout_s) and 0 <= startup_timeout_s <= 1e6):
        raise ConfigError(f"startup_timeout_s must be in [0, 1e6] s (0 = forever), got {startup_timeout_s}")
    if record_dir is not None and importlib.util.find_spec("drill_twin.ros.recorder_node") is None:
        raise DrillTwinError("--record needs drill_twin.ros.recorder_node, which this install does not have yet")
    ns = _namespace(namespace)
    child_env = dict(os.environ if env is None else env)
    child_env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    py = sys.executable

    with tempfile.TemporaryDirectory(prefix="drill_twin_up_") as tmpd:
        tmp = Path(tmpd)
        summary = tmp / "plant_summary.json"
        common = _params_file_arg(params_file, tmp)
        for k, v in ov.items():
            common += ["-p", f"{k}:={ros_value(v)}"]
        own = node_ros_args(mode, controller)  # the launch file's too: the plant is the clock in lock-step
        ctrl_args = own.get("controller_node", [])
        remap = ["-r", f"__ns:={ns}"] if ns else []
        plant_args = own["plant_node"] + ["-p", f"summary_path:={summary}",
                                          "-p", f"startup_timeout_s:={float(startup_timeout_s)!r}"]
        if duration_s is not None:
            plant_args += ["-p", f"duration_s:={float(duration_s)!r}"]

        procs: dict[str, _Proc] = {}
        plant_await: list[str] = []  # nodes the plant waits for (and matches) before its first step
        stopping = threading.Event()
        conflict: str | None = None

        def on_term(signum: int, frame: Any) -> None:
            raise KeyboardInterrupt

        old_term = None
        if threading.current_thread() is threading.main_thread():
            old_term = signal.signal(signal.SIGTERM, on_term)
        interrupted = False
        try:
            if view_args is not None:  # the live view first, so that it sees the first samples
                from .view import view_command

                procs["view"] = _Proc("view", view_command(ns or None, view_args), child_env, stdout, stderr)
            if estimator and record_dir is not None and not record_topics:
                from ..topics import CLOCK, DIAGNOSTICS, ESTIMATE_TOPICS

                record_topics = [*RECORDED, CLOCK, DIAGNOSTICS, *ESTIMATE_TOPICS]  # the recorder's own, and these
            if record_dir is not None:
                rcmd = [py, "-m", "drill_twin.ros.recorder_node", "--out", str(record_dir)]
                if record_topics:
                    rcmd += ["--topics", *record_topics]
                rcmd += ["--ros-args"] + _p_args(recorder_params(mode)) + remap
                procs["recorder"] = _Proc("recorder", rcmd, child_env, stdout, stderr)
                rec = _wait_for_recorder(ns, list(record_topics or RECORDED), procs["recorder"], child_env, 120.0)
                # discovery can take seconds here: the plant and the controller wait until they
                # have matched the recorder's readers before the first sample / reply
                if not record_topics or any(t.lstrip("/") == "dmm/bit_speed" for t in record_topics):
                    plant_await.append(rec)
                if not record_topics or any(t.lstrip("/") == "top_drive/torque_cmd" for t in record_topics):
                    ctrl_args += ["-p", f"await_subscriber:={rec}"]
            if estimator:  # before the plant, so that it follows the run from its first sample
                # it joins after the spin-up from rest (a run's first ESTIMATOR_JOIN_S), as on a running rig
                procs["estimator"] = _Proc("estimator", [py, "-m", "drill_twin.ros.estimator_node", "--ros-args",
                                                         *common, "-p", f"join_after_s:={ESTIMATOR_JOIN_S!r}",
                                                         *remap], child_env, stdout, stderr)
                _wait_for_estimator(ns, procs["estimator"], child_env, 120.0)
                # and the plant, a new participant, must have matched its readers before sample 0 (the
                # estimator counts the run's samples from the first it gets)
                plant_await.append(f"estimator_node:{TOP_SPEED}")
            if plant_await:
                plant_args += ["-p", f"await_subscriber:={','.join(plant_await)}"]
            if controller != "none":
                procs["controller"] = _Proc("controller", [py, "-m", "drill_twin.ros.controller_node", "--ros-args",
                                                           *common, *ctrl_args, *remap], child_env, stdout, stderr)
            procs["plant"] = _Proc("plant", [py, "-m", "drill_twin.ros.plant_node", "--ros-args", *common,
                                             *plant_args, *remap], child_env, stdout, stderr)
            warned: set[str] = set()
            seen_mtime = None
            fault_told = False
            while procs["plant"].alive():
                for name, pr in procs.items():
                    if name != "plant" and not pr.alive() and name not in warned:
                        warned.add(name)
                        sys.stderr.write(f"warning: the {name} exited (code {pr.p.returncode}) while the plant runs\n")
                # the plant writes its report on a fault and on a conflict too: act on it now
                mtime = summary.stat().st_mtime_ns if summary.is_file() else None
                if mtime != seen_mtime:
                    seen_mtime = mtime
                    live = _read_report(summary)
                    if live and live.get("conflict"):
                        conflict = live["conflict"]
                        sys.stderr.write(f"FAULT: {conflict}; stopping the twin\n")
                        break
                    if live and live.get("fault") and not fault_told and duration_s is None:
                        fault_told = True  # a bounded run exits by itself; an unbounded one holds until Ctrl-C
                        sys.stderr.write(f"FAULT: {live['fault']}\n")
                time.sleep(0.05)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            stopping.set()
            old_int = signal.signal(signal.SIGINT, signal.SIG_IGN) if threading.current_thread() is threading.main_thread() else None
            rcs: dict[str, int | None] = {}
            if "estimator" in procs and not interrupted and not procs["plant"].alive():
                done = _read_report(summary)  # its last samples, before it is stopped: one per period
                steps = None if done is None or "steps" not in done else int(done["steps"])
                taken = _drain_estimator(ns, procs["estimator"], child_env, steps)
                if steps is not None and taken != steps:
                    sys.stderr.write(f"warning: the estimator counted {'no' if taken is None else taken} surface "
                                     f"samples for the plant's {steps} periods: its estimates are not one per "
                                     f"DMM sample of the run (lost samples, or it fell behind)\n")
            # the plant first finishes its run as a bounded one does (its readers, the recorder among
            # them, acknowledge its last samples: a SIGINT would shut its DDS down at once)
            finish = (PLANT_FINISH_SIGNAL, 10.0)
            for name, wait, first in (("plant", 30.0, finish), ("controller", 30.0, None), ("estimator", 30.0, None),
                                      ("recorder", 60.0, None), ("view", 5.0, None)):
                if name in procs:
                    rcs[name] = procs[name].stop(wait, first=first)
            if old_int is not None:
                signal.signal(signal.SIGINT, old_int)
            if old_term is not None:
                signal.signal(signal.SIGTERM, old_term)
        report = _read_report(summary)

    code = 0
    if any(rc not in (0, None) for rc in rcs.values()):
        code = 1
    if report is not None and report.get("conflict"):
        conflict = conflict or report["conflict"]
    if report is None or report.get("fault") or conflict or external_lost(report):
        code = 1
    elif duration_s is not None and not report.get("complete") and not interrupted:
        code = 1
    return ClosedLoopResult(exit_code=code, report=report, returncodes=rcs, conflict=conflict)


def _read_report(path: Path) -> dict[str, Any] | None:
    """The plant's JSON report, None when absent or unreadable (written atomically, so never half)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def external_lost(r: dict[str, Any]) -> str | None:
    """Why a run's severity is the plant's internal loop's rather than the controller's (None: it is not)."""
    if r.get("controller_matched") is False:
        return "no controller was ever matched: the whole run was on the plant's fallback"
    t = r.get("sim_time_s") or 0.0
    if t > 0 and r.get("fallback_s", 0.0) > 0.5 * t:
        return (f"the run spent {r['fallback_s']:.1f} s of {t:.1f} s on the plant's fallback (the controller was "
                f"silent or lost)")
    return None


def format_report(r: dict[str, Any]) -> str:
    sev = r["severity"]
    if r.get("fault"):  # a faulted run's severity is no result
        head = "severity not reported: the run faulted (see FAULT below)"
    else:
        head = (f"severity {sev:.3f} over the last {r['severity_window_s']:.1f} s "
                f"({'severe stick-slip' if sev > 0.8 else 'no severe stick-slip'}; SSS > 0.8 is severe)")
    lines = [head,
             f"sim time {r['sim_time_s']:.2f} s in {r['wall_s']:.2f} s wall ({r['realtime_factor']:.1f}x real time, "
             f"{r['mode']}), WOB {r['wob_kn']:g} kN, {r['set_speed_rpm']:g} rpm",
             f"watchdog trips {r['watchdog_trips']}, rejected commands {r['rejected_commands']}, "
             f"deadline misses {r['deadline_misses']}"]
    if r["mode"] == "realtime":
        lines.append(f"DMM period jitter p50/p99/max {r['dmm_jitter_p50_ms']:.2f}/{r['dmm_jitter_p99_ms']:.2f}/"
                     f"{r['dmm_jitter_max_ms']:.2f} ms, missed periods {r['dmm_missed_periods']}, late commands "
                     f"{r['late_commands']}, slipped periods {r.get('slipped_periods', 0)}")
    if r.get("bridged_periods") or r.get("handovers"):
        lines.append(f"late or rejected commands: {r.get('bridged_periods', 0)} periods bridged by the fallback, "
                     f"{r.get('handovers', 0)} hand-overs to the internal speed loop "
                     f"({r.get('degraded_s', 0.0):.2f} s on it){'; still handed over' if r.get('degraded') else ''}")
    if r.get("unsolicited_replies"):
        lines.append(f"warning: {r['unsolicited_replies']} unsolicited torque_cmd replies (no sample was waiting for "
                     f"them: a controller that answers more than once per top_drive/speed sample?)")
    if r.get("stability_warning"):
        lines.append(f"warning: internal speed loop: {r['stability_warning']}")
    if external_lost(r):
        lines.append(f"FAULT: {external_lost(r)}; the severity above is the internal loop's, not the controller's")
    if r.get("implausible_commands"):
        lines.append(f"warning: {r['implausible_commands']} torque commands beyond max_torque_cmd_nm = "
                     f"{r.get('max_torque_cmd_nm', 0):g} N m were rejected")
    if r.get("unacked_topics"):
        lines.append(f"warning: readers of {', '.join(r['unacked_topics'])} did not acknowledge the last samples")
    if r.get("conflict"):
        lines.append(f"FAULT: {r['conflict']}")
    if r.get("fault"):
        lines.append(f"FAULT: {r['fault']}")
    return "\n".join(lines)


def run_closed_loop(controller: str = "stiff", mode: str = "lockstep", duration_s: float | None = None,
                    params_file: str | None = None, overrides: Mapping[str, Any] | None = None,
                    record_dir: str | None = None, namespace: str | None = None, **kwargs: Any) -> int:
    """:func:`closed_loop`, then print the plant's report; returns the exit code."""
    res = closed_loop(controller, mode, duration_s, params_file, overrides, record_dir, namespace, **kwargs)
    if res.report is not None:
        print(format_report(res.report), flush=True)
    else:
        sys.stderr.write("error: the plant wrote no final report (see its log above)\n")
    return res.exit_code


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("up", help="run plant and controller nodes over DDS (lock-step or real time)",
                       description="Start plant_node and controller_node as separate processes on the ROS 2 graph "
                                   "and stop them together at the end of --duration or on Ctrl-C.")
    p.add_argument("--controller", choices=CONTROLLERS, default="stiff",
                   help="top-drive controller; 'none' leaves the slot to an external one (default stiff)")
    p.add_argument("--mode", choices=MODES, default="lockstep",
                   help="lockstep: sim time, plant waits for each reply (default); realtime: wall-clock timer")
    p.add_argument("--duration", type=float, default=None,
                   help="run this long [s] (sim time in lock-step), then stop everything; default: until Ctrl-C")
    p.add_argument("--params-file", default=None, help="ROS 2 params file for both nodes (default config/twin.yaml values)")
    p.add_argument("--record", metavar="DIR", default=None, help="record a bag into DIR (recorder_node)")
    p.add_argument("--topics", nargs="+", default=None, help="topics to record (default: the recorder's)")
    p.add_argument("--namespace", default=None, help="run the twin under this namespace, e.g. /rig1")
    p.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                   help="parameter for both nodes, e.g. -p wob_kn:=191.0 (repeatable)")
    p.add_argument("--startup-timeout", type=float, default=None, metavar="S",
                   help="wait this long [s, wall] for a controller and its first reply before the plant starts on "
                        f"its fallback, 0 = forever (the plant's startup_timeout_s; default {STARTUP_TIMEOUT_S:g} "
                        "s, or -p startup_timeout_s:=S)")
    p.add_argument("--rt-priority", type=int, default=None, metavar="N",
                   help="real time: plant and controller on SCHED_FIFO at priority N (1-99; needs root, "
                        "CAP_SYS_NICE or an rtprio limit, else a warning and the normal policy); the nodes' "
                        "rt_priority, or -p rt_priority:=N")
    p.add_argument("--estimator", action="store_true",
                   help="also run estimator_node: the live twin's estimate of the bit from the surface topics "
                        f"(estimate/*, from {ESTIMATOR_JOIN_S:g} s sim time on, after the spin-up; recorded with "
                        "--record)")
    p.add_argument("--view", action="store_true",
                   help="also start the live view (Foxglove ws://127.0.0.1:8765, dashboard http://127.0.0.1:8080/)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .common import check_number, check_ros_name, parse_ros_style

    if args.duration is not None:
        check_number("--duration", args.duration, 0.0, 1e9, "s", lo_open=True)
    if args.startup_timeout is not None:
        check_number("--startup-timeout", args.startup_timeout, 0.0, 1e6, "s")
    if args.namespace is not None:
        check_ros_name("--namespace", args.namespace, "namespace")
    overrides = parse_ros_style(args.params)
    if args.rt_priority is not None:
        check_number("--rt-priority", args.rt_priority, 1, 99, "")
        if args.mode != "realtime":
            raise ConfigError("--rt-priority applies to --mode realtime (lock-step paces nothing on the wall clock); "
                              "add --mode realtime or drop --rt-priority")
        overrides["rt_priority"] = args.rt_priority
    for t in args.topics or ():
        check_ros_name("--topics", t)
    if args.record is not None and os.path.exists(args.record):  # one error line, before any node starts
        raise ConfigError(f"--record {args.record} exists already; choose a new directory (the bag is written there)")

    return run_closed_loop(controller=args.controller, mode=args.mode, duration_s=args.duration,
                           params_file=args.params_file, overrides=overrides,
                           record_dir=args.record, namespace=args.namespace, record_topics=args.topics,
                           view_args=[] if getattr(args, "view", False) else None,
                           startup_timeout_s=args.startup_timeout,
                           estimator=bool(getattr(args, "estimator", False)))
