"""``drill-twin SUBCOMMAND ...`` builds only that subcommand's parser: a mistyped option or a
``--help`` answers without importing the kernels, SciPy or rclpy for the other subcommands,
and parses exactly as the whole parser does."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from drill_twin.cli import _COMMANDS, build_parser, main

HEAVY = ("numba", "scipy", "rclpy", "rosbags", "drill_twin.core.simulate", "drill_twin.cli.simulate",
         "drill_twin.cli.calibrate", "drill_twin.cli.demo")


@pytest.mark.parametrize("command", ["view", "record", "play", "up", "estimate", "warm"])
def test_a_named_subcommand_imports_only_its_own_module(command):
    code = ("import json, sys; from drill_twin.cli import build_parser; build_parser(sys.argv[1]); "
            "print(json.dumps(sorted(m for m in sys.modules if m.startswith(('drill_twin.cli.', 'numba', 'scipy', "
            "'rclpy', 'rosbags', 'drill_twin.core.')))))")
    out = subprocess.run([sys.executable, "-c", code, command], capture_output=True, text=True, check=True)
    loaded = set(json.loads(out.stdout))
    assert f"drill_twin.cli.{_COMMANDS[command]}" in loaded
    assert not [m for m in loaded if m in HEAVY or m.split(".")[0] in HEAVY[:4]], loaded
    others = {f"drill_twin.cli.{m}" for m in _COMMANDS.values()} - {f"drill_twin.cli.{_COMMANDS[command]}"}
    assert not loaded & others, loaded & others


@pytest.mark.parametrize("argv", [
    ["simulate", "--duration", "3", "--rpm", "90", "--json"],
    ["severity-map", "--duration", "20", "--rpm", "100:100:1", "--wob", "150:150:1", "--out", "m"],
    ["record", "--out", "b", "--duration", "2"],
    ["bag", "info", "x.mcap"],
    ["view", "--stale-s", "3"],
])
def test_the_one_subcommand_parser_parses_as_the_whole_one(argv):
    assert vars(build_parser(argv[0]).parse_args(argv)) == vars(build_parser().parse_args(argv))


def test_help_and_unknown_commands_name_every_subcommand(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    shown = capsys.readouterr().out
    assert all(name in shown for name in _COMMANDS)
    with pytest.raises(SystemExit) as e:
        main(["nosuch"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and err[0].startswith("error: ")
    assert "nosuch" in err[0] and all(name in err[0] for name in _COMMANDS)
