"""package.xml declares what the code imports: the ROS packages the nodes and the launch file
use, and test-only packages as test_depend."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _deps(kind: str) -> set[str]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return {(e.text or "").strip() for e in root.iter(kind)}


def _imported_top_modules(*dirs: str) -> set[str]:
    mods: set[str] = set()
    for d in dirs:
        for f in (ROOT / d).rglob("*.py"):
            for m in re.finditer(r"^\s*(?:from|import)\s+([A-Za-z_]\w*)", f.read_text(encoding="utf-8"), re.M):
                mods.add(m.group(1))
    return mods


@pytest.mark.parametrize("pkg", ["rclpy", "rcl_interfaces", "launch", "launch_ros", "std_msgs", "rosgraph_msgs",
                                 "diagnostic_msgs"])
def test_ros_packages_the_code_imports_are_exec_depends(pkg: str) -> None:
    assert pkg in _imported_top_modules("drill_twin", "launch"), f"{pkg} is not imported any more: drop it"
    assert pkg in _deps("exec_depend")


def test_websockets_is_a_test_dependency_only() -> None:
    assert "websockets" not in _imported_top_modules("drill_twin", "launch")
    assert "websockets" in _imported_top_modules("test")
    assert "python3-websockets" in _deps("test_depend") and "python3-websockets" not in _deps("exec_depend")


@pytest.mark.parametrize("pin", ["lasio==", "dlisio==", "dliswriter=="])
def test_format_libraries_are_pinned_in_both_files(pin: str) -> None:
    req = (ROOT / "requirements.txt").read_text().splitlines()
    con = (ROOT / "constraints.txt").read_text().splitlines()
    a = [line for line in req if line.startswith(pin)]
    b = [line for line in con if line.startswith(pin)]
    assert len(a) == 1 and a == b
