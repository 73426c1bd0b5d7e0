#!/usr/bin/env python3
"""Regenerate the two sample "field" logs in bags/ from the twin with known parameters.

    .venv/bin/python bags/make_sample_bags.py [--out-dir bags] [--duration 180] [--force]

What it does (bags/README.md says the same):

* the twin (config/twin.yaml: Table 1 string, Ir = 900 kg m^2, stiff PI with the paper's
  continuous controller, dt = 1 ms) with the bit-rock law of Table 2 (a0..a3) and the
  coupled stochastic process of Table 3 (nu1 = 0.3220, nu2 = 0.0368, a0m = 0.2150);
* 120 rpm, WOB 245 kN (stick-slip, seed 1) and 191 kN (no stick-slip, seed 2), each
  started the paper's way (a deterministic spin-up run of the same duration, H burned in
  15 s at 120 rpm), sampled at 50 Hz (the DMM rate) for ``--duration`` seconds;
* seeded white sensor noise (numpy seed 1000 + log seed): bit speed sigma 0.05 rad/s,
  TOB sigma 50 N m, WOB sigma 1 kN;
* written as rosbag2 MCAP bags with drill_twin.io.bags.write_float_bag: topics
  /dmm/bit_speed [rad/s], /dmm/tob [N m], /dmm/wob [N], std_msgs/msg/Float64, stamped
  with the twin's sim time (t = 0 at the first sample, 20 ms apart).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from drill_twin import topics  # noqa: E402
from drill_twin.config import TABLE3, load_twin_config  # noqa: E402
from drill_twin.core.simulate import simulate  # noqa: E402
from drill_twin.io.bags import write_float_bag  # noqa: E402

#: (directory name, WOB [kN], seed)
LOGS = (("sample_stick_slip_245kn", 245.0, 1), ("sample_steady_191kn", 191.0, 2))
RPM = 120.0
RATE_HZ = 50.0
NOISE = {"bit_speed_rad_s": 0.05, "tob_nm": 50.0, "wob_n": 1e3}


def make_log(wob_kn: float, seed: int, duration_s: float, rpm: float = RPM,
             noise: dict[str, float] | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """One synthetic log: {topic: (t_ns, values SI)} from the stochastic twin plus sensor noise."""
    noise = NOISE if noise is None else noise
    cfg = load_twin_config(continuous=True, overrides={
        "wob_kn": wob_kn, "set_speed_rpm": rpm, "stochastic": True,
        "nu1": TABLE3.nu1, "nu2": TABLE3.nu2, "a0m": TABLE3.a0m})
    r = simulate(cfg, duration_s, seed=seed, record_period_s=1.0 / RATE_HZ)
    rng = np.random.default_rng(1000 + seed)
    n = r.t.size
    t_ns = np.round(r.t * 1e9).astype(np.int64)
    return {
        topics.BIT_SPEED: (t_ns, r.w_bit + noise["bit_speed_rad_s"] * rng.standard_normal(n)),
        topics.TOB: (t_ns, r.tob + noise["tob_nm"] * rng.standard_normal(n)),
        topics.WOB: (t_ns, cfg.wob_n + noise["wob_n"] * rng.standard_normal(n)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--out-dir", default=str(ROOT / "bags"))
    ap.add_argument("--duration", type=float, default=180.0, help="seconds per log (default 180)")
    ap.add_argument("--force", action="store_true", help="replace existing sample bags")
    args = ap.parse_args(argv)
    out_dir = Path(args.out_dir)
    for name, wob, seed in LOGS:
        dest = out_dir / name
        if dest.exists():
            if not args.force:
                print(f"{dest} exists (use --force to replace)", file=sys.stderr)
                return 1
            shutil.rmtree(dest)
        write_float_bag(dest, make_log(wob, seed, args.duration))
        size = sum(p.stat().st_size for p in dest.rglob("*") if p.is_file())
        print(f"wrote {dest} ({size / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
