"""Streams of IMU, magnetometer and truth messages put together into Recording chunks.

Logs store each sensor as its own message stream; a Recording needs the magnetometer (and the
truth) at every IMU stamp. The magnetometer is held from its latest message at or before each IMU
stamp (what a causal consumer had; NaN before the first), the truth only where its stamp equals the
IMU's. IMU samples wait until the other streams have passed their stamp, so a chunk is final when
it leaves; memory holds at most a few chunks whatever the log's length.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from drivers.batch import join_fields
from replay.recording import Recording


class Aligner:
    """Feed decoded batches with `add`; take finished chunks from `chunks()`; call `finish()`."""

    def __init__(self, streams: Iterable[str], samples: int, meta: dict) -> None:
        # "imu" always; "mag" and "truth" when the log has them.
        self._streams = set(streams) | {"imu"}
        self._samples = samples
        self._meta = meta
        self._t0: int | None = None
        self._imu: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._pending = 0
        self._latest = {name: np.iinfo(np.int64).min for name in self._streams - {"imu"}}
        # per stream other than "imu": [pieces (stamps, values) still needed, out of order?]
        self._parts = {name: [[], False] for name in ("mag", "truth")}
        self._held_mag = np.full(3, np.nan)  # the latest magnetometer value already passed

    def add(self, stream: str, t_ns: np.ndarray, values: np.ndarray, acc: np.ndarray | None = None):
        t_ns = np.asarray(t_ns, dtype=np.int64)
        if t_ns.size == 0:
            return
        if stream == "imu":
            self._imu.append((t_ns, values, acc))
            self._pending += t_ns.size
            return
        # Kept as pieces and joined once per chunk (`_held`): joining at every batch copied
        # what was pending again each time.
        pieces = self._parts[stream]
        if not pieces[1] and (
            (pieces[0] and pieces[0][-1][0][-1] > t_ns[0])
            or not bool(np.all(t_ns[1:] >= t_ns[:-1]))
        ):
            pieces[1] = True  # out of order: stable-sorted when joined
        pieces[0].append((t_ns, np.asarray(values, dtype=np.float64)))
        self._latest[stream] = max(self._latest[stream], int(t_ns.max()))

    def _held(self, stream: str) -> tuple[np.ndarray, np.ndarray]:
        """The `stream`'s pending (stamps, values), joined and in stamp order."""
        pieces, width = self._parts[stream], 3 if stream == "mag" else 4
        if len(pieces[0]) != 1:
            t = np.concatenate([p[0] for p in pieces[0]]) if pieces[0] else np.empty(0, np.int64)
            v = np.concatenate([p[1] for p in pieces[0]]) if pieces[0] else np.empty((0, width))
            pieces[0] = [(t, v)] if t.size else []  # no empty piece: `add` reads the last's end
        else:
            t, v = pieces[0][0]
        if pieces[1]:  # a stable sort: equal stamps keep the log's order
            order = np.argsort(t, kind="stable")
            t, v = t[order], v[order]
            pieces[0], pieces[1] = [(t, v)], False
        return t, v

    def _keep(self, stream: str, t: np.ndarray, v: np.ndarray) -> None:
        self._parts[stream] = [[(t, v)] if t.size else [], False]

    def chunks(self, final: bool = False) -> Iterator[Recording]:
        """Chunks whose every sample the other streams have passed (all of them when `final`)."""
        while self._pending and (final or self._pending >= self._samples):
            t, gyr, acc = self._take_imu()
            horizon = min(self._latest.values(), default=np.iinfo(np.int64).max)
            # A backlog far beyond a chunk means a stream went quiet: stop waiting for it.
            if not final and self._pending + t.size < 16 * self._samples:
                keep = t <= horizon
                if not np.all(keep):
                    cut = int(np.argmin(keep))
                    self._push_back(t[cut:], gyr[cut:], acc[cut:])
                    t, gyr, acc = t[:cut], gyr[:cut], acc[:cut]
                    if t.size == 0:
                        return
            yield self._build(t, gyr, acc)
            if not final and self._pending < self._samples:
                return

    def _take_imu(self):
        t = np.concatenate([b[0] for b in self._imu])
        gyr = np.concatenate([b[1] for b in self._imu])
        acc = np.concatenate([b[2] for b in self._imu])
        self._imu, self._pending = [], 0
        # Kept in the log's order, not sorted by stamp: a clock that steps back must reach the
        # checks (which stop with the sample's index), not be hidden by interleaving two periods.
        if t.size > self._samples:
            self._push_back(t[self._samples :], gyr[self._samples :], acc[self._samples :])
            t, gyr, acc = t[: self._samples], gyr[: self._samples], acc[: self._samples]
        return t, gyr, acc

    def _push_back(self, t, gyr, acc) -> None:
        self._imu.insert(0, (t, gyr, acc))
        self._pending += t.size

    def _build(self, t: np.ndarray, gyr: np.ndarray, acc: np.ndarray) -> Recording:
        if self._t0 is None:
            self._t0 = int(t[0])
        mag = None
        if "mag" in self._streams:
            mt, mv = self._held("mag")
            idx = np.searchsorted(mt, t, side="right") - 1
            mag = np.where(
                (idx >= 0)[:, None],
                mv[np.clip(idx, 0, None)] if mt.size else np.nan,
                self._held_mag,
            )
            if mt.size:
                used = max(int(idx[-1]), -1)
                if used >= 0:
                    self._held_mag = mv[used].copy()
                # Keep from the last value used on: it is held for the next samples.
                self._keep("mag", mt[max(used, 0) :], mv[max(used, 0) :])
        quat = None
        if "truth" in self._streams:
            qt, qv = self._held("truth")
            quat = np.full((t.size, 4), np.nan)
            if qt.size:
                idx = np.clip(np.searchsorted(qt, t), 0, qt.size - 1)
                hit = qt[idx] == t
                quat[hit] = qv[idx[hit]]
                later = qt > t[-1]
                self._keep("truth", qt[later], qv[later])
        meta = dict(self._meta, t_ns=t, t0_ns=self._t0)
        return Recording(
            t=(t - self._t0).astype(np.float64) / 1e9,
            gyr=gyr,
            acc=acc,
            mag=mag,
            quat=quat,
            rate_hz=rate_hz_of(t),
            meta=meta,
        )


