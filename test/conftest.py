"""Suite-wide settings: DDS on loopback only, a private ROS domain, a writable log dir.

These machines may send traffic to loopback only, and DDS discovery multicasts on every
interface by default. The suite therefore sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
(ROS_LOCALHOST_ONLY is ignored by Kilted) and refuses to run if it is set to anything
else. Every test run gets its own ROS_DOMAIN_ID so parallel runs don't see each other.
The test process's own participants (the probes) get the nodes' transport defaults too.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import pytest

from drill_twin.ros.transport import use_twin_profile

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "test"))

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
if os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] != "LOCALHOST":
    raise pytest.UsageError(
        "ROS_AUTOMATIC_DISCOVERY_RANGE must be LOCALHOST for this suite (DDS must stay on loopback); "
        f"it is {os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']!r}"
    )
# private domain per run (0..101 are safe for Fast DDS ports; avoid 0, the default)
# (pytest-xdist workers gw0, gw1, ... take consecutive domains from the run's own)
_worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw")
_base = int(os.environ.get("DRILL_TWIN_TEST_DOMAIN_ID", str(1 + os.getppid() % 90 if _worker.isdigit() and
                                                          "PYTEST_XDIST_WORKER" in os.environ else 1 + os.getpid() % 90)))
os.environ["ROS_DOMAIN_ID"] = str(_base + (int(_worker) if _worker.isdigit() else 0))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="drill_twin_roslog_"))
# the twin's DDS transport defaults (drill_twin.ros.transport) for the probes in this process too
use_twin_profile()
os.environ.setdefault("MPLBACKEND", "Agg")

# A suite started in the background by a non-interactive shell (`make test &`) inherits an
# ignored SIGINT, and so would every process it starts: the tests that stop children with
# Ctrl-C need it deliverable, so the suite takes Python's own handler back.
import signal as _signal  # noqa: E402

if _signal.getsignal(_signal.SIGINT) is _signal.SIG_IGN:
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)


def require_loopback_env() -> dict[str, str]:
    """Environment for a process that starts ROS nodes; refuses anything but loopback DDS."""
    env = dict(os.environ)
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        raise RuntimeError("refusing to start ROS nodes without ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")
    return env


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: long-running test (still run by make test)")
    config.addinivalue_line("markers", "ros: starts real ROS 2 nodes over DDS on loopback (the same as dds)")
    for name, text in _KINDS.items():
        config.addinivalue_line("markers", f"{name}: {text}")


# Tests of real node processes over real DDS (marked ``ros``). No reruns: a test that passes
# on a rerun hides a race. They wait on conditions (matched endpoints, acknowledged samples,
# a process gone), never on a guessed sleep or deadline, and pass on a machine loaded by
# other work (docs/ros.md, "Tests").
_DDS_MODULES = {"test_ros_health", "test_ros_lockstep", "test_ros_params", "test_ros_realtime",
                "test_record", "test_play", "test_calibration_recovery"}


# Every test has one kind (docs/testing.md): `make test-fast` runs `unit` and `numerics` that are
# not `slow`; `make test` runs them all. A module's kind is set here or by its own pytestmark.
_KINDS = {
    "unit": "pure Python: config, I/O, CLIs, the view's state (no DDS, no long kernels)",
    "numerics": "the compiled kernels against oracles and laws (also run under NUMBA_CPU_NAME=generic/haswell)",
    "dds": "real ROS 2 nodes in real processes over DDS on loopback",
    "browser": "headless Chromium against the dashboard",
    "packaging": "colcon, the ament index, console scripts, launch files",
}
_MODULE_KIND = {
    "test_view_browser": "browser",
    "test_packaging": "packaging",
    "test_step": "numerics", "test_normals": "numerics", "test_simd": "numerics", "test_kernel_cache": "numerics",
    "test_kernel_speedups": "numerics", "test_core_dynamics": "numerics", "test_core_paper": "numerics",
    "test_core_string": "numerics", "test_maps_faithfulness": "numerics", "test_calibration_core": "numerics",
    "test_calibration_ou": "numerics", "test_plugin": "numerics",
}


def _kind(item: pytest.Item) -> str:
    own = [m.name for m in item.iter_markers() if m.name in _KINDS]
    if own:
        return own[0]
    module = getattr(item, "module", None)
    name = module.__name__ if module is not None else ""
    if name in _DDS_MODULES or "ros_env" in getattr(item, "fixturenames", ()) or item.get_closest_marker("ros"):
        return "dds"
    return _MODULE_KIND.get(name, "unit")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        kind = _kind(item)
        item.add_marker(getattr(pytest.mark, kind))
        if kind == "dds":
            item.add_marker(pytest.mark.ros)


@pytest.fixture
def ros_env() -> dict[str, str]:
    return require_loopback_env()


@pytest.fixture
def private_domain(monkeypatch: pytest.MonkeyPatch) -> str:
    """A ROS domain of this test's own (for the probe and every child it starts).

    For tests that SIGKILL a node: a killed process's readers stay matched on the graph
    until their DDS lease expires (tens of seconds), and a writer that ends a run waits for
    its readers' acknowledgements. Kept in a domain of its own, they cannot slow later tests.
    """
    base = int(os.environ["ROS_DOMAIN_ID"])
    domain = str(102 + (base + 7 * _private_count()) % 100)
    monkeypatch.setenv("ROS_DOMAIN_ID", domain)
    return domain


@pytest.fixture
def second_domain_env() -> dict[str, str]:
    """The loopback environment with a ROS domain of this test's own, beside ``ros_env``'s (which it
    leaves as it is): for a second twin run at the same time as one in ``ros_env``. Two lock-step twins
    in one domain would each see the other's /clock (the plant refuses to start then)."""
    env = require_loopback_env()
    env["ROS_DOMAIN_ID"] = str(102 + (int(os.environ["ROS_DOMAIN_ID"]) + 7 * _private_count()) % 100)
    return env


_PRIVATE = [0]


def _private_count() -> int:
    _PRIVATE[0] += 1
    return _PRIVATE[0]


@pytest.fixture(autouse=True)
def _sigint_not_left_ignored():
    """A test (or code it runs in-process, such as a node's main) must not leave SIGINT ignored:
    every process started later would inherit SIG_IGN and never see a Ctrl-C."""
    import signal

    before = signal.getsignal(signal.SIGINT)
    yield
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN and before is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, before)
        pytest.fail("SIGINT was left ignored (SIG_IGN) by this test or the code it ran in-process")
