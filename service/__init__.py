"""The daemon and the `orient` command line: config, pipeline wiring, publishers, recording, systemd.

May import `estimator`, `drivers` and `replay`.
"""

# The one place the package's version is written: pyproject.toml reads it from here (setuptools'
# `attr:`), `orient --version` prints it.
__version__ = "0.1.0"
