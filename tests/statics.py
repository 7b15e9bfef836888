"""Hand statics shared by the tests: what any rover at rest must obey, whatever its mechanism."""

from __future__ import annotations

import numpy as np


def assert_whole_rover_at_rest(payload: dict, relative: float = 1e-9) -> float:
    """Newton and Euler for the whole rover of an ``analyze --3d --json`` payload at rest: the ground's forces sum
    to -m g and have no moment about the COM, to ``relative`` of the weight (moments per metre). Returns the weight
    [N]."""
    mass, gravity = payload["total_mass_kg"], np.array(payload["gravity_in_world_m_s2"])
    weight = mass * float(np.linalg.norm(gravity))
    forces = np.array([w["force_in_world_N"] for w in payload["wheels"]])
    points = np.array([w["contact_point_in_world_m"] for w in payload["wheels"]])
    np.testing.assert_allclose(forces.sum(axis=0), -mass * gravity, rtol=0, atol=relative * weight)
    np.testing.assert_allclose(np.cross(points - np.array(payload["com_in_world_m"]), forces).sum(axis=0), 0.0,
                               rtol=0, atol=relative * weight * 1.0)
    return weight
