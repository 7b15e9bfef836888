"""A run's time series as named columns: for CSV, MATLAB (.mat) and plots.

The configuration layout (``Run.coordinates``, stored in the run file) names every slot of q and v:

* planar root (PX·PZ·RY): ``x_m``, ``z_m`` [m] of the chassis origin in the world frame, ``pitch_rad`` about world
  +y (REP 103: > 0 nose down); velocities ``x_rate_m_s``, ``z_rate_m_s``, ``pitch_rate_rad_s`` are their rates;
* free-flyer root (3-D): ``x_m``, ``y_m``, ``z_m`` in the world frame, the chassis attitude as ``roll_rad``,
  ``pitch_rad``, ``yaw_rad`` (REP 103 fixed-axis X-Y-Z, R = Rz(yaw) Ry(pitch) Rx(roll)) and the quaternion
  ``qx, qy, qz, qw``; velocities ``vx_chassis_m_s``.. and ``wx_chassis_rad_s``.. are Pinocchio's, in the chassis
  frame;
* every other joint: its angle ``JOINT_rad`` (continuous joints, stored as cos/sin, are unwrapped over the run) or
  position ``JOINT_m``, and its rate ``JOINT_rad_s`` or ``JOINT_m_s``.

Per wheel (frames and signs of :class:`.simulate.Run`): ``JOINT_slip``, ``JOINT_sinkage_m``, ``JOINT_Ft_N``,
``JOINT_Rc_N``, ``JOINT_DP_N`` (F_t - R_c), ``JOINT_Fn_N``, ``JOINT_Tr_Nm``, ``JOINT_drive_torque_Nm``; 3-D runs add
``JOINT_Fy_N`` and ``JOINT_slip_angle_deg`` and the COM ``com_x_m, com_y_m, com_z_m`` in the world frame. The
forces appear once more under their glossary names (:data:`CANONICAL_WHEEL_COLUMNS`): ``JOINT_traction_N``,
``JOINT_compaction_resistance_N``, ``JOINT_drawbar_pull_N``, ``JOINT_normal_N``, ``JOINT_resisting_torque_Nm`` (and
``JOINT_lateral_N``).
"""

from __future__ import annotations

import re

import numpy as np

WHEEL_COLUMNS = (("slip", "slip"), ("sinkage_m", "sinkage_m"), ("traction_N", "Ft_N"),
                 ("compaction_resistance_N", "Rc_N"), ("drawbar_pull_N", "DP_N"), ("normal_N", "Fn_N"),
                 ("resisting_torque_Nm", "Tr_Nm"), ("drive_torque_Nm", "drive_torque_Nm"))
SPATIAL_WHEEL_COLUMNS = (("lateral_N", "Fy_N"), ("slip_angle_deg", "slip_angle_deg"))
CANONICAL_WHEEL_COLUMNS = (("traction_N", "traction_N"), ("compaction_resistance_N", "compaction_resistance_N"),
                           ("drawbar_pull_N", "drawbar_pull_N"), ("normal_N", "normal_N"),
                           ("resisting_torque_Nm", "resisting_torque_Nm"))
"""The same forces under their glossary names (``JOINT_drawbar_pull_N`` beside ``JOINT_DP_N``), after the short
columns, which stay: contracts never drop a column. 3-D runs add ``JOINT_lateral_N``."""


def coordinate_layout(model) -> list[dict]:
    """[{"joint", "kind", "idx_q", "nq", "idx_v", "nv"}] of a Pinocchio model's joints (the universe left out).

    kind: "planar", "free-flyer", "continuous" (cos/sin in q), "revolute" or "prismatic"."""
    out = []
    for k in range(1, model.njoints):
        joint = model.joints[k]
        short = joint.shortname()
        if short == "JointModelFreeFlyer":
            kind = "free-flyer"
        elif short == "JointModelComposite":
            kind = "planar"
        elif "RUB" in short:
            kind = "continuous"
        elif short.startswith("JointModelP"):
            kind = "prismatic"
        else:
            kind = "revolute"
        out.append({"joint": model.names[k], "kind": kind, "idx_q": joint.idx_q, "nq": joint.nq,
                    "idx_v": joint.idx_v, "nv": joint.nv})
    return out


