"""Attitude NEES against references that are not exact: BROAD's optical truth and the real logs.

The error is φ with q_ref = Exp(φ) ⊗ q_est (world frame). 9D: all 3 dof against the filter's world
covariance (`attitude_cov`). 6D: the tilt only, 2 dof: φ is the horizontal rotation that takes the
estimate's world image of the reference's vertical (R_est R_refᵀ e_z) onto e_z, so any heading
difference (unobservable in 6D, and arbitrary at the start) drops out exactly; it is judged
against the covariance's horizontal 2x2 block.

References and their own errors:
- BROAD's optical quaternions are used with BROAD's own alignment (body-to-marker and optical world
  to ENU, done by the dataset's authors; the benchmark scores against them as they are). What is
  left of it is measured per trial: q_ref ≈ W ⊗ q_est ⊗ B fitted (constant world W, constant body
  B) on the offline 9D estimate. The second NEES figure adds σ_ref² I (the reference's own error and
  the residual misalignment, --ref-std-deg) to the covariance.
- PX4's own attitude (`vehicle_attitude`; in this log the Q estimator's, not EKF2's) is an estimate from the same IMU: tilt only.
- Quiet stretches (benchmarks/real_logs.py's `quiet_mask`): the accelerometer's 1 s mean gives the
  vertical. A still filter converges onto that vertical, bias and all, so the reported 1σ (which
  includes the unestimated accelerometer bias as a consider term, `acc_bias_unmodelled_std_m_s2`)
  should over-cover it; the filter rerun with that term at 0 gives its P alone.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from estimator import OrientationFilter, rotation, smooth
from estimator.params import G
from replay.metrics import attitude_error, tilt_error

ROOT = Path(__file__).resolve().parents[1]
EZ = np.array([0.0, 0.0, 1.0])
MODES = ("causal 6D", "offline 6D", "causal 9D", "offline 9D")


def stats(phi: np.ndarray, cov: np.ndarray, dof: int, extra_var: float = 0.0) -> dict[str, float]:
    """NEES per dof (mean, median), the share of samples beyond 3σ along the error, and the
    samples where the error exceeds 10° while the 1σ along it is under 3°."""
    phi, cov = phi[:, :dof], cov[:, :dof, :dof] + extra_var * np.eye(dof)
    ok = np.all(np.isfinite(phi), 1) & np.all(np.isfinite(cov), (1, 2))
    phi, cov = phi[ok], cov[ok]
    if not len(phi):
        return {"n": 0}
    nees = np.einsum("ni,ni->n", phi, np.linalg.solve(cov, phi[:, :, None])[:, :, 0])
    err = np.linalg.norm(phi, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        along = np.sqrt(np.einsum("ni,nij,nj->n", phi, cov, phi) / err**2)
    along = np.where(err > 0, along, np.sqrt(np.trace(cov, axis1=1, axis2=2) / dof))
    bad = (err > math.radians(10)) & (along < math.radians(3))
    k = int(np.argmax(err))
    return {
        "n": len(phi),
        "mean": float(np.mean(nees) / dof),
        "median": float(np.median(nees) / dof),
        "beyond3": float(np.mean(err > 3 * along)),
        "bad": int(bad.sum()),
        "max_err_deg": math.degrees(err[k]),
        "sigma_at_max_deg": math.degrees(along[k]),
    }


def _run(rec_t, gyr, acc, mag, kind: str, **params):
    if kind == "causal":
        return OrientationFilter(**params).update(rec_t, gyr, acc, mag)
    return smooth(rec_t, gyr, acc, mag, **params)


def _chordal_mean(q: np.ndarray) -> np.ndarray:
    q = q[np.all(np.isfinite(q), 1)]
    q = q * np.sign(q @ q[len(q) // 2])[:, None]
    m = q.sum(0)
    return m / np.linalg.norm(m)


def misalignment(q_est: np.ndarray, q_ref: np.ndarray, iters: int = 8) -> tuple[float, float]:
    """Degrees of the constant body rotation B and world rotation W fitted as q_ref ≈ W q_est B."""
    w = np.array([1.0, 0, 0, 0])
    b = w.copy()
    for _ in range(iters):
        b = _chordal_mean(rotation.multiply(rotation.conjugate(rotation.multiply(w, q_est)), q_ref))
        w = _chordal_mean(rotation.multiply(q_ref, rotation.conjugate(rotation.multiply(q_est, b))))
    ang = lambda q: math.degrees(2 * math.acos(min(1.0, abs(q[0]))))  # noqa: E731
    return ang(b), ang(w)


def broad_nees(rec, lead_s: float = 0.0, ref_std_rad: float = 0.0, **params):
    """Per mode: stats() on the BROAD trial's scored samples (movement, reference visible)."""
    keep = rec.movement & np.all(np.isfinite(rec.quat), 1)
    out, est9 = {}, None
    for mode in MODES:
        kind, dim = mode.split()
        mag = rec.mag if dim == "9D" else None
        est = _run(rec.t, rec.gyr, rec.acc, mag, kind, predict_ahead_s=lead_s, **params)
        q, c, r = est.quat[keep], est.attitude_cov[keep], rec.quat[keep]
        if dim == "9D":
            phi, dof = attitude_error(q, r), 3
            if kind == "offline":
                est9 = q
        else:
            phi, dof = tilt_error(q, rotation.rotate(rotation.conjugate(r), EZ)), 2
        out[mode] = {
            "raw": stats(phi, c, dof),
            "ref": stats(phi, c, dof, ref_std_rad**2),
        }
    out["misalignment"] = misalignment(est9, rec.quat[keep])
    return out


