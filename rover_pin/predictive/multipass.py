"""Multi-pass in the predictive models: the wheels that follow others in the same track run in their ruts.

The rut model is :mod:`rover_pin.terramechanics.ruts` (Chrono SCM's per-node memory and Wong's repetitive loading).
A simulation applies it as follows, the same way in the plane and in 3-D:

* **Tracks.** The wheels' tracks come from their chassis-frame positions (:func:`.ruts.tracks`): lateral offset
  within half the narrower width, ordered front to rear. A rover travels forward: reversing is not modelled, and the
  order stays front to rear. In the plane, left and right wheels keep their own tracks (by their chassis y), as
  Juno's do.
* **Quasi-steady memory.** A follower at time t rolls over soil its leader passed earlier, when the chassis was one
  wheel spacing back. The model takes the leader's pass as it is at t (its sinkage, peak normal stress and exit shear
  displacement, :func:`.ruts.after_pass`). This is exact in a steady traverse. It lags the truth by the spacing over
  the speed while the pass changes, for example during the drive's ramp.
* **Onset.** At the start no wheel has passed where a follower rests. A follower enters its leader's rut once its
  centre has moved past the leader's start position. The rut then grows over one follower radius of travel by a
  smooth step w = 3s² − 2s³, with s the distance past that position over the radius. The rut's depth, pressure and
  shear are scaled by w, so that w = 0 is virgin soil and the forces stay continuous for the integrator.
* **Chains.** A rocker-bogie's rear wheel follows its middle wheel, which follows the front wheel. Each memory
  accumulates along the track (:func:`.ruts.after_pass`).
"""

from __future__ import annotations

import numpy as np

from ..terramechanics import ruts
from ..terramechanics.wheel import exit_shear_displacement, peak_normal_stress


def rover_tracks(rover) -> list[list[int]]:
    """The rover's tracks: lists of wheel indices, each front to rear (:func:`.ruts.tracks` on the wheels' chassis
    x and y [m] and widths)."""
    return ruts.tracks([w.x_in_chassis_m for w in rover.wheels], [w.y_in_chassis_m for w in rover.wheels],
                       [w.width_m for w in rover.wheels])


def leaders(tracks, wheels: int) -> np.ndarray:
    """Each wheel's leader in its track, the wheel just ahead of it (-1 for a track's leading wheel)."""
    out = np.full(wheels, -1, dtype=int)
    for track in tracks:
        for ahead, behind in zip(track[:-1], track[1:]):
            out[behind] = ahead
    return out


def onset_weight(past_m, radius_m):
    """w in [0, 1]: how far a follower is into its leader's rut, a smooth step (3s² − 2s³) of s = past / radius;
    ``past_m`` [m] is how far its centre has moved beyond its leader's start position (module docstring)."""
    s = np.clip(np.asarray(past_m, float) / np.asarray(radius_m, float), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def wheel_ruts(soil, model: str, tracks, radii_m, widths_m, lug_heights_m, sinkage_m, slip, weight):
    """The rut under every wheel (a :class:`.ruts.Rut` over the wheels; 0 for the leading wheels and before the
    onset), and the wheels that run in one (w > 0).

    Args:
        soil: The soil; ``model`` "bekker" or "wong-reece".
        tracks: :func:`rover_tracks`.
        radii_m, widths_m, lug_heights_m: (wheels,) r, b and the lug height h [m].
        sinkage_m: (wheels,) z [m] below the undisturbed surface (<= 0: no contact, which leaves no rut).
        slip: (wheels,) each wheel's slip in forward travel.
        weight: (wheels,) the onset w of each follower (:func:`onset_weight`); the leaders' entries are unused.
    """
    n = len(radii_m)
    depth, pressure, shear = np.zeros(n), np.zeros(n), np.zeros(n)
    inside = np.zeros(n, dtype=bool)
    for track in tracks:
        memory = None
        for position, k in enumerate(track):
            rut = None
            if position and memory is not None and weight[k] > 0.0:
                w = float(weight[k])
                rut = ruts.Rut(np.atleast_1d(w * memory.depth_m), np.atleast_1d(w * memory.pressure_Pa),
                               np.atleast_1d(w * memory.shear_m))
                rut = _clipped(rut, float(radii_m[k]))
                depth[k], pressure[k], shear[k] = rut.depth_m[0], rut.pressure_Pa[0], rut.shear_m[0]
                inside[k] = True
            if position == len(track) - 1:
                break  # nobody follows the last wheel
            z = max(float(sinkage_m[k]), 0.0)
            r, b, h, i = float(radii_m[k]), float(widths_m[k]), float(lug_heights_m[k]), float(slip[k])
            if z > 0.0:
                peak = peak_normal_stress(soil, r, b, z, i, model, rut=rut)
                exit_shear = exit_shear_displacement(soil, r, z, i, model, lug_height_m=h, rut=rut)
            else:  # off the ground: this wheel presses nothing, the memory ahead of it stays
                peak, exit_shear = 0.0, 0.0 if rut is None else rut.shear_m
            memory = ruts.after_pass(rut, np.atleast_1d(z), np.atleast_1d(peak), np.atleast_1d(exit_shear))
    return ruts.Rut(depth, pressure, shear), inside


def _clipped(rut: ruts.Rut, radius_m: float) -> ruts.Rut:
    """A leader's rut on a smaller follower: no deeper than just above the follower's axle."""
    return ruts.Rut(np.minimum(rut.depth_m, 0.95 * radius_m), rut.pressure_Pa, rut.shear_m)


def rut_surface_depth_m(soil, rut: ruts.Rut) -> np.ndarray:
    """z_s [m]: each wheel's rut surface below the undisturbed one, after the soil's elastic rebound
    (:func:`.ruts.rebound`); 0 on virgin soil."""
    return ruts.rebound(soil.reload_modulus_Pa_m, rut.depth_m, rut.pressure_Pa)[2]
