"""A magnet on the robot: heading with a body-fixed hard iron, ours (hard-iron estimate on/off) vs VQF.

Usage: python benchmarks/hard_iron.py [--seeds N] [--scenarios a,b] [--ratios 0.3,1.5,3]

Each recording is a `replay.synthetic` scenario whose magnetometer gets a constant body-frame
offset of `ratio` × the Earth field in a random direction and a random near-identity symmetric
soft-iron matrix (2% 1σ per element), m' = S m + h, so the exact hard iron is S · (the sensor's own
offset) + h. Heading RMSE (BROAD's metric) is over the samples after the first full turn (the
truth's accumulated rotation angle reaches 360°). Prints one row per scenario and ratio (mean over
seeds), with ours/VQF ratios, and the hard-iron estimate's final error against its 1σ. Ours is
run with `hard_iron=True` (the default: docs/filter.md); "estimate off" is `hard_iron=False`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from estimator import OrientationFilter, rotation, smooth
from replay import synthetic

SOFT_SIGMA = 0.02


def with_hard_iron(rec, ratio: float, seed: int, soft: float = SOFT_SIGMA):
    """(mag (N, 3), true hard iron (N, 3)) for `rec` with a body-fixed offset of ratio × the Earth
    field in a random direction and a random symmetric soft iron I + E, E ~ soft (1σ)."""
    rng = np.random.default_rng([7013, seed, int(ratio * 1000)])
    d = rng.standard_normal(3)
    d /= np.linalg.norm(d)
    e = soft * rng.standard_normal((3, 3))
    s = np.eye(3) + 0.5 * (e + e.T)
    h_add = ratio * synthetic.MAG_FIELD_UT * d
    mag = rec.mag @ s.T + h_add
    truth = rec.meta["truth"]["mag_bias_ut"] @ s.T + h_add
    return mag, truth


def after_first_turn(rec) -> np.ndarray:
    """(N,) bool: samples after the truth's accumulated rotation angle reached 2π."""
    w = rec.meta["truth"]["angular_velocity_rad_s"]
    dt = np.diff(rec.t, prepend=rec.t[0])
    return np.cumsum(np.linalg.norm(w, axis=1) * dt) >= 2 * np.pi


def heading_rmse_deg(q, q_true, mask) -> float:
    e = rotation.multiply(q, rotation.conjugate(q_true))
    h = 2 * np.arctan(np.abs(e[:, 3] / e[:, 0]))
    ok = mask & np.isfinite(h)
    return float(np.degrees(np.sqrt(np.mean(h[ok] ** 2))))


def _vqf(rec, mag, offline=False):
    from vqf import VQF, offlineVQF

    gyr = np.ascontiguousarray(rec.gyr)
    acc = np.ascontiguousarray(rec.acc)
    mag = np.ascontiguousarray(mag)
    dt = float(np.median(np.diff(rec.t)))
    if offline:
        return offlineVQF(gyr, acc, mag, dt)["quat9D"]
    return VQF(dt).updateBatch(gyr, acc, mag)["quat9D"]


def run_one(scenario: str, seed: int, ratio: float) -> dict[str, float]:
    rec = synthetic.generate(scenario, seed=seed)
    mag, h_true = with_hard_iron(rec, ratio, seed)
    mask = after_first_turn(rec)
    f = OrientationFilter(hard_iron=True)
    est = f.update(rec.t, rec.gyr, rec.acc, mag)
    off = OrientationFilter(hard_iron=False).update(rec.t, rec.gyr, rec.acc, mag)
    sm = smooth(rec.t, rec.gyr, rec.acc, mag, hard_iron=True)
    err = est.mag_hard_iron[-1] - h_true[-1]
    return {
        "ours": heading_rmse_deg(est.quat, rec.quat, mask),
        "ours_off": heading_rmse_deg(off.quat, rec.quat, mask),
        "vqf": heading_rmse_deg(_vqf(rec, mag), rec.quat, mask),
        "ours_offline": heading_rmse_deg(sm.quat, rec.quat, mask),
        "vqf_offline": heading_rmse_deg(_vqf(rec, mag, True), rec.quat, mask),
        "h_err": float(np.linalg.norm(err)),
        "h_z": float(np.max(np.abs(err) / est.mag_hard_iron_std[-1])),
    }


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument(
        "--scenarios", default="slow-rotation,fast-rotation,translation,magnetic-disturbance"
    )
    ap.add_argument("--ratios", default="0,0.3,1.5,3")
    a = ap.parse_args(argv)
    ratios = [float(r) for r in a.ratios.split(",")]
    print(
        "| scenario | hard iron / Earth | ours ° | ours, estimate off ° | VQF ° | ours/VQF "
        "| offline ours ° | offline VQF ° | offline ours/VQF | final ‖h err‖ µT | max per-axis err/σ |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for scen in a.scenarios.split(","):
        for ratio in ratios:
            rows = [run_one(scen, s, ratio) for s in range(a.seeds)]
            m = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
            print(
                f"| {scen} | {ratio:g} | {m['ours']:.2f} | {m['ours_off']:.2f} | {m['vqf']:.2f} "
                f"| {m['ours'] / m['vqf']:.2f} | {m['ours_offline']:.2f} | {m['vqf_offline']:.2f} "
                f"| {m['ours_offline'] / m['vqf_offline']:.2f} | {m['h_err']:.2f} | {m['h_z']:.1f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    # --markdown PATH writes the table for docs/benchmarks/ (taken out of sys.argv first)
    raise SystemExit(__import__("_markdown").capture(lambda: main(sys.argv[1:])))
