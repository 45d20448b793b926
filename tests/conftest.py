"""Shared test settings."""

from hypothesis import settings

# The first call of a compiled kernel includes numba's compile (or cache load): no per-example deadline.
settings.register_profile("orient", deadline=None, print_blob=True)
settings.load_profile("orient")


def pytest_configure(config):
    """Compile the filter's kernels into numba's disk cache once, before any test process starts.

    On a fresh clone every pytest-xdist worker, and every daemon the tests start, would otherwise
    compile them at once (about 16 s of CPU each on this 2-core machine), and that contention
    stalls the real-time daemon tests. Only the controlling process does it (workers carry
    `workerinput`); afterwards everyone loads the cache.
    """
    if hasattr(config, "workerinput"):
        return
    import numpy as np

    from estimator import OrientationFilter, smooth

    t = np.arange(200) / 100.0
    gyr = np.zeros((200, 3))
    acc = np.tile([0.0, 0.0, 9.81], (200, 1))
    mag = np.tile([20.0, 0.0, -40.0], (200, 1))
    OrientationFilter().update(t, gyr, acc, mag)
    smooth(t, gyr, acc, mag)