def _within(v: float) -> str:
    return f"{v:.2f}" if 0.5 <= v <= 2.0 else f"**{v:.2f}**"


def broad_report(data: str | None, ref_std_deg: float) -> str:
    from rich.progress import track

    from benchmarks._broad_xval import BROAD_DIR
    from replay.broad import load_broad
    from replay.delay import gyro_delay, suggested_predict_ahead_s

    d = Path(data) if data else BROAD_DIR
    files = sorted(d.glob("*.hdf5"))
    if not files:
        return f"no BROAD .hdf5 trials in {d}"
    recs = [load_broad(f) for f in files]
    delays = [gyro_delay(r.t, r.gyr, r.quat, r.movement) for r in recs]
    lead = suggested_predict_ahead_s(float(np.median(delays)), 1.0 / recs[0].rate_hz)
    sr = math.radians(ref_std_deg)
    res = [broad_nees(r, 0.0, sr) for r in track(recs, description="BROAD NEES", transient=True)]
    res_d = [
        broad_nees(r, lead, sr)
        for r in track(recs, description="BROAD NEES +delay", transient=True)
    ]
    no_consider = {"acc_bias_unmodelled_std_m_s2": 0.0, "mag_heading_unmodelled_std_rad": 0.0}
    res_p = [
        broad_nees(r, 0.0, sr, **no_consider)
        for r in track(recs, description="BROAD NEES, P alone", transient=True)
    ]
    out = [
        f"BROAD attitude NEES per dof (expectation 1; bold: outside [0.5, 2]), over the scored "
        f"samples; each cell: filter covariance alone / plus σ_ref = {ref_std_deg:g}° per axis. "
        "6D: tilt (2 dof), 9D: all 3 dof. Misalignment: the constant body / world rotation fitted "
        "between the offline 9D estimate and the reference (q_ref ≈ W q_est B).\n",
        "| trial | " + " | ".join(MODES) + " | fitted B ° | fitted W ° |",
        "| --- | " + " | ".join("---" for _ in MODES) + " | --- | --- |",
    ]
    for rec, r in zip(recs, res, strict=True):
        cells = [f"{_within(r[m]['raw']['mean'])} / {_within(r[m]['ref']['mean'])}" for m in MODES]
        b, w = r["misalignment"]
        out.append(f"| {rec.meta['trial']} | " + " | ".join(cells) + f" | {b:.2f} | {w:.2f} |")

    def summary(rows, label):
        cells = []
        for m in MODES:
            a = [x[m]["raw"]["mean"] for x in rows]
            b = [x[m]["ref"]["mean"] for x in rows]
            n_ok = sum(0.5 <= v <= 2 for v in a)
            cells.append(f"{np.mean(a):.2f} / {np.mean(b):.2f} ({n_ok}/{len(b)} in [0.5, 2])")
        return f"| {label} | " + " | ".join(cells) + " | | |"

    out.append(summary(res, "**mean over trials**"))
    out.append(summary(res_d, f"mean, predict_ahead_s = {1e3 * lead:.2f} ms (the sensor's delay)"))
    out.append(summary(res_p, "mean, P alone (both consider terms 0)"))
    out.append(
        "\nLarge errors with a small 1σ (σ_ref 0; samples with error > 10° and 1σ along the "
        "error < 3°; share of samples beyond 3σ along the error; the largest error and its 1σ)\n"
    )
    out.append(
        "| mode | samples err>10° & 1σ<3° | trials with any | beyond 3σ | worst: error ° (1σ °), trial |"
    )
    out.append("| --- | --- | --- | --- | --- |")
    for m in MODES:
        st = [x[m]["raw"] for x in res]
        n = sum(s["n"] for s in st)
        bad = sum(s["bad"] for s in st)
        trials = [rec.meta["trial"][:2] for rec, s in zip(recs, st, strict=True) if s["bad"]]
        beyond = sum(s["beyond3"] * s["n"] for s in st) / n
        k = int(np.argmax([s["max_err_deg"] for s in st]))
        out.append(
            f"| {m} | {bad} of {n} ({100 * bad / n:.2f} %) | {', '.join(trials) or '-'} | "
            f"{100 * beyond:.2f} % | {st[k]['max_err_deg']:.1f} ({st[k]['sigma_at_max_deg']:.2f}), "
            f"{recs[k].meta['trial'][:2]} |"
        )
    return "\n".join(out)


