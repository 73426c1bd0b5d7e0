"""The compiled kernels' on-disk cache follows every file they inline (drill_twin.core.jit).

numba's own cache checks only the file of the function it compiles; the step inlines the
bit-rock law from bitrock.py, so an edited law once ran the old physics from a warm cache.
Here a copy of the package starts with this tree's warm cache; its Eq. 5 law is doubled and
its simd.py, which every kernel imports, gets a comment: every cache entry is stale, a cold
cache, as after any edit of the core. From that copy a real-time plant node and a controller
node must compile every kernel before the plant's clock starts (none inside the run), and a
fresh process must then run the doubled law (the TOB the step records on the equilibrium
rotation doubles exactly) from what the plant compiled. One cold compile serves both.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import drill_twin
from drill_twin.core import jit, step

# No module pytestmark: test/conftest.py makes this module's tests `numerics`, and the two that start
# nodes are `dds` by their own `ros` marker (every test has exactly one kind).

# The TOB the step records at the start of one period of the plant node's own path (its default
# config, a SteppedTwin's prescribed-speed step, which the plant's warm-up compiles), from the
# equilibrium rotation at the set speed; and how many kernel signatures this process compiled.
PROBE = r"""
import json, sys
import drill_twin
from drill_twin.config import load_twin_config
from drill_twin.core.plant import SteppedTwin
from drill_twin.core.step import PRESCRIBED, REC_COLUMNS, speed_bound
from drill_twin.runtime.warm import kernel_signatures
from numba.core.registry import CPUDispatcher
cfg = load_twin_config()  # the plant node's defaults
twin = SteppedTwin(cfg, cfg.controller.control_period_s)
x = twin.dynamics.equilibrium_state(cfg.omega_set, cfg.wob_n, cfg.controller.ki)
_, rec = twin.dynamics._advance_one(x, cfg.wob_n, twin.draw(), 0.0, PRESCRIBED, speed_bound(cfg.omega_set), record=True)
compiled = sum(sum(v.stats.cache_misses.values()) for name, mod in list(sys.modules.items())
               if mod is not None and name.startswith("drill_twin.") for v in vars(mod).values()
               if isinstance(v, CPUDispatcher))
print(json.dumps({"package": drill_twin.__file__, "tob0": float(rec[0, REC_COLUMNS.index("tob"), 0]).hex(),
                  "signatures": kernel_signatures(), "compiled": compiled}))
