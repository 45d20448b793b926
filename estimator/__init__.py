"""Pure maths, no I/O: rotations, interpolation, the orientation filter and smoother, calibration models.

May import NumPy and numba only; never `drivers`, `replay` or `service`.
"""

from ._jit_cache import refresh as refresh_kernel_cache

refresh_kernel_cache()  # before any compiled kernel is imported

from ._estimate import FilterFlag, OrientationEstimate  # noqa: E402
from .filter import OrientationFilter  # noqa: E402
from .params import FilterParams  # noqa: E402
from .smoother import smooth  # noqa: E402

__all__ = [
    "FilterFlag",
    "FilterParams",
    "OrientationEstimate",
    "OrientationFilter",
    "refresh_kernel_cache",
    "smooth",
]
