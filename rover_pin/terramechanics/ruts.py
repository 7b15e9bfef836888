"""Multi-pass: the soil a following wheel finds in the rut of the wheels ahead of it in the same track.

The model is the per-node memory of Chrono's SCM (Krenn and Hirzinger 2009, "SCM - a soil contact model for
multi-body system simulations", 11th European Regional Conference of the ISTVS; Tasora et al.'s Chrono::Vehicle
implementation) and Wong's repetitive-loading model (J. Y. Wong, *Terramechanics and Off-Road Vehicle Engineering*,
2nd ed., 2010, section 4.5: unloading and reloading follow a steep elastic line, then the virgin curve resumes).

The memory a pass leaves (one value each per track, steady state: every soil column of the track went through the
same contact):
    * ``depth_m`` z_p [m]: the deepest the soil was pressed, below the undisturbed surface: the leading wheel's
      sinkage z;
    * ``pressure_Pa`` sigma_p [Pa]: the largest normal stress it carried, the peak of the leading wheel's stress
      distribution (at theta = 0 for Bekker, at theta_m for Wong-Reece);
    * ``shear_m`` j_p [m]: the shear displacement the soil had reached when the leading wheel left it, at the exit
      angle theta_2: j_p = r_s (theta_1 - theta_2) - (1 - i) r (sin theta_1 - sin theta_2) (:mod:`.wheel`). A
      following wheel's shear displacement starts from it, j = j_p + j_follower(theta): the soil does not forget
      the shear it has taken (the cumulative shear displacement of multi-pass shearing; Wong 2010, the book above).
      0 leaves the follower's shear to start afresh at the rut's entry, with the rut's shorter contact.

Unloading and reloading run along a line of slope K_e = ``Soil.reload_modulus_Pa_m`` [Pa/m]. Behind the leading
wheel the soil springs back by delta = sigma_p / K_e, so the rut's surface sits at z_s = z_p - delta below the
undisturbed surface. The rebound is capped at the rut's depth (delta <= z_p; the reloading line is then at least
as steep as the virgin secant sigma_p / z_p, as SCM requires "elastic stiffness > kphi"). A wheel that follows
sees, at the local depth zeta' [m] below the rut's surface,

    sigma(zeta') = K_eff zeta'                          for zeta' <= delta   (elastic reloading, K_eff = sigma_p / delta)
    sigma(zeta') = sigma_v(zeta' - delta + z*)          for zeta' >  delta   (the virgin curve, shifted by the rut)

with sigma_v the virgin pressure-sinkage relation of :mod:`.wheel` at the follower's slip (slip-sinkage included)
and z* = sigma_v^-1(sigma_p) the virgin depth of the memory's pressure, so sigma is continuous at zeta' = delta. With
the Bekker model and the same slip-sinkage state, z* = z_p and the virgin branch is sigma_v(zeta), the virgin curve
from the undisturbed surface: below z_p the soil has never been.

The rut is the new surface: the follower's contact starts where its rim enters the rut, at
theta_f = acos(1 - (z - z_s) / r) with z its sinkage below the undisturbed surface, and its shear displacement
starts there. Every stress integral of :mod:`.wheel` is taken over [theta_2, theta_f] with this sigma; the
quadrature breaks at the angle where zeta' = delta, where sigma has a kink.

Default K_e: 2e8 Pa/m, the elastic stiffness of the Chrono::Vehicle SCM demonstrations for a lunar-like soil
(kphi 0.82 MPa/m, n = 1; the SCM demos use 4e8 Pa/m for LETE and dry sand). It is an assumption for every library
soil: no soil of the library comes with a measured reloading modulus.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Rut:
    """The memory a pass leaves in a track (module docstring), per state (arrays broadcast over the states).

    Attributes:
        depth_m: z_p [m] >= 0, the deepest the soil was pressed, below the undisturbed surface.
        pressure_Pa: sigma_p [Pa] >= 0, the largest normal stress it carried.
        shear_m: j_p [m], the shear displacement it had reached (> 0 forward, as a driving wheel leaves it).
    """

    depth_m: np.ndarray
    pressure_Pa: np.ndarray
    shear_m: np.ndarray | float = 0.0

    def take(self, index) -> "Rut":
        """The rut of the states ``index``."""
        shear = np.broadcast_to(np.asarray(self.shear_m, float), np.shape(self.depth_m))
        return Rut(np.asarray(self.depth_m)[index], np.asarray(self.pressure_Pa)[index], shear[index])


def check_rut(depth_m, pressure_Pa, radius_m: float, shear_m=0.0) -> None:
    """Refuse a negative, non-finite, or radius-deep rut, a negative or non-finite pressure, or a non-finite shear
    displacement."""
    from ..errors import WheelStateError

    z, p = np.asarray(depth_m, float), np.asarray(pressure_Pa, float)
    if not np.all(np.isfinite(z)) or np.any(z < 0) or np.any(z >= radius_m):
        raise WheelStateError("rut depth [m]", z, f"must be finite and in [0, r) = [0, {radius_m:g}) m")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise WheelStateError("rut pressure [Pa]", p, "must be a finite number >= 0")
    if not np.all(np.isfinite(np.asarray(shear_m, float))):
        raise WheelStateError("rut shear displacement [m]", shear_m, "must be finite")


def rebound(reload_modulus_Pa_m, depth_m, pressure_Pa):
    """(delta [m], K_eff [Pa/m], z_s [m]) of a rut: the elastic rebound delta = min(sigma_p / K_e, z_p), the slope
    of the reloading line K_eff = sigma_p / delta (K_e where the rut carries no pressure), and the rut surface's
    depth z_s = z_p - delta below the undisturbed surface."""
    z_p, sigma_p = np.asarray(depth_m, float), np.asarray(pressure_Pa, float)
    modulus = np.asarray(reload_modulus_Pa_m, float)
    delta = np.minimum(sigma_p / modulus, z_p)
    slope = np.where(delta > 0, sigma_p / np.where(delta > 0, delta, 1.0), modulus)
    return delta, slope, z_p - delta


def virgin_depth(pressure_Pa, modulus, exponent, fraction):
    """z* [m]: the local sinkage at which the virgin relation sigma_v = k (s zeta)^n carries ``pressure_Pa``, with
    the pressure modulus k, the exponent n and the compressed fraction s of the slip-sinkage model per state."""
    return (np.asarray(pressure_Pa, float) / modulus) ** (1.0 / np.asarray(exponent, float)) / fraction


def rut_stress(zeta_m, delta_m, slope_Pa_m, zstar_m, modulus, exponent, fraction):
    """sigma [Pa] at local depths zeta' [m] below the rut surface (states x nodes; the per-state terms as columns),
    the two branches of the module docstring (the virgin branch's power taken only where it applies)."""
    sigma = slope_Pa_m * zeta_m
    virgin = zeta_m > delta_m
    if not virgin.any():
        return sigma
    depth = zeta_m - delta_m
    depth += zstar_m
    np.maximum(depth, 0.0, out=depth)
    depth *= _uniform(fraction)
    np.power(depth, _uniform(exponent), out=sigma, where=virgin)
    np.multiply(sigma, _uniform(modulus), out=sigma, where=virgin)
    return sigma


def _uniform(column):
    """A per-state column as one number when every state shares it (a scalar power is the faster one)."""
    values = np.asarray(column, float)
    if values.ndim and values.size and values.min() == values.max():
        return float(values.flat[0])
    return values


def kink_angle(radius_m: float, theta_f, delta_m, cos_f=None):
    """theta_k [rad]: where the follower's local depth below the rut, r (cos theta - cos theta_f), reaches delta
    (the elastic branch is [theta_k, theta_f]); NaN where the whole contact is elastic. ``cos_f``: cos theta_f, when
    the caller has it."""
    cos_k = (np.cos(theta_f) if cos_f is None else cos_f) + np.asarray(delta_m, float) / radius_m
    with np.errstate(invalid="ignore"):
        return np.where(cos_k < 1.0, np.arccos(np.minimum(cos_k, 1.0)), np.nan)


def same_track(lateral_offset_m: float, width_a_m: float, width_b_m: float) -> bool:
    """Whether a wheel runs in another's rut: lateral offset within half the narrower width."""
    return abs(lateral_offset_m) <= 0.5 * min(width_a_m, width_b_m) + 1e-12 * max(width_a_m, width_b_m)


def tracks(x_m, y_m, width_m, forward: bool = True) -> list[list[int]]:
    """The wheels' tracks: lists of wheel indices whose wheels run in one rut (:func:`same_track` with the track's
    leading wheel), each in the order the wheels reach a soil column (front first when travelling ``forward``,
    by the wheels' x [m] in the chassis frame), the tracks in the order of their leading wheels."""
    order = sorted(range(len(x_m)), key=lambda k: (-x_m[k] if forward else x_m[k], k))
    out: list[list[int]] = []
    for k in order:
        for track in out:
            lead = track[0]
            if same_track(y_m[k] - y_m[lead], width_m[k], width_m[lead]):
                track.append(k)
                break
        else:
            out.append([k])
    return out


def after_pass(rut: Rut | None, sinkage_m, peak_pressure_Pa, exit_shear_m=0.0) -> Rut:
    """The memory after one more pass of sinkage z [m], peak normal stress [Pa] and exit shear displacement [m]
    (which already holds the memory's own, :func:`.wheel.exit_shear_displacement`): the deeper and the larger of the
    old memory and the pass (a pass that stays within the elastic reload leaves them as they were), and the pass's
    shear."""
    z, p = np.asarray(sinkage_m, float), np.asarray(peak_pressure_Pa, float)
    if rut is None:
        return Rut(z, p, np.asarray(exit_shear_m, float))
    return Rut(np.maximum(rut.depth_m, z), np.maximum(rut.pressure_Pa, p), np.asarray(exit_shear_m, float))
