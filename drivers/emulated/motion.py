"""The motion an emulated chip measures: arrays of (t, gyr, acc, mag), interpolated at its ticks."""

from __future__ import annotations

import numpy as np

from drivers.units import G

__all__ = ["Motion"]


class Motion:
    """A known motion in the sensor's own frame.

    Args:
        t: (N,) float64 s, increasing; t = 0 is simulated clock time 0.
        gyr: (N, 3) rad/s.
        acc: (N, 3) m/s², specific force.
        mag: (N, 3) µT, or None (an emulated magnetometer then reads zero).
        temp_c: °C, a constant or (N,) array.
        wrap: past the end, start again from the beginning (True) or hold the last value.
    """

    def __init__(self, t, gyr, acc, mag=None, temp_c=25.0, wrap: bool = True) -> None:
        self.t = np.asarray(t, dtype=np.float64)
        n = self.t.shape[0]
        self.gyr = np.asarray(gyr, dtype=np.float64).reshape(n, 3)
        self.acc = np.asarray(acc, dtype=np.float64).reshape(n, 3)
        self.mag = None if mag is None else np.asarray(mag, dtype=np.float64).reshape(n, 3)
        self.temp_c = np.broadcast_to(np.asarray(temp_c, dtype=np.float64), (n,)).copy()
        self.wrap = wrap
        self._span = float(self.t[-1] - self.t[0]) if n > 1 else 0.0
        # One (N, 10) table, so sampling is one interpolation pass per column.
        mag_cols = self.mag if self.mag is not None else np.zeros((n, 3))
        self._table = np.hstack([self.gyr, self.acc, mag_cols, self.temp_c[:, None]])

    @classmethod
    def still(
        cls,
        gyr=(0.0, 0.0, 0.0),
        acc=(0.0, 0.0, G),
        mag=(20.0, 0.0, -40.0),
        temp_c: float = 25.0,
    ) -> Motion:
        """A constant reading (level and still by default)."""
        return cls([0.0, 1.0], [gyr, gyr], [acc, acc], [mag, mag], temp_c)

    @classmethod
    def from_recording(cls, rec, wrap: bool = True) -> Motion:
        """From anything with t, gyr, acc and mag attributes (e.g. replay's Recording)."""
        return cls(rec.t - rec.t[0], rec.gyr, rec.acc, getattr(rec, "mag", None), wrap=wrap)

    def sample(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(gyr, acc, mag, temp_c) at `times_s`: (K, 3), (K, 3), (K, 3), (K,)."""
        tt = np.asarray(times_s, dtype=np.float64)
        if self._span > 0 and self.wrap:
            tt = self.t[0] + np.mod(tt - self.t[0], self._span)
        if self.t.shape[0] == 1:
            out = np.repeat(self._table, tt.shape[0], axis=0)
        else:
            # np.interp per column, done once for all ten: the chip samples a few ticks per
            # register read, so ten calls' overhead was most of a simulated daemon's CPU.
            # Outside the table the end values hold, as np.interp's do.
            i = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, self.t.shape[0] - 2)
            t0 = self.t[i]
            w = np.clip((tt - t0) / (self.t[i + 1] - t0), 0.0, 1.0)[:, None]
            a = self._table[i]
            out = a + w * (self._table[i + 1] - a)
        return out[:, 0:3], out[:, 3:6], out[:, 6:9], out[:, 9]