def real_report(data: str | None, q_seeds: int = 16) -> str:
    """The real logs' NEES table; for the PX4 log also `benchmarks/_nees_q.py`'s model of what the
    NEES against its reference should be (`q_seeds` synthesised recordings; 0: left out)."""
    from benchmarks import real_logs as rl

    d = Path(data) if data else rl.DEFAULT_DIR
    out = [
        "Real logs, 6D tilt NEES per dof (2 dof; expectation 1): ours causal and offline against "
        "PX4's own attitude (all its samples; this log's is the Q estimator's) and against the accelerometer's vertical in quiet "
        "stretches, each filter given its sensor's accelerometer-bias prior (`replay."
        "sensor_prior`: the PX4 log's own, the default 0.1 m/s² elsewhere). Each NEES cell: the "
        "reported covariance / P alone (the filter rerun with acc_bias_unmodelled_std_m_s2 = 0). "
        "Both references share the sensor's accelerometer bias, so neither sees it: P alone is "
        "the figure they can judge; *P + σ_ref*: P plus the PX4 reference's own error, measured "
        "as its RMS angle from the accelerometer's vertical in quiet stretches.\n",
        "| log | prior m/s² | reference | filter | samples | NEES/dof | median | beyond 3σ | err>10° & 1σ<3° | worst: error ° (1σ °) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    results, sref = {}, {}
    for fname, loader in rl.LOADERS.items():
        path = d / fname
        if not path.exists():
            out.append(f"| {fname} | absent | | | | | | | |")
            continue
        log = loader(path)
        prior = _sensor_prior(path)
        mask = rl.quiet_mask(log)
        a_m = rl._moving_mean(log.acc, rl._window(log, 1.0))
        refs = {"quiet acc vertical": (mask, a_m[mask])}
        ref_var = None
        if log.ref_quat is not None:
            inside = (log.ref_t >= log.t[0]) & (log.ref_t <= log.t[-1])
            i = np.clip(np.searchsorted(log.t, log.ref_t[inside]), 0, len(log.t) - 1)
            refs = {
                "PX4 attitude": (i, rotation.rotate(rotation.conjugate(log.ref_quat[inside]), EZ)),
                **refs,
            }
            q = mask[i]  # the reference's own error: its angle from the quiet vertical
            e_ref = tilt_error(log.ref_quat[inside][q], a_m[i][q])
            ref_var = float(np.mean(np.sum(e_ref**2, axis=1)) / 2)  # per horizontal axis
        for kind in ("causal", "offline"):
            est = _run(
                log.t, log.gyr, log.acc, None, kind, acc_bias_unmodelled_std_m_s2=prior.std_m_s2
            )
            est0 = _run(log.t, log.gyr, log.acc, None, kind, acc_bias_unmodelled_std_m_s2=0.0)
            for ref_name, (sel, up) in refs.items():
                phi = tilt_error(est.quat[sel], up)
                s = stats(phi, est.attitude_cov[sel], 2)
                phi0 = tilt_error(est0.quat[sel], up)
                s0 = stats(phi0, est0.attitude_cov[sel], 2)
                results[(log.name, ref_name, kind)] = (s, s0)
                head = f"| {log.name} | {prior.std_m_s2:.3g} ({prior.kind}) | {ref_name}"
                if not s["n"]:
                    out.append(f"{head} | {kind} | 0 | | | | | |")
                    continue
                out.append(
                    f"{head} | {kind} | {s['n']} | {_within(s['mean'])} / "
                    f"{_within(s0['mean'])} | {s['median']:.2f} / {s0['median']:.2f} | "
                    f"{100 * s['beyond3']:.1f} % / {100 * s0['beyond3']:.1f} % | {s['bad']} / "
                    f"{s0['bad']} | {s['max_err_deg']:.2f} ({s['sigma_at_max_deg']:.2f}) |"
                )
                if ref_name == "PX4 attitude":
                    sr = stats(phi0, est0.attitude_cov[sel], 2, ref_var)
                    if log.name == "px4_sample":
                        sref[kind] = sr["mean"]
                        sref["sref_deg"] = math.degrees(math.sqrt(ref_var))
                    out.append(
                        f"{head}, P + σ_ref ({math.degrees(math.sqrt(ref_var)):.3f}° per axis) "
                        f"| {kind} | {sr['n']} | {_within(sr['mean'])} | {sr['median']:.2f} | "
                        f"{100 * sr['beyond3']:.1f} % | {sr['bad']} | |"
                    )
    px4 = d / "px4_sample.ulg"
    if q_seeds and px4.exists():
        from benchmarks import _nees_q

        out.append(_nees_q.report(px4, range(q_seeds), sref or None))
    return "\n".join(out)


def _sensor_prior(path: Path):
    """The accelerometer-bias prior `orient replay` gives this log (`replay.sensor_prior`): a
    ULog's from its parameters, the default for the formats that say nothing of their sensor."""
    from replay import sensor_prior

    meta = {}
    if path.suffix == ".ulg":
        from replay.formats.ulog import read_ulog

        meta = read_ulog(path).meta
    return sensor_prior.resolve({}, None, meta)


def _nees_with(phi: np.ndarray, cov: np.ndarray, dof: int, c: float) -> float:
    """Mean NEES per dof with the unmodelled accelerometer bias c (m/s²) as the tilt consider
    term: the filter adds exactly (c/g)² to the reported world x, y variances and nothing else."""
    cov = cov[:, :dof, :dof].copy()
    cov[:, 0, 0] += (c / G) ** 2
    cov[:, 1, 1] += (c / G) ** 2
    return stats(phi, cov, dof)["mean"]


def _consider_free(rec, keep, kind: str, dim: str):
    """(φ, world covariance, dof) on rec's samples `keep`, the filter (kind: causal, offline) run
    with acc_bias_unmodelled_std_m_s2 = 0; dim 9D: all 3 dof, 6D: the exact tilt error, 2."""
    mag = rec.mag if dim == "9D" else None
    est = _run(rec.t, rec.gyr, rec.acc, mag, kind, acc_bias_unmodelled_std_m_s2=0.0)
    q, c, r = est.quat[keep], est.attitude_cov[keep], rec.quat[keep]
    if dim == "9D":
        return attitude_error(q, r), c, 3
    return tilt_error(q, rotation.rotate(rotation.conjugate(r), EZ)), c, 2


# the synthetic table's columns, in benchmarks/nees.py's order: 9D causal, 9D smoother, 6D tilt
# causal, 6D tilt smoother
SYN_MODES = (("causal", "9D"), ("offline", "9D"), ("causal", "6D"), ("offline", "6D"))


def consider_sweep(data: str | None, values: list[float], synthetic_seeds=(0, 1, 2, 3)) -> str:
    """NEES against `acc_bias_unmodelled_std_m_s2` = each of `values`, from one run per
    (recording, mode) with the term at 0 (it changes the reported covariance only): BROAD's mean
    over trials and per trial group (trials.json), its leave-one-group-out choice (the value
    minimising the mean |ln NEES| of the 4 modes on the other groups) and the held-out group's
    figures, and the synthetic scenarios' 4-seed means (benchmarks/nees.py's protocol)."""
    import json

    from benchmarks._broad_xval import BROAD_DIR, fold_of
    from benchmarks.nees import SCENARIOS
    from replay import synthetic
    from replay.broad import load_broad

    d = Path(data) if data else BROAD_DIR
    info = json.loads((d / "trials.json").read_text())["trials"]
    runs, group = {}, {}
    for f in sorted(d.glob("*.hdf5")):
        rec = load_broad(f)
        group[f.stem] = fold_of(info.get(f.stem, {}).get("groups", []))
        keep = rec.movement & np.all(np.isfinite(rec.quat), 1)
        for mode in MODES:
            runs[(f.stem, mode)] = _consider_free(rec, keep, *mode.split())
    nees = {
        (k, m, v): _nees_with(*runs[(k, m)][:2], runs[(k, m)][2], v)
        for k, m in runs
        for v in values
    }

    def mean4(trials, v):
        return [float(np.mean([nees[(t, m, v)] for t in trials])) for m in MODES]

    cell = lambda xs: " / ".join(_within(x) for x in xs)  # noqa: E731
    groups = sorted(set(group.values()))
    out = [
        "BROAD mean NEES per dof, causal 6D / offline 6D / causal 9D / offline 9D (bold: outside "
        "[0.5, 2]), against acc_bias_unmodelled_std_m_s2:\n",
        "| m/s² | all trials | " + " | ".join(groups) + " |",
        "| --- | --- | " + " | ".join("---" for _ in groups) + " |",
    ]
    for v in values:
        per = [cell(mean4([t for t in group if group[t] == g], v)) for g in groups]
        out.append(f"| {v:g} | {cell(mean4(list(group), v))} | " + " | ".join(per) + " |")
    out += ["\nLeave one group out (chosen on the others; the held-out group's figures):\n"]
    out += ["| held out | chosen m/s² | held-out NEES |", "| --- | --- | --- |"]
    for g in groups:
        train = [t for t in group if group[t] != g]
        best = min(values, key=lambda v: np.mean(np.abs(np.log(mean4(train, v)))))
        out.append(f"| {g} | {best:g} | {cell(mean4([t for t in group if group[t] == g], best))} |")
    out += [
        "\nSynthetic scenarios, 4-seed mean NEES per dof, 9D causal / 9D smoother / 6D tilt "
        "causal / 6D tilt smoother:\n",
        "| m/s² | " + " | ".join(SCENARIOS) + " |",
        "| --- | " + " | ".join("---" for _ in SCENARIOS) + " |",
    ]
    syn = {}
    for sc in SCENARIOS:
        for seed in synthetic_seeds:
            rec = synthetic.generate(sc, seed=seed, duration_s=60.0)
            keep = rec.t >= rec.t[0] + (rec.t[-1] - rec.t[0]) / 6
            for kind, dim in SYN_MODES:
                syn[(sc, seed, kind, dim)] = _consider_free(rec, keep, kind, dim)
    for v in values:
        cells = []
        for sc in SCENARIOS:
            ms = [
                np.mean([_nees_with(*syn[(sc, s, k, dm)], v) for s in synthetic_seeds])
                for k, dm in SYN_MODES
            ]
            cells.append(cell(ms))
        out.append(f"| {v:g} | " + " | ".join(cells) + " |")
    return "\n".join(out)
