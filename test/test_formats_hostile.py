"""Bad inputs from a hostile run: an oversized params file is refused before it is parsed,
the first unknown key stops the load, and ``severity-map --duration 20`` takes the severity
window ``simulate --duration 20`` takes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from drill_twin.cli import build_parser, main
from drill_twin.config import MAX_CONFIG_BYTES, load_twin_config
from drill_twin.errors import ConfigError


def _one_error(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("error: ") and needle in err, err
    return err


def test_oversized_params_file_is_refused_before_parsing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    big = tmp_path / "huge.yaml"
    line = "wob_kn: 200.0\n" + "".join(f"k{i:07d}: {i}\n" for i in range(MAX_CONFIG_BYTES // 12 + 10))
    big.write_text(line)
    assert big.stat().st_size > MAX_CONFIG_BYTES
    err = _one_error(capsys, ["simulate", "--config", str(big), "--duration", "1"], "more than a config file holds")
    assert f"at most {MAX_CONFIG_BYTES} bytes" in err
    # a smaller one of the same keys is parsed, and its first unknown key is what the error names
    small = tmp_path / "ok_size.yaml"
    small.write_text(line[:20_000].rsplit("\n", 1)[0] + "\n")
    _one_error(capsys, ["simulate", "--config", str(small), "--duration", "1"], "unknown parameter 'k0000000'")


def test_the_first_unknown_key_stops_the_load(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    wob_kn: 200.0\n    wob_knn: 1.0\n    zzz_also_wrong: 2\n")
    with pytest.raises(ConfigError, match=r"unknown parameter 'wob_knn'") as ei:
        load_twin_config(f)
    assert "zzz_also_wrong" not in str(ei.value)


def test_severity_map_and_simulate_agree_on_the_default_window(capsys: pytest.CaptureFixture[str]) -> None:
    from drill_twin.cli.severity_map import _spec

    args = build_parser().parse_args(["severity-map", "--duration", "20", "--rpm", "100:100:1",
                                      "--wob-kn", "200:200:1"])
    spec = _spec(args)
    assert spec.window_s == 10.0 and spec.duration_s == 20.0
    assert main(["simulate", "--duration", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["window_s"] == spec.window_s
    long = _spec(build_parser().parse_args(["severity-map", "--duration", "150", "--rpm", "100:100:1",
                                            "--wob-kn", "200:200:1"]))
    assert long.window_s == 60.0  # the default map keeps the paper's 60 s window
