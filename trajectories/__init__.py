"""Manipulator motion plans: Ruckig rest-to-rest link profiles and crane kinematics.

Knows nothing of the dynamics model or the optimiser.
"""

from .errors import PlanError
from .kinematics import CraneGeometry, head_kinematics, head_kinematics_function, head_position
from .limits import DriveLimits, check_within, crane_limits
from .links import LINK_BY_NAME, LINK_NAMES, LINKS, LinkInfo, LinkMotion
from .plan import MotionPlan, PlanSamples, mirrored
from .planfile import (
    BUILTIN_PLANS,
    dumps_plan,
    load_plan,
    plan_from_dict,
    plan_to_dict,
    read_plan_file,
    setpoints_frame,
)
from .profile import LinkProfile, compute_profile

__all__ = [
    "BUILTIN_PLANS",
    "LINKS",
    "LINK_BY_NAME",
    "LINK_NAMES",
    "CraneGeometry",
    "DriveLimits",
    "LinkInfo",
    "LinkMotion",
    "LinkProfile",
    "MotionPlan",
    "PlanError",
    "PlanSamples",
    "check_within",
    "compute_profile",
    "crane_limits",
    "dumps_plan",
    "head_kinematics",
    "head_kinematics_function",
    "head_position",
    "load_plan",
    "mirrored",
    "plan_from_dict",
    "plan_to_dict",
    "read_plan_file",
    "setpoints_frame",
]
