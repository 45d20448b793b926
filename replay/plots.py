"""Pictures of a replay: orientation over time, error against ground truth, bias and uncertainty.

matplotlib is an optional extra (`pip install orient-imu[plot]`); it is imported here only.
"""

from __future__ import annotations

import numpy as np

from estimator import rotation
from replay import metrics


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:
        raise ValueError(
            "plots need matplotlib: pip install 'orient-imu[plot]' (or pip install matplotlib)"
        ) from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def replay_plot(replay, path: str, title: str = "") -> None:
    """A PNG at `path` from a `runner.LogReplay`: yaw/pitch/roll (estimate and truth), the errors
    against the truth, the gyro bias and the attitude 1σ, over time."""
    plt = _pyplot()
    tr = replay.trace
    t = tr.t - tr.t[0]
    has_truth = tr.truth is not None
    rows = 4 if has_truth else 3
    fig, axes = plt.subplots(
        rows, 1, figsize=(11, 2.6 * rows), sharex=True, constrained_layout=True
    )
    ypr = rotation.to_euler(tr.quat, "ZYX", degrees=True, suppress_warnings=True)
    truth = (
        rotation.to_euler(tr.truth, "ZYX", degrees=True, suppress_warnings=True)
        if has_truth
        else None
    )
    for k, (name, color) in enumerate((("yaw", "C0"), ("pitch", "C1"), ("roll", "C2"))):
        axes[0].plot(t, ypr[:, k], color=color, lw=1, label=f"{name} estimate")
        if truth is not None:
            axes[0].plot(
                t, truth[:, k], color=color, lw=1, ls="--", alpha=0.7, label=f"{name} truth"
            )
    axes[0].set_ylabel("angle ° (ZYX)")
    axes[0].legend(ncol=6 if has_truth else 3, fontsize=8, loc="upper right")
    row = 1
    if has_truth:
        err = metrics.error_angles(tr.quat, tr.truth)
        for key in ("total", "heading", "inclination"):
            if replay.errors_deg is not None and key not in replay.errors_deg:
                continue  # not scored: the truth's heading is arbitrary (EuRoC)
            rmse = replay.errors_deg[key] if replay.errors_deg else float("nan")
            axes[1].plot(t, np.rad2deg(err[key]), lw=1, label=f"{key} (RMSE {rmse:.2f}°)")
        axes[1].set_ylabel("error °")
        axes[1].legend(fontsize=8, loc="upper right")
        row = 2
    axes[row].plot(t, np.rad2deg(tr.bias), lw=1)
    if tr.truth_bias is not None:
        axes[row].plot(t, np.rad2deg(tr.truth_bias), lw=1, ls="--", color="k", alpha=0.5)
    axes[row].set_ylabel("gyro bias °/s")
    axes[row].legend(["x", "y", "z"] + (["truth"] if tr.truth_bias is not None else []), fontsize=8)
    axes[row + 1].semilogy(t, np.rad2deg(tr.std), lw=1)
    axes[row + 1].set_ylabel("attitude 1σ °")
    axes[row + 1].set_xlabel("time s")
    axes[row + 1].legend(["x", "y", "z"], fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title or "replay")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def delay_plot(fit, t, gyr, path: str, title: str = "") -> None:
    """The gyro delay fit: misfit against time shift, and two seconds of the reference's rate
    against the gyro as recorded and shifted by the fitted delay. fit: `replay.delay.DelayFit`."""
    plt = _pyplot()
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 7))
    a.plot(1e3 * fit.shifts_s, np.sqrt(fit.misfit), ".-")
    a.axvline(1e3 * fit.delay_s, color="C3", label=f"delay {1e3 * fit.delay_s:.2f} ms")
    a.set_xlabel("gyro read later by (ms)")
    a.set_ylabel("rate misfit RMS (rad/s)")
    a.legend()
    a.grid(alpha=0.3)
    # the steepest moment shows a few milliseconds best: ±0.1 s around it
    slope = np.abs(np.diff(fit.ref_rate, axis=0)) / np.diff(fit.t_rate)[:, None]
    slope[np.diff(fit.t_rate) > 2.0 * np.median(np.diff(fit.t_rate))] = 0.0
    mid, axis = np.unravel_index(int(np.argmax(slope)), slope.shape)
    t0 = fit.t_rate[mid]
    win = np.abs(fit.t_rate - t0) < 0.1
    near = np.abs(t - t0) < 0.1
    b.plot(fit.t_rate[win] - t0, fit.ref_rate[win, axis], "k.-", lw=2, label="reference")
    b.plot(t[near] - t0, gyr[near, axis], "C0.-", label="gyro as stamped")
    b.plot(
        t[near] - t0 - fit.delay_s, gyr[near, axis], "C3.--", label="gyro moved back by the delay"
    )
    b.set_xlabel(f"time from t = {t0:.1f} s (s)")
    b.set_ylabel(f"rate about body {'xyz'[axis]} (rad/s)")
    b.legend()
    b.grid(alpha=0.3)
    fig.suptitle(title or "gyro delay behind the reference")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
