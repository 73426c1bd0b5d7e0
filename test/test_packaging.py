"""The package as a ROS install sees it: colcon build, the ament index, the launch file."""

from __future__ import annotations

import ast
import importlib.util
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
VENV_BIN = Path(sys.executable).parent


def test_package_xml_is_format3_ament_python():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "drill_twin"
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.iter("exec_depend")}
    assert {"rclpy", "std_msgs", "rosgraph_msgs", "diagnostic_msgs"} <= deps


@pytest.mark.slow
def test_colcon_build_and_ament_index_find_the_executables(tmp_path):
    """``ros2 run drill_twin plant_node`` runs <prefix>/lib/drill_twin/plant_node, found via the index."""
    colcon = VENV_BIN / "colcon"
    env = dict(os.environ, AMENT_PREFIX_PATH=str(Path(sys.prefix)))
    subprocess.run([str(colcon), "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(ROOT),
                    "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install")],
                   cwd=tmp_path, env=env, check=True, capture_output=True, timeout=300)
    probe = (
        "import os, json\n"
        "from ament_index_python.packages import get_package_prefix, get_package_share_directory\n"
        "import drill_twin.config as c\n"
        "p = get_package_prefix('drill_twin')\n"
        "from drill_twin.ros.transport import PROFILE\n"
        "print(json.dumps({'prefix': p, 'share': get_package_share_directory('drill_twin'),"
        " 'config': str(c.config_dir()), 'module': c.__file__, 'profile': str(PROFILE) if PROFILE.is_file() else ''}))\n"
    )
    out = subprocess.run(["bash", "-c", f"source {tmp_path}/install/setup.bash && {sys.executable} -c \"$PROBE\""],
                         env=dict(env, PROBE=probe), check=True, capture_output=True, text=True, cwd=tmp_path)
    import json

    info = json.loads(out.stdout.strip().splitlines()[-1])
    prefix = Path(info["prefix"])
    assert prefix == tmp_path / "install" / "drill_twin"
    for exe in ("plant_node", "controller_node", "recorder_node", "player_node", "view_node", "estimator_node", "drill-twin"):
        f = prefix / "lib" / "drill_twin" / exe
        assert f.is_file() and os.access(f, os.X_OK), f
    share = Path(info["share"])
    assert (share / "config" / "twin.yaml").is_file()
    assert (share / "launch" / "twin_launch.py").is_file()
    assert (share / "package.xml").is_file()
    # the installed copy of the package runs from the install space, with its installed config
    assert info["module"].startswith(str(tmp_path / "install"))
    assert Path(info["config"]) == share / "config"
    # the packaged Fast DDS profile (ros.transport) is installed beside its module
    assert info["profile"].startswith(str(tmp_path / "install")), info["profile"]
    # the installed entry point resolves to the node's main()
    text = (prefix / "lib" / "drill_twin" / "plant_node").read_text()
    assert "plant_node" in text


def test_launch_file_is_valid_python_naming_real_executables():
    src = (ROOT / "launch" / "twin_launch.py").read_text()
    tree = ast.parse(src)
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    setup = (ROOT / "setup.py").read_text()
    for exe in ("plant_node", "controller_node"):
        assert f'executable="{exe}"' in src
        assert f"{exe} = drill_twin.ros.{exe}:main" in setup


@pytest.mark.skipif(importlib.util.find_spec("launch") is None or importlib.util.find_spec("launch_ros") is None,
                    reason="ROS 2 'launch'/'launch_ros' are not on PyPI; this runs on a full ROS 2 install")
def test_launch_file_loads():
    from launch.launch_description_sources import PythonLaunchDescriptionSource  # type: ignore

    src = PythonLaunchDescriptionSource(str(ROOT / "launch" / "twin_launch.py"))
    ld = src.get_launch_description(None)
    assert len(ld.entities) >= 6
