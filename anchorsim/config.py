"""What a command runs, read from one config or site file (one language, read once).

A config file is a site file: the machine's parameter tables, and optionally the site
tables ``[requirements]``, ``[task]`` (plan, cycle and settling time, rules), ``[optimize]``
and ``[links]``. ``simulate``, ``modes``, ``sweep`` and ``envelope`` take from it the machine,
the plan, the horizon and the requirements; ``optimize`` takes the whole site
(``optimize.load_site``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from anchorsim.model.judge import Requirements
from anchorsim.model.parameters import ParameterSet, builtin_names, load_parameters
from anchorsim.optimize.site import load_site
from anchorsim.trajectories import MotionPlan

DEFAULT_PLAN = "paper"


@dataclass(frozen=True)
class RunConfig:
    """The inputs of a run a config file (or a built-in set's name) names.

    Attributes
    ----------
    params : ParameterSet
    plan : MotionPlan | str
        The task's plan, or a built-in plan's name.
    duration_s : float | None
        The task's horizon (cycle plus settling time, as the optimiser judges it), or None
        (the plan's own duration).
    requirements : Requirements
        The file's ``[requirements]``, else the defaults.
    cycles, pause_s : int or None, float or None
        The task's ``cycles`` and ``pause_s`` (``simulate --cycles``), if it gives them.
    """

    params: ParameterSet
    plan: MotionPlan | str = DEFAULT_PLAN
    duration_s: float | None = None
    requirements: Requirements = field(default_factory=Requirements)
    cycles: int | None = None
    pause_s: float | None = None


def load_run_config(config: str | Path | None) -> RunConfig:
    """The run ``config`` names: a built-in parameter set or a TOML file (``None``: the
    paper's set), validated as a site (errors name the file and the place)."""
    if not is_config_file(config):
        return RunConfig(load_parameters(config))
    site = load_site(Path(str(config)))
    has_task = site.has_task
    return RunConfig(site.params, site.baseline if has_task else DEFAULT_PLAN,
                     site.cycle_time + site.settle_time if has_task else None,
                     site.requirements, site.cycles, site.pause_s)


def is_config_file(config: str | Path | None) -> bool:
    """Whether ``config`` names a config file (whatever its name ends in), not a built-in
    parameter set: a file's meaning does not depend on how it is named."""
    return (config is not None and str(config) not in builtin_names()
            and Path(str(config)).is_file())


__all__ = ["RunConfig", "load_run_config"]