def rate_hz_of(t_ns: np.ndarray) -> float:
    """The sample rate, Hz, of int64 ns stamps: from their median spacing (NaN for one sample)."""
    dt = np.diff(t_ns)
    return float(1e9 / np.median(dt)) if dt.size else float("nan")


PER_SAMPLE = (
    "t",
    "gyr",
    "acc",
    "mag",
    "quat",
    "gyro_bias",
    "movement",
)  # Recording's (N, ...) fields


def concat(chunks: Iterable[Recording]) -> Recording:
    """One Recording from consecutive chunks of one log."""
    chunks = list(chunks)
    if not chunks:
        raise ValueError("no samples")
    first = chunks[0]
    joined = join_fields(chunks, PER_SAMPLE)
    meta = dict(first.meta)
    if "t_ns" in meta:
        meta["t_ns"] = np.concatenate([c.meta["t_ns"] for c in chunks])
    dt = np.diff(joined["t"])
    rates = {c.rate_hz for c in chunks}
    nominal = first.rate_hz if len(rates) == 1 and np.isfinite(first.rate_hz) else None
    return Recording(
        **joined,
        rate_hz=nominal or (float(1.0 / np.median(dt)) if dt.size else first.rate_hz),
        meta=meta,
    )


def chunks_of(rec: Recording, samples: int) -> Iterator[Recording]:
    """A whole recording as consecutive chunks of up to `samples` (readers that parse whole)."""
    from dataclasses import replace

    for i in range(0, len(rec), samples):
        s = slice(i, i + samples)
        cut = {k: None if getattr(rec, k) is None else getattr(rec, k)[s] for k in PER_SAMPLE}
        meta = dict(rec.meta)
        if "t_ns" in meta:
            meta["t_ns"] = meta["t_ns"][s]
        yield replace(rec, **cut, meta=meta)


# ENU from NED: (north, east, down) are ENU's (y, x, -z), a half turn about (x + y) / √2.
ENU_FROM_NED = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])


def enu_from_ned(q: np.ndarray) -> np.ndarray:
    """(N, 4) body-to-NED quaternions [w, x, y, z] as body-to-ENU (the body frame unchanged)."""
    from estimator import rotation

    return rotation.multiply(ENU_FROM_NED, q)


def held(t_src: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """v's latest sample at or before each t (NaN before the first): what a causal filter had.
    t_src (M,) sorted, v (M, k), t (N,) in the same unit."""
    idx = np.searchsorted(t_src, t, side="right") - 1
    out = np.full((t.size, v.shape[1]), np.nan)
    ok = idx >= 0
    out[ok] = v[idx[ok]]
    return out


def interp(t_src: np.ndarray, v: np.ndarray, t: np.ndarray) -> np.ndarray:
    """v (M, k) linearly interpolated onto t (N,) (held at the ends)."""
    return np.column_stack([np.interp(t, t_src, v[:, k]) for k in range(v.shape[1])])


def slerp_onto(t_src: np.ndarray, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Quaternions q (M, 4) at t_src slerped onto t (N,); NaN outside t_src's span."""
    from estimator import rotation

    order = np.argsort(t_src, kind="stable")
    ta, q = t_src[order], q[order]
    out = np.full((t.size, 4), np.nan)
    if ta.size < 2:
        return out
    inside = (t >= ta[0]) & (t <= ta[-1])
    j = np.clip(np.searchsorted(ta, t[inside], side="right") - 1, 0, ta.size - 2)
    span = (ta[j + 1] - ta[j]).astype(np.float64)
    u = np.where(span > 0, (t[inside] - ta[j]) / np.where(span > 0, span, 1.0), 0.0)
    out[inside] = rotation.slerp(q[j], q[j + 1], u)
    return out
