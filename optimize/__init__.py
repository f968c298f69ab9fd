"""Pre-tension and link timing that minimise the peak rope tension within the margins.

Depends on ``model`` and ``trajectories``; nothing depends on it but the application.
Its names are imported on first use (the optimiser's imports cost start-up time that a
simulation does not need).
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "InfeasibleSiteError": "nlp", "Optimum": "nlp", "export_plan": "nlp",
    "optimize_site": "nlp", "peak_limit_kN": "nlp",
    "Site": "site", "anchor_capacity_kN": "site", "baseline_site": "site",
    "load_site": "site",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE})
