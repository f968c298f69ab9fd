"""anchorsim: dynamics and optimisation of winch-assisted harvesters on steep slopes.

The application layer: command line, result files and the public API. The physics lives
in ``model``, the crane motion in ``trajectories``, the optimiser in ``optimize``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("anchorsim")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
