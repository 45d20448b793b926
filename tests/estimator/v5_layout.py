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


def v5_vector(fields: dict) -> np.ndarray:
    """The saved `fields` of a version 6 state laid out as version 5 saved them."""
    return np.concatenate([np.ravel(np.asarray(fields[n], float)) for n, _ in L.V5_LAYOUT])
