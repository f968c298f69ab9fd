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

# The subpackage first: its first import binds ``anchorsim.optimize`` to the module; the
# name is then freed for the function (found by ``__getattr__``), and a later import of a
# submodule does not bind it again. The API is imported on first use: a simulation's
# process does not pay for pandas and the optimiser (issue 21, start-up).
from . import optimize as _optimize_package  # noqa: F401  (isort: skip)

del optimize  # noqa: F821  (bound by the import above)

__all__ = ["__version__", "optimize", "simulate", "sweep"]
_API = ("optimize", "simulate", "sweep")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version  # 0.04 s: when asked

    try:
        return version("anchorsim")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0+unknown"


def __getattr__(name: str) -> object:
    if name == "__version__":
        value: object = _version()
    elif name in _API:
        from . import api

        value = getattr(api, name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_API, "__version__"})