def _quaternion_rpy(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """(samples, 3) roll, pitch, yaw [rad] of (samples, 4) unit quaternions x, y, z, w (module docstring)."""
    x, y, z, w = (quaternion_xyzw[:, k] for k in range(4))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([roll, pitch, yaw])


def _joint_columns(run) -> tuple[list, list]:
    """(names, columns) of q and v by the run's coordinate layout (generic q0.., v0.. without one)."""
    q, v = run.q, run.v
    if not run.coordinates:
        return ([f"q{k}" for k in range(q.shape[1])] + [f"v{k}" for k in range(v.shape[1])],
                [q[:, k] for k in range(q.shape[1])] + [v[:, k] for k in range(v.shape[1])])
    names, columns = [], []
    for entry in run.coordinates:
        iq, iv, name = entry["idx_q"], entry["idx_v"], entry["joint"]
        kind = entry["kind"]
        if kind == "planar":
            names += ["x_m", "z_m", "pitch_rad", "x_rate_m_s", "z_rate_m_s", "pitch_rate_rad_s"]
            columns += [q[:, iq], q[:, iq + 1], q[:, iq + 2], v[:, iv], v[:, iv + 1], v[:, iv + 2]]
        elif kind == "free-flyer":
            rpy = _quaternion_rpy(q[:, iq + 3:iq + 7])
            names += ["x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad", "qx", "qy", "qz", "qw",
                      "vx_chassis_m_s", "vy_chassis_m_s", "vz_chassis_m_s", "wx_chassis_rad_s", "wy_chassis_rad_s",
                      "wz_chassis_rad_s"]
            columns += [q[:, iq + k] for k in range(3)] + [rpy[:, k] for k in range(3)]
            columns += [q[:, iq + 3 + k] for k in range(4)] + [v[:, iv + k] for k in range(6)]
        elif kind == "continuous":
            angle = np.unwrap(np.arctan2(q[:, iq + 1], q[:, iq])) if q.shape[0] else q[:, iq]
            names += [f"{name}_rad", f"{name}_rad_s"]
            columns += [angle, v[:, iv]]
        else:
            unit = "m" if kind == "prismatic" else "rad"
            names += [f"{name}_{unit}", f"{name}_{unit}_s"]
            columns += [q[:, iq], v[:, iv]]
    return names, columns


def run_columns(run) -> tuple[list[str], np.ndarray]:
    """(column names, (samples, columns) array) of a run (module docstring)."""
    names, columns = _joint_columns(run)
    names, columns = ["t_s"] + names + ["forward_speed_m_s"], [run.t] + columns + [run.forward_speed_m_s]
    per_wheel = WHEEL_COLUMNS + SPATIAL_WHEEL_COLUMNS + CANONICAL_WHEEL_COLUMNS + (("lateral_N", "lateral_N"),)
    for attribute, suffix in per_wheel:  # the series the run holds (a planar run has no lateral ones)
        values = getattr(run, attribute)
        if values is None:
            continue
        for k, joint in enumerate(run.wheel_joints):
            names.append(f"{joint}_{suffix}")
            columns.append(values[:, k])
    if run.com_in_world_m is not None:
        names += ["com_x_m", "com_y_m", "com_z_m"]
        columns += [run.com_in_world_m[:, k] for k in range(3)]
    table = np.column_stack(columns) if run.t.size else np.zeros((0, len(names)))
    return names, table


def matlab_name(name: str) -> str:
    """A MATLAB identifier for a column name: letters, digits and underscores, starting with a letter, <= 63."""
    clean = re.sub(r"\W", "_", name)
    if not clean[:1].isalpha():
        clean = "c_" + clean
    return clean[:63]
