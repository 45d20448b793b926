"""Attitude NEES of the filter and the smoother: synthetic scenarios, BROAD, real logs.

Synthetic (exact truth, the default): per scenario and seed, the mean NEES per degree of freedom
over the last 5/6 of the recording (9D: 3 dof against the full world covariance; 6D: the 2 tilt
dof), and its mean over the seeds (the sensor's constant errors are drawn per seed, so one seed is
one draw of them); expectation 1. `python benchmarks/nees.py [--seeds 0 1 2 3] [--duration 60]`.

BROAD (`--broad [DIR]`, optical truth) and the real logs (`--real [DIR]`, PX4's own attitude or
the accelerometer's vertical in quiet stretches): see `benchmarks/_nees_ref.py`; what the NEES
against PX4's attitude should be (a replica of its Q estimator run with ours on synthesised
recordings of the log, `--real-seeds`): `benchmarks/_nees_q.py`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[0] = str(ROOT)  # this folder's replay.py must not shadow the package

from estimator import OrientationFilter, smooth
from replay import synthetic
from replay.metrics import attitude_nees

SCENARIOS = ("static", "slow-rotation", "fast-rotation", "translation", "vibration", "gimbal-lock")


def measure(scenario: str, seed: int, duration_s: float, mag: bool, **params) -> dict[str, float]:
    """{"causal": NEES/dof, "smoother": NEES/dof} over the last 5/6 of one synthetic recording."""
    rec = synthetic.generate(scenario, seed=seed, duration_s=duration_s)
    m = rec.mag if mag else None
    out = {}
    for name, est in (
        ("causal", OrientationFilter(**params).update(rec.t, rec.gyr, rec.acc, m)),
        ("smoother", smooth(rec.t, rec.gyr, rec.acc, m, **params)),
    ):
        nees, dof = attitude_nees(est.quat, rec.quat, est.attitude_cov, tilt_only=not mag)
        keep = rec.t >= rec.t[0] + (rec.t[-1] - rec.t[0]) / 6
        out[name] = float(np.nanmean(nees[keep]) / dof)
    return out


def main() -> None:
    args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    args.add_argument("--duration", type=float, default=60.0)
    args.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    args.add_argument("--broad", nargs="?", const="", metavar="DIR", help="NEES on BROAD trials")
    args.add_argument("--real", nargs="?", const="", metavar="DIR", help="NEES on the real logs")
    args.add_argument(
        "--ref-std-deg",
        type=float,
        default=0.5,
        help="BROAD: 1σ per axis of the optical reference's own error, added to the covariance in "
        "the second figure (default 0.5°)",
    )
    args.add_argument(
        "--real-seeds",
        type=int,
        default=16,
        help="--real: synthesised recordings of the PX4 log for the model of its NEES (0: none)",
    )
    args.add_argument(
        "--sweep-acc-bias",
        type=float,
        nargs="+",
        metavar="M_S2",
        help="NEES on BROAD (per trial group, leave-one-group-out) and the synthetic scenarios "
        "against acc_bias_unmodelled_std_m_s2 = each value (BROAD from --broad DIR if given)",
    )
    a = args.parse_args()
    if a.sweep_acc_bias:
        from benchmarks import _nees_ref

        print(_nees_ref.consider_sweep(a.broad or None, a.sweep_acc_bias))
        return
    if a.broad is not None or a.real is not None:
        from benchmarks import _nees_ref

        if a.broad is not None:
            print(_nees_ref.broad_report(a.broad or None, a.ref_std_deg))
        if a.real is not None:
            print(_nees_ref.real_report(a.real or None, a.real_seeds))
        return
    print("| scenario | seed | 9D causal | 9D smoother | 6D tilt causal | 6D tilt smoother |")
    print("| --- | --- | --- | --- | --- | --- |")
    for sc in a.scenarios:
        rows = []
        for seed in a.seeds:
            r9 = measure(sc, seed, a.duration, True)
            r6 = measure(sc, seed, a.duration, False)
            rows.append([r9["causal"], r9["smoother"], r6["causal"], r6["smoother"]])
            print(
                f"| {sc} | {seed} | " + " | ".join(f"{v:.2f}" for v in rows[-1]) + " |", flush=True
            )
        mean = np.mean(rows, axis=0)
        print(f"| **{sc}** | mean | " + " | ".join(f"**{v:.2f}**" for v in mean) + " |", flush=True)


if __name__ == "__main__":
    __import__("benchmarks._markdown")._markdown.capture(main)  # --markdown PATH for docs/
