"""anchorsim: dynamics and optimisation of winch-assisted harvesters on steep slopes.

The public Python API (the command line is a thin layer over it)::

    import anchorsim
    res = anchorsim.simulate(config="paper-fit", slope_percent=70)
    res.summary()["rope_tension_kN"], res.plot()
    sw = anchorsim.sweep({"slope_percent": "50:100:10"}, config="paper-fit")
    sw.table, sw.knees, sw.plot()
    opt = anchorsim.optimize(site="examples/site.toml", mode="pretension")
    opt.record["pretension_kN"], opt.plot()

Units: SI inside; parameter names carry their unit (``pretension_kN``, ``slope_percent``).
The physics lives in ``anchorsim.model``, the crane motion in ``anchorsim.trajectories``,
the optimiser in ``anchorsim.optimize`` (folders ``model/``, ``trajectories/`` and
``optimize/`` of the repository).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("anchorsim")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

# The subpackage first: its first import binds ``anchorsim.optimize`` to the module, which
# would replace the function below (``anchorsim.optimize(...)`` then failing on a second
# call); imported once here, the function keeps the name.
from . import optimize as _optimize_package  # noqa: F401  (isort: skip)
from .api import optimize, simulate, sweep

__all__ = ["__version__", "optimize", "simulate", "sweep"]
