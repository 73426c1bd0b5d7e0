"""The suite refuses to run (and to start nodes) unless DDS is confined to loopback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import require_loopback_env

HERE = Path(__file__).resolve().parent


def test_this_run_is_on_loopback_with_a_private_domain():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 1 <= int(os.environ["ROS_DOMAIN_ID"]) <= 101


@pytest.mark.parametrize("value", ["SUBNET", "SYSTEM_DEFAULT", ""])
def test_suite_refuses_another_discovery_range(value):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE=value)
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(HERE / "test_config.py")],
                       env=env, capture_output=True, text=True, timeout=120, cwd=HERE.parent)
    assert r.returncode != 0
    assert "must be LOCALHOST" in r.stdout + r.stderr
    assert "passed" not in r.stdout


def test_node_env_helper_refuses_without_loopback(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    with pytest.raises(RuntimeError, match="refusing to start ROS nodes"):
        require_loopback_env()
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE")
    with pytest.raises(RuntimeError, match="refusing"):
        require_loopback_env()
