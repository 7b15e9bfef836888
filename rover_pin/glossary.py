"""One name per quantity: the canonical name, symbol, unit, sign and frame of what rover-pin's contracts report.

Frames (defined once in :mod:`rover_pin.model`): **world** (x forward at the start, y left, z up; gravity -z),
**chassis** (the URDF root link's frame, REP 103), **wheel contact** (t along the rolling direction in the tangent
plane, l the wheel axis projected on it, n out of the ground). A name ending in ``_mean_*`` is the mean over the
summary window of the quantity without it. ``deprecated`` lists other names of the same quantity that contracts
still carry (contracts never drop a field); new code reads the canonical one.

``rover-pin glossary [--json]`` prints this table; the README's glossary is the same.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Quantity:
    name: str
    symbol: str
    unit: str
    sign: str
    frame: str
    meaning: str
    deprecated: tuple = ()


GLOSSARY = (
    Quantity("normal_N", "N, λ_n", "N", "> 0 pushes the wheel out of the ground", "wheel contact (n)",
             "normal reaction of the terrain on a wheel"),
    Quantity("tangential_N", "T, λ_t", "N", "> 0 pushes the wheel forward", "wheel contact (t)",
             "tangential reaction of the terrain on a wheel (observative); in 3-D the longitudinal one",
             ("longitudinal_N",)),
    Quantity("lateral_N", "λ_l", "N", "> 0 toward the rover's left", "wheel contact (l)",
             "lateral reaction of the terrain on a wheel (3-D)"),
    Quantity("friction_ratio", "|λ_t| / λ_n", "-", ">= 0; null where the wheel would lift", "wheel contact",
             "friction the terrain must supply: sqrt(long^2 + lat^2) / normal (the paper's mobility indicator)"),
    Quantity("drive_torque_Nm", "τ", "N·m", "> 0 drives the rover forward", "wheel axis",
             "drive torque on a wheel"),
    Quantity("min_required_friction", "μ*", "-", ">= 0", "wheel contact",
             "Thueer's minimum friction requirement: the smallest friction coefficient at which the motion is "
             "possible under the best wheel torques (every reaction in its exact Coulomb cone)"),
    Quantity("optimal_drive_torque_Nm", "τ*", "N·m", "about the wheel's URDF axis", "wheel axis",
             "a wheel's drive torque under the best torques (at rest: its holding torque)"),
    Quantity("optimal_friction_ratio", "|λ*_t| / λ*_n", "-", ">= 0; null where the wheel is lifted", "wheel contact",
             "a wheel's friction ratio under the best torques (min_required_friction at the binding wheels)"),
    Quantity("optimal_force_in_world_N", "λ*", "N", "the ground's force on the wheel", "world",
             "a wheel's reaction under the best torques"),
    Quantity("stop_torque_Nm", "τ_stop", "N·m", "in the joint coordinate's sense: <= 0 at an upper stop, >= 0 at a "
             "lower (a stop only pushes)", "joint axis",
             "the torque a joint's stop gives it where the rest pose leans on the stop (joint_stops; "
             "optimal_stop_torques_Nm: the same under the best torques)"),
    Quantity("limit_rad", "q_lim", "rad", "the joint's URDF lower or upper limit", "joint axis",
             "the limit of a joint on its stop (joint_stops)"),
    Quantity("camber_deg", "γ", "deg", "> 0 the wheel's top leans outward", "chassis (about x)",
             "tilt of a wheel's plane from vertical, from its joint axis"),
    Quantity("toe_deg", "", "deg", "> 0 toe-in: the wheel's front toward the centreline", "chassis (about z)",
             "turn of a wheel's plane from the chassis x axis, from its joint axis"),
    Quantity("total_torque_Nm", "Στ", "N·m", "> 0 forward", "wheel axes", "sum of the drive torques"),
    Quantity("traction_N", "F_t", "N", "> 0 forward", "wheel contact (t)", "soil thrust on a wheel (predictive)"),
    Quantity("compaction_resistance_N", "R_c", "N", "> 0 resists forward motion", "wheel contact (t)",
             "soil compaction resistance on a wheel (predictive)"),
    Quantity("drawbar_pull_N", "F_u = F_t - R_c", "N", "> 0 pulls forward", "wheel contact (t)",
             "net soil force along the rolling direction on a wheel (predictive); the window mean is "
             "drawbar_pull_mean_N", ("tangential_mean_N (simulate: the window mean, beside drawbar_pull_mean_N)",
                                     "predictive_tangential_N (study)", "JOINT_DP_N (CSV, MAT)")),
    Quantity("drawbar_load_N", "D", "N", "> 0 pulls the chassis backward (-x)", "world",
             "external drawbar load given to the simulation (not a soil force)"),
    Quantity("resisting_torque_Nm", "T_r", "N·m", "> 0 resists the wheel's rotation", "wheel axis",
             "soil's resisting torque on a wheel"),
    Quantity("sinkage_m", "z", "m", ">= 0 into the soil", "wheel contact (n)",
             "wheel sinkage below the undisturbed surface (in a rut too)"),
    Quantity("slip_distance_m", "s_slip", "m", ">= 0; null: not recorded (batched runs)", "wheel contact",
             "a wheel's total slip distance over a run (Thueer et al., the paper's [23]): the integral of the speed "
             "at which its rim slides over the ground, sqrt((r ω - v_t)^2 + v_l^2) dt; 0 in pure rolling"),
    Quantity("rolling_violation_mean_m_s", "ē", "m/s", ">= 0; null: not recorded", "wheel contact",
             "the average violation of pure rolling among all wheels (Thueer et al.): the rims' slide speed "
             "averaged over the run and over the wheels (the mean slip distance over the duration)"),
    Quantity("rut_depth_m", "z_s", "m", ">= 0 below the undisturbed surface", "wheel contact (n)",
             "depth of the rut's surface a following wheel ran on (0: virgin soil; multi-pass)"),
    Quantity("sinkage_in_rut_m", "z - z_s", "m", ">= 0 into the rut", "wheel contact (n)",
             "a following wheel's sinkage below the rut's surface (multi-pass)"),
    Quantity("prior_pass_N", "W_0", "N", "> 0; null: none", "world (vertical)",
             "load of the leading wheel whose rut the wheel runs in (multi-pass)"),
    Quantity("reload_modulus_Pa_m", "K_e", "Pa/m", "> 0", "wheel contact (n)",
             "slope of the soil's elastic unloading and reloading line in a rut (multi-pass)"),
    Quantity("slip", "i", "-", "> 0 driving (1 - v / (r ω)), < 0 skid (r ω / v - 1)", "wheel",
             "longitudinal slip ratio; slip_mean is its window mean"),
    Quantity("slip_angle_mean_deg", "β", "deg", "> 0 the wheel moves to its left", "wheel contact",
             "angle between the wheel's heading and its velocity (3-D), window mean"),
    Quantity("load_N", "W", "N", "> 0 downward on the wheel", "world", "vertical load on a single wheel"),
    Quantity("theta1_rad", "θ_1", "rad", "> 0 ahead of the bottom", "wheel",
             "entry angle of the contact arc (single wheel); theta2_rad the exit angle"),
    Quantity("accel_m_s2", "a", "m/s^2", "> 0 speeding up forward", "along the terrain, forward",
             "forward acceleration of the COM along the terrain"),
    Quantity("speed_m_s", "v", "m/s", "> 0 forward", "along the terrain, forward", "forward speed of the COM"),
    Quantity("slope_deg", "s", "deg", "> 0 uphill", "world", "terrain slope (on a profile, the mean contact angle)"),
    Quantity("contact_angle_rad", "", "rad", "> 0 uphill", "world", "terrain angle at a wheel's contact"),
    Quantity("heading_deg", "ψ", "deg", "> 0 counter-clockwise seen from above; 0 faces uphill", "world",
             "yaw of the chassis x axis about world z"),
    Quantity("x_m", "x", "m", "> 0 forward", "world (planar: along the terrain's x)",
             "abscissa: of the chassis root, or a wheel's contact point (3-D: world x; see x_in_chassis_m)"),
    Quantity("x_in_chassis_m", "", "m", "> 0 forward", "chassis",
             "a wheel's contact point along the chassis x axis (an axle's: its wheels' mean)"),
    Quantity("y_in_chassis_m", "", "m", "> 0 left", "chassis", "a wheel's contact point along the chassis y axis"),
    Quantity("gap_m", "", "m", ">= 0; 0 when in contact", "wheel contact (n)",
             "a lifted wheel's rim height above the terrain (3-D, unilateral contact); in_contact says whether the "
             "wheel is in the stance"),
    Quantity("geometry_mismatch_m", "", "m", ">= 0", "wheel contact (n)",
             "largest gap left between a wheel's rim and the terrain after settling (CAD round-off)"),
    Quantity("total_mass_kg", "M", "kg", "> 0", "", "mass of the whole rover"),
    Quantity("radius_m", "r", "m", "> 0", "", "wheel radius; width_m its width b, lug_height_m its grousers' height"),
    Quantity("force_in_world_N", "", "N", "the ground's force on the wheel", "world",
             "a wheel's reaction as a vector (3-D), at contact_point_in_world_m"),
    Quantity("com_in_world_m", "", "m", "a position (x, y, z)", "world", "the rover's centre of mass; gravity_in_world_m_s2 is g"),
    Quantity("chassis_pitch_accel_rad_s2", "", "rad/s^2", "> 0 nose down", "chassis",
             "first-instant pitch acceleration (nonzero only where the wheels do not hold the chassis); "
             "passive_joint_accelerations_rad_s2 the same for the passive joints"),
    Quantity("coupling_torques_Nm", "", "N·m", "about the follower joint's axis", "joint axes", "multipliers of the <mimic> couplings"),
    Quantity("steering_deg", "δ", "deg", "> 0 turns left", "chassis", "steering joints' angles"),
    Quantity("min_normal_N", "", "N", "> 0 out of the ground", "wheel contact (n)", "smallest normal reaction over the wheels"),
    Quantity("front_rear_normal_difference_N", "", "N", "> 0 the front carries more", "",
             "front axle normal load minus rear axle normal load"),
    Quantity("observative_tangential_sum_N", "ΣT", "N", "> 0 forward", "wheel contact (t)",
             "sum over the wheels of the observative tangential reactions at the run's mean acceleration; "
             "predictive_tangential_sum_N the sum of the predictive drawbar_pull_mean_N; observative_lateral_sum_N "
             "and predictive_lateral_sum_N the lateral ones (3-D)"),
    Quantity("yaw_rate_mean_deg_s", "", "deg/s", "> 0 counter-clockwise seen from above", "world",
             "mean yaw rate over the window; heading_start_deg the yaw at the start"),
    Quantity("normal_load_spread_N", "", "N", ">= 0", "", "max - min of the per-axle normal loads"),
    Quantity("com_shift_equal_loads_m", "", "m", "> 0 forward", "chassis",
             "shift of the chassis link's COM that equalises the axle loads (the body the COM-shift option and the COM study move); "
             "total_com_shift_equal_loads_m is the rover COM's"),
    Quantity("stability_margin_m", "", "m", "> 0 inside the support polygon", "horizontal at rest",
             "COM's distance to the nearest support edge, in the plane normal to gravity minus the COM's "
             "acceleration; stability_margin_in_ground_plane_m is the same in the ground's plane"),
    Quantity("tip_over_margin_deg", "", "deg", "> 0 while the COM is over the support polygon", "about a support edge",
             "smallest rotation about an edge of the support polygon that brings the COM (along gravity minus its "
             "acceleration) over it: atan(b / h) - slope for a COM at height h and b from the downhill edge"),
    Quantity("max_slope_deg", "", "deg", ">= 0", "world", "largest slope before a wheel lifts (or slips, given a friction coefficient mu)"),
    Quantity("static_sinkage_m", "z_i", "m", ">= 0 into the soil", "wheel contact (n)",
             "a wheel's sinkage at rest under its normal load on a soil (3-D analysis with a soil; the secant "
             "stiffness N_i / z_i resolves what the rigid model leaves open)"),
    Quantity("wheel_lift_slope_deg", "", "deg", ">= 0", "world",
             "slope at which the first wheel's normal load reaches zero (equal stiffness); the rover still stands "
             "on the others"),
    Quantity("tip_over_slope_deg", "", "deg", ">= wheel_lift_slope_deg", "world",
             "slope at which the COM, projected along gravity, leaves the support polygon (unilateral contact): "
             "the rover tips over the edge tip_over_edge; null for rovers with passive joints"),
    Quantity("kkt_residual", "", "-", ">= 0", "", "relative residual ||K x - r|| / ||r|| of the KKT solve"),
    Quantity("lateral_drift_m", "", "m", "> 0 toward the initial left", "world (the start's heading)",
             "COM displacement across the initial heading over the run; travel_m along it"),
    Quantity("drift_per_m", "", "-", "> 0 toward the left", "world (the start's heading)",
             "lateral over forward displacement in the summary window"),
    Quantity("yaw_change_deg", "", "deg", "> 0 counter-clockwise seen from above", "world",
             "change of the chassis yaw over the run"),
)
"""The quantities, canonical names first."""


def by_name() -> dict:
    """{canonical name: Quantity}."""
    return {q.name: q for q in GLOSSARY}


FRAMES = ("world: x forward at the start, y left, z up, gravity -z; chassis: the URDF root link's frame (REP 103); "
          "wheel contact: t along the rolling direction in the tangent plane, l the wheel axis projected on it, n out "
          "of the ground")
"""The frames the entries name (as the module docstring and :mod:`rover_pin.model` define them)."""


def as_json() -> dict:
    """The glossary as JSON: {"frames", "quantities": [{name, symbol, unit, sign, frame, meaning, deprecated}]}."""
    return {"frames": FRAMES, "quantities": [asdict(q) | {"deprecated": list(q.deprecated)} for q in GLOSSARY]}
