"""Terrains in the sagittal x-z plane of the world frame: flat, constant slope, height profile z(x).

Frames and signs (defined once here):
    * World frame: ROS REP 103, x forward, y left, z up; gravity is -z. The analysis is planar in x-z.
    * A terrain is a curve z = h(x) [m]. At a terrain point its unit **tangent** t points forward (+x side) and its
      unit **normal** n points out of the ground (+z side):
      ``t = (1, h') / sqrt(1 + h'^2)``, ``n = (-h', 1) / sqrt(1 + h'^2)`` (x, z components).
    * The **contact angle** gamma = atan(h') [rad] is positive where the terrain rises forward (uphill).
    * The signed **curvature** kappa = h'' / (1 + h'^2)^(3/2) [1/m] is positive in a valley (terrain concave up);
      along the arc length s, dt/ds = kappa n and dn/ds = -kappa t.

A slope of ``slope_deg`` > 0 rises forward: the rover drives uphill when it moves along +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import TerrainError


class Terrain:
    """Base class: a height profile z = h(x) with its first two derivatives."""

    name = "terrain"

    def height(self, x_m):
        """Terrain height h(x) [m]."""
        raise NotImplementedError

    def dheight(self, x_m):
        """Slope dh/dx [-]."""
        raise NotImplementedError

    def d2height(self, x_m):
        """Second derivative d2h/dx2 [1/m]."""
        raise NotImplementedError

    def x_range_m(self) -> tuple[float, float]:
        """Range of x [m] where the terrain is defined."""
        return (-math.inf, math.inf)

    def frame_at(self, x_m: float):
        """Tangent and normal (x, z components, world frame) and signed curvature [1/m] at terrain abscissa x."""
        dh = float(self.dheight(x_m))
        scale = 1.0 / math.sqrt(1.0 + dh * dh)
        tangent = np.array([scale, dh * scale])
        normal = np.array([-dh * scale, scale])
        curvature = float(self.d2height(x_m)) * scale**3
        return tangent, normal, curvature

    def closest_point(self, center_xz_m) -> tuple[float, float]:
        """Foot of the perpendicular from a wheel centre to the terrain.

        Args:
            center_xz_m: Wheel centre (x, z) in the world frame [m].

        Returns:
            (x_foot_m, signed_distance_m): abscissa of the closest terrain point [m] and the distance from the
            terrain to the centre along the normal there [m], positive above the ground.
        """
        xc, zc = float(center_xz_m[0]), float(center_xz_m[1])
        x = xc
        for _ in range(50):  # Newton on g(x) = (x - xc) + (h(x) - zc) h'(x) = 0
            h, dh, d2h = float(self.height(x)), float(self.dheight(x)), float(self.d2height(x))
            g = (x - xc) + (h - zc) * dh
            dg = 1.0 + dh * dh + (h - zc) * d2h
            if dg <= 1e-12:
                raise TerrainError(self.name, f"no unique closest terrain point below x = {xc:.3f} m; "
                                   "the profile curves more tightly than the wheel")
            step = g / dg
            x -= step
            if abs(step) < 1e-13:
                break
        lo, hi = self.x_range_m()
        if not lo <= x <= hi:
            raise TerrainError(self.name, f"a wheel at x = {xc:.3f} m is outside the profile's range "
                               f"[{lo:.3f}, {hi:.3f}] m; extend the profile")
        _, normal = self.frame_at(x)[:2]
        distance = (xc - x) * normal[0] + (zc - float(self.height(x))) * normal[1]
        return x, distance


@dataclass(frozen=True)
class Slope(Terrain):
    """A straight terrain through the world origin, rising forward by ``slope_deg`` [deg] (0 is flat ground)."""

    slope_deg: float = 0.0

    def __post_init__(self):
        if not math.isfinite(self.slope_deg) or abs(self.slope_deg) >= 89.0:
            raise TerrainError("slope", f"slope {self.slope_deg} deg must be finite and within (-89, 89) deg")
        theta = math.radians(self.slope_deg)
        object.__setattr__(self, "_tangent", np.array([math.cos(theta), math.sin(theta)]))
        object.__setattr__(self, "_normal", np.array([-math.sin(theta), math.cos(theta)]))

    def frame_at(self, x_m: float):
        return self._tangent, self._normal, 0.0

    @property
    def name(self):
        return "flat" if self.slope_deg == 0.0 else f"slope {self.slope_deg:g} deg"

    def height(self, x_m):
        return np.tan(np.radians(self.slope_deg)) * np.asarray(x_m, dtype=float)

    def dheight(self, x_m):
        return np.tan(np.radians(self.slope_deg)) + 0.0 * np.asarray(x_m, dtype=float)

    def d2height(self, x_m):
        return 0.0 * np.asarray(x_m, dtype=float)

    def closest_point(self, center_xz_m):
        x, z = float(center_xz_m[0]), float(center_xz_m[1])
        (tx, tz), (nx, nz) = self._tangent, self._normal
        return (x * tx + z * tz) * tx, x * nx + z * nz


def Flat() -> Slope:  # noqa: N802 - reads as a terrain type
    """Flat horizontal ground at z = 0."""
    return Slope(0.0)


class Profile(Terrain):
    """A height profile z(x), interpolated by a C2 cubic spline through (x, z) samples.

    Args:
        x_m: Strictly increasing abscissae [m], at least 4.
        z_m: Heights [m].
        source: Where the samples came from (for messages).
    """

    def __init__(self, x_m, z_m, source: str = "profile"):
        from scipy.interpolate import CubicSpline

        x = np.asarray(x_m, dtype=float)
        z = np.asarray(z_m, dtype=float)
        self.source = str(source)
        if x.ndim != 1 or x.shape != z.shape or x.size < 4:
            raise TerrainError(source, "a profile needs at least 4 (x, z) samples in two columns")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
            raise TerrainError(source, "the profile holds NaN or infinite values; remove them")
        if np.any(np.diff(x) <= 0):
            raise TerrainError(source, "profile x values must be strictly increasing; sort them and remove repeats")
        self._spline = CubicSpline(x, z, bc_type="natural")
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)
        self._range = (float(x[0]), float(x[-1]))

    @property
    def name(self):
        return f"profile {Path(self.source).name}"

    def height(self, x_m):
        return self._spline(x_m)

    def dheight(self, x_m):
        return self._d1(x_m)

    def d2height(self, x_m):
        return self._d2(x_m)

    def x_range_m(self):
        return self._range

    @classmethod
    def from_function(cls, function, x_start_m: float, x_stop_m: float, samples: int = 2001, source="function"):
        """Sample a height function h(x) [m] densely and interpolate it."""
        x = np.linspace(x_start_m, x_stop_m, samples)
        try:
            z = np.asarray([float(function(xi)) for xi in x])
        except Exception as e:  # noqa: BLE001 - a user function may raise anything
            raise TerrainError(source, f"the height function failed: {e}") from e
        return cls(x, z, source=source)

    @classmethod
    def from_csv(cls, path):
        """Load a profile from a CSV file with columns x [m], z [m]; a header line and '#' comments are allowed."""
        path = Path(path)
        if not path.is_file():
            raise TerrainError(path, "profile file not found; give a CSV with columns x_m,z_m")
        from .io import read_csv_numbers

        try:
            data = read_csv_numbers(path)
        except (OSError, UnicodeDecodeError) as e:
            raise TerrainError(path, f"cannot read the profile: {e}") from e
        except ValueError as e:
            raise TerrainError(path, f"{e}; expected two columns x_m,z_m") from e
        if data.size == 0:
            raise TerrainError(path, "the profile holds no (x, z) rows")
        if data.shape[1] != 2:
            raise TerrainError(path, f"has {data.shape[1]} columns; expected x_m,z_m")
        return cls(data[:, 0], data[:, 1], source=str(path))


def make_terrain(slope_deg: float | None = None, profile=None) -> Terrain:
    """Terrain from CLI-style options: a profile file (or Terrain), else a slope in [deg], else flat ground."""
    if profile is not None and slope_deg not in (None, 0.0):
        raise TerrainError("terrain", "give either a slope or a profile, not both")
    if isinstance(profile, Terrain):
        return profile
    if profile is not None:
        return Profile.from_csv(profile)
    return Slope(float(slope_deg or 0.0))
