"""Version 5's flat state vector, written from today's saved fields, for the migration tests."""

from __future__ import annotations

import numpy as np

from estimator import _layout as L


def v5_offset(name: str) -> int:
    """Where field `name` started in version 5's vector."""
    at = 0
    for n, width in L.V5_LAYOUT:
        if n == name:
            return at
        at += width
    raise KeyError(name)


OLD_STATES = [*range(L.X_M), *range(L.X_BA, L.NX)]  # the states before the misalignment's


def old_block(cov: np.ndarray) -> np.ndarray:
    """The (13, 13) part of a (16, 16) covariance over the states version 5 had."""
    return np.asarray(cov)[np.ix_(OLD_STATES, OLD_STATES)]


def v5_vector(fields: dict) -> np.ndarray:
    """The saved `fields` of a version 6 state laid out as version 5 saved them (its covariance
    over the states version 5 had)."""
    f = dict(fields)
    f["covariance"] = old_block(np.reshape(fields["covariance"], (L.NX, L.NX)))
    return np.concatenate([np.ravel(np.asarray(f[n], float)) for n, _ in L.V5_LAYOUT])