"""

# Each given file's source stamp, computed by the package that imports it (the copy's).
STAMPS = r"""
import json, sys
from drill_twin.core import jit
print(json.dumps({f: jit.source_stamp(f) for f in sys.argv[1:]}))
"""


def test_the_stamp_covers_every_file_the_step_inlines():
    names = {p.relative_to(Path(drill_twin.__file__).parent).as_posix() for p in jit.kernel_sources(step.__file__)}
    assert {"core/step.py", "core/bitrock.py", "core/controllers.py", "core/normals.py", "core/simd.py",
            "core/state.py"} <= names


@pytest.mark.slow
def test_the_stamp_changes_with_an_inlined_file(tmp_path: Path):
    pkg = tmp_path / "drill_twin"
    shutil.copytree(Path(drill_twin.__file__).parent, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    code = ("import sys; sys.path.insert(0, sys.argv[1]); from drill_twin.core import jit, step; "
            "print(jit.source_stamp(step.__file__))")
    before = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, check=True)
    law = pkg / "core" / "bitrock.py"
    law.write_text(law.read_text() + "\n# an edit\n")
    after = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, check=True)
    assert before.stdout.strip() and after.stdout.strip() != before.stdout.strip()


def _copy_env(root: Path) -> dict[str, str]:
    """A child's environment that imports the package from ``root`` with numba's in-tree cache (its own
    __pycache__ beside the copy's sources: NUMBA_CACHE_DIR unset)."""
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("NUMBA_CACHE_DIR", None)
    return env


def _run(root: Path, code: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=_copy_env(root),
                         cwd=root)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _probe(root: Path) -> dict:
    got = _run(root, PROBE)
    assert Path(got["package"]).resolve().parent == (root / "drill_twin").resolve()
    return got


class _Opaque:
    """Whatever an index's overloads are built from (numba types, this package's records of any version)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        pass

    def __setstate__(self, state: object) -> None:
        pass


class _StampReader(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> type:
        return _Opaque  # only the stamp (a str) is read: nothing is imported, nothing is run


def _stamp_of_index(nbi: Path) -> str:
    """The source stamp numba stored in a cache index (what it compares with the source's on load)."""
    with nbi.open("rb") as f:
        pickle.load(f)  # the numba version that wrote it (a str)
        stamp, _overloads = _StampReader(f).load()
    assert isinstance(stamp, (str, bytes)), nbi  # an older package version stored bytes
    return stamp


def _source_of_index(nbi: Path) -> Path:
    """``core/__pycache__/step._advance-381.py311.nbi`` -> ``core/step.py`` (numba's in-tree cache)."""
    return nbi.parent.parent / (nbi.name.split(".", 1)[0] + ".py")


def _indices(root: Path) -> list[Path]:
    """The copy's cache indices of kernels in its sources (not those left by a module since moved)."""
    return sorted(p for p in (root / "drill_twin").rglob("*.nbi") if _source_of_index(p).is_file())


def _stamps(root: Path, indices: list[Path]) -> dict[Path, tuple[str, str]]:
    """Each cache index's (stored stamp, its source's current stamp) in the copy at ``root``."""
    sources = sorted({str(_source_of_index(p)) for p in indices})
    now = _run(root, STAMPS, *sources)
    return {p: (_stamp_of_index(p), now[str(_source_of_index(p))]) for p in indices}


@pytest.fixture(scope="module")
def edited_copy(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A copy of the package with this tree's warm cache, its TOB probed; then its Eq. 5 law doubled and
    its simd.py (which every kernel imports) edited by a comment: every kernel's cache entry is stale."""
    root = tmp_path_factory.mktemp("edited_copy")
    src = Path(drill_twin.__file__).parent
    pkg = root / "drill_twin"
    # the copy starts with this tree's compiled kernels (valid for its identical source: no compile)
    shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("*.pyc"))
    shutil.copytree(src.parent / "config", root / "config")  # where a source tree keeps it
    warm = _probe(root)
    assert sorted((pkg / "core" / "__pycache__").glob("step.*.nbi")), "the warm run left no cache index for the step"
    law = pkg / "core" / "bitrock.py"
    text, n = re.subn(r"else c0 \* shape", "else 2.0 * c0 * shape", law.read_text())
    assert n == 1, "the Eq. 5 return line of vlaw moved: update this test's edit"
    law.write_text(text)
    simd = pkg / "core" / "simd.py"
    simd.write_text(simd.read_text() + "\n# an edit: every kernel imports this file, so every cache entry is stale\n")
    stale = _stamps(root, _indices(root))
    return {"root": root, "warm": warm, "stale": stale}


@pytest.fixture(scope="module")
def cold_run(edited_copy: dict) -> dict:
    """A 1 s real-time run of a plant node and a controller node started from the edited copy (its cold
    cache); the plant's report and both logs, and the copy's cache indices after it."""
    from rosutil import RosProbe, start_controller, start_plant

    root = edited_copy["root"]
    summary = root / "summary.json"
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("NUMBA_CACHE_DIR", raising=False)  # the nodes use the copy's own __pycache__
        env = {"PYTHONPATH": str(root)}
        with RosProbe() as probe:
            torque = probe.collect("top_drive/torque")
            probe.collect("dmm/bit_speed")  # so the plant can await this probe: every sample must reach it
            with start_controller(lockstep=False, env=env, cwd=root) as c, \
                    start_plant({"mode": "realtime", "duration_s": 1.0, "summary_path": str(summary),
                                 "startup_timeout_s": 600.0, "await_subscriber": probe.node.get_name()},
                                env=env, cwd=root) as plant:  # the controller compiles too
                probe.spin_until(lambda: not plant.alive(), 600.0, "the cold-cache real-time run to end",
                                 procs=[plant, c])
                assert plant.wait(10) == 0, plant.output()
                rep = json.loads(summary.read_text())
                probe.spin_until(lambda: len(torque) == rep["steps"] + 1, 10.0, "every top_drive/torque sample")
                plant_log, ctrl_log = plant.output(), c.output()
    return {"report": rep, "plant_log": plant_log, "controller_log": ctrl_log, "after": _stamps(root, _indices(root))}


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(900)  # two cold compiles of every kernel on 2 cores: minutes on a loaded machine
def test_a_realtime_run_from_a_cold_kernel_cache_compiles_before_its_clock_starts(edited_copy, cold_run, ros_env):
    """A cold numba cache (every entry stale after an edit of the core): every kernel is compiled before
    the handshake, none inside the run, so the first period is not a minute late."""
    stale = edited_copy["stale"]
    assert stale and all(stored != now for stored, now in stale.values()), \
        "the cache was not cold: an index still matched its edited source"
    rep = cold_run["report"]
    assert "kernels ready in" in cold_run["plant_log"] and "kernels ready in" in cold_run["controller_log"]
    # the nodes ran the copy: they compiled the step, the law and the controller into its cache
    fresh = {p.name.split("-", 1)[0] for p, (stored, now) in cold_run["after"].items() if stored == now}
    assert {"step._advance", "bitrock._torque_array", "controllers._pi_sample_py"} <= fresh, \
        f"the cache was not cold: nothing was compiled into it (fresh indices: {sorted(fresh)})"
    assert rep["kernels_after_start"] == 0 and rep["fault"] is None and rep["rejected_commands"] == 0
    assert rep["steps"] == 100


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.timeout(900)  # it needs the cold run's compile when run alone
def test_an_edited_law_is_never_run_from_a_stale_cache(edited_copy, cold_run, ros_env):
    """A fresh process of the edited copy runs the doubled law, not the warm cache's old one."""
    edited = _probe(edited_copy["root"])
    # a fresh process ran the step the plant node compiled from the edited copy: nothing compiled here
    assert edited["compiled"] == 0 and edited["signatures"] > 0, edited
    # the step's own record of TOB on the equilibrium rotation: the law at the set speed, doubled exactly
    warm = edited_copy["warm"]
    assert float.fromhex(edited["tob0"]) == 2.0 * float.fromhex(warm["tob0"]) != 0.0
