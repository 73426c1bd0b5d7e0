"""The compiled kernels' on-disk cache follows every file they inline (drill_twin.core.jit).

numba's own cache checks only the file of the function it compiles; the step inlines the
bit-rock law from bitrock.py, so an edited law once ran the old physics from a warm cache.
Here a copy of the package warms its cache, the copy's Eq. 5 law is doubled, and a fresh
process must see the doubled law at once (the TOB the step records on the
equilibrium rotation doubles exactly).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import drill_twin
from drill_twin.core import jit, step

pytestmark = pytest.mark.numerics

PROBE = r"""
import json, sys
import drill_twin
from drill_twin.config import load_twin_config
from drill_twin.core.simulate import simulate
cfg = load_twin_config(overrides={"strategy": "stiff", "set_speed_rpm": 120.0, "wob_kn": 245.0}, continuous=True)
r = simulate(cfg, 0.02, start="equilibrium", window_s=0.01)
print(json.dumps({"package": drill_twin.__file__, "tob0": float(r.tob[0]).hex()}))
"""


def test_the_stamp_covers_every_file_the_step_inlines():
    names = {p.relative_to(Path(drill_twin.__file__).parent).as_posix() for p in jit.kernel_sources(step.__file__)}
    assert {"core/step.py", "core/bitrock.py", "core/controllers.py", "core/normals.py", "core/simd.py",
            "core/state.py"} <= names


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


def _probe(root: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root))
    env.pop("NUMBA_CACHE_DIR", None)  # numba's in-tree cache: the copy's own __pycache__
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, cwd=root)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(got["package"]).resolve().parent == (root / "drill_twin").resolve()
    return got


@pytest.mark.slow
def test_an_edited_law_is_never_run_from_a_stale_cache(tmp_path: Path):
    src = Path(drill_twin.__file__).parent
    pkg = tmp_path / "drill_twin"
    # the copy starts with this tree's compiled kernels (valid for its identical source: no compile)
    shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("*.pyc"))
    shutil.copytree(src.parent / "config", tmp_path / "config")  # where a source tree keeps it
    warm = _probe(tmp_path)
    cached = sorted(p.name for p in (pkg / "core" / "__pycache__").glob("step.*.nbi"))
    assert cached, "the warm run left no cache index for the step"
    law = pkg / "core" / "bitrock.py"
    text, n = re.subn(r"else c0 \* shape", "else 2.0 * c0 * shape", law.read_text())
    assert n == 1, "the Eq. 5 return line of vlaw moved: update this test's edit"
    law.write_text(text)
    edited = _probe(tmp_path)
    # the step's own record of TOB on the equilibrium rotation: the law at the set speed, doubled exactly
    assert float.fromhex(edited["tob0"]) == 2.0 * float.fromhex(warm["tob0"]) != 0.0
