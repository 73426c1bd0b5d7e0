"""``drill-twin view [--host H] [--foxglove-port P] [--http-port P] [--namespace NS]``.

The live view of the running twin: a Foxglove WebSocket server (default
``ws://127.0.0.1:8765``) and a dashboard page (default ``http://127.0.0.1:8080/``),
fed by a read-only ROS node (:mod:`drill_twin.ros.view_node`). Loopback only unless
``--host`` says otherwise. ``drill-twin up --view`` and ``drill-twin play BAG --view``
start it beside the twin / the player. No rclpy here.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
from typing import IO, Any, Mapping, Sequence

from ..ros.args import add_view_args

__all__ = ["register", "run", "view_command", "ViewProcess"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("view", help="live view of the running twin: Foxglove WebSocket + dashboard page",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_view_args(p)
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="ROS arguments for the node")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..ros.view_node import run as view

    return view(args, ["--ros-args", *args.ros_args] if args.ros_args else [])


def view_command(namespace: str | None = None, extra: Sequence[str] = ()) -> list[str]:
    """The command line of a view process (for ``up --view`` / ``play --view``)."""
    cmd = [sys.executable, "-m", "drill_twin.ros.view_node"]
    if namespace:
        cmd += ["--namespace", namespace]
    return cmd + list(extra)


class ViewProcess:
    """A view in its own process and session; ``stop()`` sends SIGINT (then SIGKILL).

    ``ready=True``: its stdout is passed on line by line, and the constructor returns once
    the view says its servers are up (DrillTwinError if it exits first).
    """

    def __init__(self, namespace: str | None = None, extra: Sequence[str] = (), env: Mapping[str, str] | None = None,
                 stdout: IO[Any] | None = None, stderr: IO[Any] | None = None, ready: bool = False,
                 ready_timeout_s: float = 60.0) -> None:
        self.ready = False
        e = dict(os.environ if env is None else env)
        e.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.p = subprocess.Popen(view_command(namespace, extra), env=e, stdout=subprocess.PIPE if ready else stdout,
                                  stderr=stderr, start_new_session=True, text=ready or None)
        if ready:
            import threading

            up = threading.Event()
            sink = stdout if stdout is not None else sys.stdout

            def relay() -> None:
                assert self.p.stdout is not None
                for line in self.p.stdout:
                    sink.write(line)
                    sink.flush()
                    if line.startswith("view: read-only"):
                        self.ready = True
                        up.set()
                up.set()

            threading.Thread(target=relay, daemon=True).start()
            up.wait(ready_timeout_s)
            if not self.ready:
                from ..errors import DrillTwinError

                code = self.stop()
                raise DrillTwinError(f"the view was not ready (exit code {code}; see its error above)")

    def stop(self, timeout_s: float = 5.0) -> int | None:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGINT)
            try:
                self.p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        return self.p.returncode

    def __enter__(self) -> "ViewProcess":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()
