"""The paper's Tab. 2 as printed, to compare Ruckig's resolved profiles against.

Tab. 2 is not self-consistent (MODEL.md §5): e.g. link 1 cannot reach 40 deg/s with
10 deg/s^2 in its 3 s ramp. The built-in ``paper`` plan keeps Tab. 2's start times, end
points and limits; these printed durations are only for comparison.
"""

TAB2_PRINTED: dict[str, dict[str, float]] = {
    # start/end of the movement [s], overclocking (acceleration) / braking time [s]
    "column": {"start_time_s": 1.0, "end_time_s": 7.0, "acceleration_s": 3.0, "braking_s": 3.0},
    "boom": {"start_time_s": 0.0, "end_time_s": 3.8, "acceleration_s": 1.0, "braking_s": 0.5},
    "handle": {"start_time_s": 3.0, "end_time_s": 7.3, "acceleration_s": 1.3, "braking_s": 1.3},
    "telescope": {"start_time_s": 2.0, "end_time_s": 8.0, "acceleration_s": 1.0, "braking_s": 1.0},
}
