"""Pre-tension and link timing that minimise the peak rope tension within the margins.

Depends on ``model`` and ``trajectories``; nothing depends on it but the application.
"""

from .nlp import InfeasibleSiteError, Optimum, export_plan, optimize_site, peak_limit_kN
from .site import Site, anchor_capacity_kN, baseline_site, load_site

__all__ = ["InfeasibleSiteError", "Optimum", "Site", "anchor_capacity_kN", "baseline_site",
           "export_plan", "load_site", "optimize_site", "peak_limit_kN"]
