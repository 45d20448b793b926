"""The 1σ while a quiet sensor is far off: a still sensor the filter believes `angle` away.

Synthetic, exact truth: 3 s still at a pose `angle` from the final one (about a horizontal axis),
then still at the final pose; the gyro sees no rotation between, so at 3 s the estimate is
`angle` off and has to find out from the accelerometer alone. Per start error, causal and
smoother: `first bad` is the first time after the error appears, beyond the first full block
(`update_period_s`, the first that can see it), at which the error exceeds 10° with a 1σ about
the error's axis (from the reported world covariance) under 3° ("-": never; issue 12's target);
`last bad` the last such time (the window in which the report was dishonest, counted from the
error's appearance); `< 2°` when the error is back under 2° for good; `relevels` the count.

`python benchmarks/relevel.py [--angles 10 15 20 45 90 170] [--markdown PATH]`
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[0] = str(ROOT)  # this folder's replay.py must not shadow the package

from scipy.spatial.transform import Rotation

from estimator import FilterParams, OrientationFilter, smooth

FS = 200.0
ONSET_S = 3.0
DEG = np.pi / 180.0
ANGLES = (10.0, 15.0, 20.0, 45.0, 90.0, 170.0)


def wrong_then_still(angle_deg: float, seed: int = 0, onset_s: float = ONSET_S):
    """(t, gyr, acc, up_true): `onset_s` still at `angle_deg` of tilt from the final pose, then 10 s still
    at the final pose (typical MEMS noise, a small gyro bias); up_true is the world's +z in the
    body frame at the final pose."""
    rng = np.random.default_rng(seed)
    axis = np.array([1.0, 0.3, 0.0]) / np.linalg.norm([1.0, 0.3, 0.0])
    q_final = Rotation.from_rotvec([0.05, -0.02, 0.3])
    # turned about a horizontal world axis: the verticals differ by exactly angle_deg
    q_wrong = Rotation.from_rotvec(np.deg2rad(angle_deg) * axis) * q_final
    bias = np.array([0.3, -0.2, 0.4]) * DEG
    gyr, acc = [], []
    for q, dur in ((q_wrong, onset_s), (q_final, 10.0)):
        n = round(dur * FS)
        acc.append(
            q.inv().apply([0.0, 0.0, 9.81]) + rng.normal(0, 150e-6 * 9.81 * np.sqrt(FS), (n, 3))
        )
        gyr.append(bias + rng.normal(0, 0.01 * DEG * np.sqrt(FS), (n, 3)))
    gyr = np.vstack(gyr)
    return np.arange(len(gyr)) / FS, gyr, np.vstack(acc), q_final.inv().apply([0.0, 0.0, 1.0])


def error_and_sigma(est, up_body):
    """(error °, 1σ ° about the error's axis): the angle between the estimate's and the true
    vertical, and the reported world covariance's 1σ about the horizontal axis that takes the
    estimate's world image of the true up onto +z (scipy rotates)."""
    v = Rotation.from_quat(est.quat[:, [1, 2, 3, 0]]).apply(up_body)
    err = np.rad2deg(np.arccos(np.clip(v[:, 2], -1.0, 1.0)))
    u = np.cross(v, [0.0, 0.0, 1.0])
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    sig = np.rad2deg(np.sqrt(np.einsum("ni,nij,nj->n", u, est.attitude_cov, u)))
    return err, sig


def measure(angle_deg: float, seed: int = 0, **params) -> dict[str, dict[str, float]]:
    """Per mode ("causal", "smoother"): first/last bad time (s after the error appears, NaN if
    none), the time the error is back under 2° for good, and the re-level count."""
    t, gyr, acc, up = wrong_then_still(angle_deg, seed)
    block = FilterParams(**params).update_period_s
    out = {}
    for mode, est in (
        ("causal", OrientationFilter(**params).update(t, gyr, acc)),
        ("smoother", smooth(t, gyr, acc, **params)),
    ):
        err, sig = error_and_sigma(est, up)
        after = t >= ONSET_S
        bad = after & (err > 10.0) & (sig < 3.0)
        late = bad & (t > ONSET_S + 2.0 * block)  # beyond the first full block after the onset
        over2 = np.flatnonzero(after & (err >= 2.0))
        out[mode] = {
            "first": t[late.argmax()] - ONSET_S if late.any() else np.nan,
            "last": t[np.flatnonzero(bad)[-1]] - ONSET_S if bad.any() else np.nan,
            "back": (t[over2[-1]] - ONSET_S + 1.0 / FS) if over2.size else 0.0,
            "relevels": int(est.releveled[after].sum()),
        }
    return out


def main() -> None:
    args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args.add_argument("--angles", type=float, nargs="+", default=list(ANGLES))
    args.add_argument("--seed", type=int, default=0)
    opts = args.parse_args()
    print("The 1σ while a quiet sensor is far off (s after the error appears; '-': never)")
    print()
    cols = ("start error °", "causal first bad", "causal last bad", "causal < 2°", "causal relevels",
            "smoother first bad", "smoother last bad", "smoother < 2°", "smoother relevels")  # fmt: skip
    print("  ".join(cols))

    def s(x):
        return "-" if not np.isfinite(x) else f"{x:.2f}"

    for a in opts.angles:
        m = measure(a, opts.seed)
        cells = [f"{a:g}"]
        for mode in ("causal", "smoother"):
            r = m[mode]
            cells += [s(r["first"]), s(r["last"]), s(r["back"]), str(r["relevels"])]
        print("  ".join(cells))


if __name__ == "__main__":
    __import__("benchmarks._markdown")._markdown.capture(main)  # --markdown PATH for docs/
