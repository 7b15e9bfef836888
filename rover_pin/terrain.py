"""Terrains: one surface type, z = h(x, y) [m] in the world frame, for the planar and the 3-D analyses.

Frames and signs (defined once here):
    * World frame: ROS REP 103, x forward, y left, z up; gravity is -z.
    * A terrain is a **surface** z = h(x, y) (:class:`Surface`): a :class:`Plane`, a :class:`Profile` (a height
      profile z(x), the same at every y) or a :class:`Heightmap`. Its unit **normal** points out of the ground:
      n = (-h_x, -h_y, 1) / sqrt(1 + h_x^2 + h_y^2).
    * ``normal_derivative`` is dn/dP, the 3x3 derivative of the normal with the point P = (x, y, z) (the shape
      operator; zero along z): for n = m / s with m = (-h_x, -h_y, 1) and s = |m|,
      dn/dx = (dm/dx - n (n · dm/dx)) / s, dm/dx = (-h_xx, -h_xy, 0), and likewise for y.
    * A **plane** of ``slope_deg`` > 0 rises along world +x: h = tan(slope) x; the rover drives uphill when it moves
      along +x. The rover's **heading** is the yaw of the chassis x axis from world +x about +z: heading 0 drives
      straight uphill, 90 traverses with the rover's left side downhill.
    * **The x-z section** (the planar analysis, the paper's model: the rover on a planar root PX · PZ · RY moves in
      the plane y = 0). There the terrain is the curve z = h(x) = h(x, 0), and at a terrain point its unit
      **tangent** t points forward (+x side) and its unit normal n out of the ground (+z side):
      ``t = (1, h') / sqrt(1 + h'^2)``, ``n = (-h', 1) / sqrt(1 + h'^2)`` (x, z components), h' = h_x.
      The **contact angle** gamma = atan(h') [rad] is positive where the terrain rises forward (uphill). The signed
      **curvature** kappa = h'' / (1 + h'^2)^(3/2) [1/m] is positive in a valley (terrain concave up); along the arc
      length s, dt/ds = kappa n and dn/ds = -kappa t. For a plane and a profile the section is the whole surface,
      so the planar contact (:meth:`Surface.closest_point`, exact in 1-D) and the 3-D contact on it agree.
    * A **heightmap** is a regular grid interpolated by a bicubic spline (scipy's RectBivariateSpline, C2), so that
      the normal and its derivative are continuous.
    * A heightmap's **local frame** (:meth:`Heightmap.local_frame`) is the world frame translated to
      ``origin_m``, the grid's first node at its median height: the solvers work there, because a projected DEM's
      coordinates (UTM northings of 10^6 m, elevations of thousands of metres) leave a double about 1e-9 m of
      resolution, too coarse for the 1e-13 m gaps of the rest poses. Messages still give world coordinates.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np

from .errors import TerrainError


class Surface:
    """Base class: h(x, y) with its gradient and Hessian; normals and their derivative follow, and so does the x-z
    section (y = 0) the planar analysis uses (module docstring)."""

    name = "surface"
    origin_m = np.zeros(3)
    """Where the surface's frame sits in the world frame [m]: zero but for a heightmap's local frame."""

    def local_frame(self) -> "Surface":
        """The surface in the frame the solvers work in (see the module docstring): itself, but for a heightmap."""
        return self

    def height(self, x_m, y_m=0.0):
        """Height h(x, y) [m]."""
        raise NotImplementedError

    def gradient(self, x_m, y_m=0.0) -> tuple[float, float]:
        """(h_x, h_y) [-]."""
        raise NotImplementedError

    def hessian(self, x_m, y_m=0.0) -> tuple[float, float, float]:
        """(h_xx, h_xy, h_yy) [1/m]."""
        raise NotImplementedError

    def bounds_m(self):
        """((x_min, x_max), (y_min, y_max)) where the surface is defined [m]."""
        return ((-math.inf, math.inf), (-math.inf, math.inf))

    def normal(self, x: float, y: float) -> np.ndarray:
        hx, hy = self.gradient(x, y)
        m = np.array([-hx, -hy, 1.0])
        return m / np.linalg.norm(m)

    def normal_derivative(self, x: float, y: float) -> np.ndarray:
        hx, hy = self.gradient(x, y)
        hxx, hxy, hyy = self.hessian(x, y)
        m = np.array([-hx, -hy, 1.0])
        s = float(np.linalg.norm(m))
        n = m / s
        out = np.zeros((3, 3))
        for column, dm in ((0, np.array([-hxx, -hxy, 0.0])), (1, np.array([-hxy, -hyy, 0.0]))):
            out[:, column] = (dm - n * (n @ dm)) / s
        return out

    def check_inside(self, x: float, y: float, what: str) -> None:
        """Refuse a point off the surface's extent (TerrainError), said in world coordinates (:attr:`origin_m`)."""
        (x0, x1), (y0, y1) = self.bounds_m()
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            ox, oy = self.origin_m[:2]
            raise TerrainError(self.name, f"{what} at (x, y) = ({x + ox:.3f}, {y + oy:.3f}) m is off the terrain, "
                               f"which spans x in [{x0 + ox:.3f}, {x1 + ox:.3f}] m and y in [{y0 + oy:.3f}, "
                               f"{y1 + oy:.3f}] m; move the rover or extend the map")

    def check_solid(self, x: float, y: float, what: str) -> None:
        """Refuse a point whose height the surface does not know (a heightmap's holes); nothing elsewhere."""

    def signed_distance_m(self, point) -> float:
        """Height of a point above the surface along the normal [m] (exact for a plane, first order otherwise)."""
        x, y, z = (float(c) for c in point)
        return (z - self.height(x, y)) * float(self.normal(x, y)[2])

    def signed_distance_gradient(self, point) -> np.ndarray:
        """d(:meth:`signed_distance_m`)/dP [-], (3,): for d = (z - h) n_z with n_z = (1 + h_x^2 + h_y^2)^(-1/2),
        it is n + (z - h) (dn_z/dx, dn_z/dy, 0), dn_z/dx = -n_z^3 (h_x h_xx + h_y h_xy) and likewise for y."""
        x, y, z = (float(c) for c in point)
        hx, hy = self.gradient(x, y)
        hxx, hxy, hyy = self.hessian(x, y)
        nz = 1.0 / math.sqrt(1.0 + hx * hx + hy * hy)
        above = (z - float(self.height(x, y))) * nz**3
        return np.array([-hx * nz - above * (hx * hxx + hy * hxy), -hy * nz - above * (hx * hxy + hy * hyy), nz])

    # The x-z section (y = 0), for the planar root (module docstring).

    def dheight(self, x_m):
        """Slope of the section dh/dx [-] (h_x at y = 0)."""
        return self.gradient(x_m, 0.0)[0]

    def d2height(self, x_m):
        """Second derivative of the section d2h/dx2 [1/m] (h_xx at y = 0)."""
        return self.hessian(x_m, 0.0)[0]

    def x_range_m(self) -> tuple[float, float]:
        """Range of x [m] where the surface is defined."""
        return self.bounds_m()[0]

    def frame_at(self, x_m: float):
        """Tangent and normal (x, z components, world frame) and signed curvature [1/m] of the section at x."""
        dh = float(self.dheight(x_m))
        scale = 1.0 / math.sqrt(1.0 + dh * dh)
        tangent = np.array([scale, dh * scale])
        normal = np.array([-dh * scale, scale])
        curvature = float(self.d2height(x_m)) * scale**3
        return tangent, normal, curvature

    def closest_point(self, center_xz_m) -> tuple[float, float]:
        """Foot of the perpendicular from a wheel centre to the section, exactly (the planar contact).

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


Terrain = Surface
"""The planar analysis's name for a surface (its x-z section, module docstring)."""


class Plane(Surface):
    """The plane through the world origin rising by ``slope_deg`` [deg] along world +x (0 is flat ground)."""

    def __init__(self, slope_deg: float = 0.0):
        if not math.isfinite(slope_deg) or abs(slope_deg) >= 89.0:
            raise TerrainError("slope", f"slope {slope_deg} deg must be finite and within (-89, 89) deg")
        self.slope_deg = float(slope_deg)
        theta = math.radians(self.slope_deg)
        self._tan = math.tan(theta)
        self._tangent = np.array([math.cos(theta), math.sin(theta)])  # of the x-z section
        self._normal = np.array([-math.sin(theta), math.cos(theta)])

    def __eq__(self, other):
        return type(other) is type(self) and other.slope_deg == self.slope_deg

    def __hash__(self):
        return hash((type(self), self.slope_deg))

    def __repr__(self):
        return f"Plane(slope_deg={self.slope_deg!r})"

    @property
    def name(self):
        return "flat" if self.slope_deg == 0.0 else f"slope {self.slope_deg:g} deg"

    def height(self, x_m, y_m=0.0):
        return self._tan * x_m if isinstance(x_m, float) else self._tan * np.asarray(x_m, dtype=float)

    def gradient(self, x_m, y_m=0.0):
        return self._tan, 0.0

    def hessian(self, x_m, y_m=0.0):
        return 0.0, 0.0, 0.0

    def normal_derivative(self, x, y):
        return np.zeros((3, 3))

    def signed_distance_m(self, point) -> float:
        return float(np.asarray(point, dtype=float) @ self.normal(0.0, 0.0))

    def signed_distance_gradient(self, point) -> np.ndarray:
        return self.normal(0.0, 0.0)

    def heights(self, x, y) -> np.ndarray:
        """h at arrays of points [m] (vectorised :meth:`height`)."""
        return self._tan * np.asarray(x, dtype=float) + 0.0 * np.asarray(y, dtype=float)

    def gradients(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(h_x, h_y) at arrays of points [-] (vectorised :meth:`gradient`)."""
        shape = np.broadcast_shapes(np.shape(x), np.shape(y))
        return np.full(shape, self._tan), np.zeros(shape)

    def signed_distances_m(self, points) -> np.ndarray:
        """Vectorised :meth:`signed_distance_m` over points (..., 3) [m]."""
        return np.asarray(points, dtype=float) @ self.normal(0.0, 0.0)

    def dheight(self, x_m):
        return self._tan + 0.0 * np.asarray(x_m, dtype=float)

    def d2height(self, x_m):
        return 0.0 * np.asarray(x_m, dtype=float)

    def frame_at(self, x_m: float):
        return self._tangent, self._normal, 0.0

    def closest_point(self, center_xz_m):
        x, z = float(center_xz_m[0]), float(center_xz_m[1])
        (tx, tz), (nx, nz) = self._tangent, self._normal
        return (x * tx + z * tz) * tx, x * nx + z * nz


Slope = Plane
"""The planar analysis's name for a plane (:class:`Plane`)."""


def Flat() -> Plane:  # noqa: N802 - reads as a terrain type
    """Flat horizontal ground at z = 0."""
    return Plane(0.0)


class Profile(Surface):
    """A height profile z(x), the same at every y (a surface extruded along world y), interpolated by a C2 cubic
    spline through (x, z) samples. Its section is the profile itself, so the planar contact is its exact 1-D
    closest point (:meth:`Surface.closest_point`).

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
        self._extruded = False

    def extruded(self) -> "Profile":
        """The same surface, named as the 3-D analysis reports it: "profile NAME (extruded along y)"."""
        other = copy.copy(self)
        other._extruded = True
        return other

    @property
    def name(self):
        return f"profile {Path(self.source).name}" + (" (extruded along y)" if self._extruded else "")

    def height(self, x_m, y_m=0.0):
        h = self._spline(x_m)
        return float(h) if np.ndim(h) == 0 else h

    def gradient(self, x_m, y_m=0.0):
        return float(self._d1(x_m)), 0.0

    def hessian(self, x_m, y_m=0.0):
        return float(self._d2(x_m)), 0.0, 0.0

    def bounds_m(self):
        return (self._range, (-math.inf, math.inf))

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


def Extruded(profile: Profile) -> Profile:  # noqa: N802 - reads as a terrain type
    """A planar profile as the 3-D analysis takes it: the same surface (:meth:`Profile.extruded`)."""
    return profile.extruded()


class Heightmap(Surface):
    """A regular grid of heights, interpolated by a bicubic spline.

    Cells without a height (NaN, a DEM's no-data) are **holes**: the spline runs through the nearest measured height
    there, and a rover whose wheels touch the ground within two cells of a hole (the spline's reach) is refused
    (:meth:`check_solid`), never placed on invented ground.

    Args:
        x_m: (nx,) strictly increasing [m], nx >= 4.
        y_m: (ny,) strictly increasing [m], ny >= 4.
        z_m: (ny, nx) heights [m], NaN where unknown.
        source: Where the grid came from (for messages).
    """

    HOLE_REACH_CELLS = 2
    """How many cells around a hole the bicubic spline's values depend on it."""

    def __init__(self, x_m, y_m, z_m, source: str = "heightmap", origin_m=(0.0, 0.0, 0.0)):
        from scipy.interpolate import RectBivariateSpline

        self.source = str(source)
        self.origin_m = np.array(origin_m, dtype=float)
        """Where this grid's frame sits in the world frame [m] (see the module docstring; zero but for a local
        frame)."""
        self.origin_m.setflags(write=False)
        x, y, z = (np.asarray(a, dtype=float) for a in (x_m, y_m, z_m))
        if x.ndim != 1 or y.ndim != 1 or x.size < 4 or y.size < 4:
            raise TerrainError(source, "a heightmap needs at least 4 x and 4 y values")
        if z.shape != (y.size, x.size):
            raise TerrainError(source, f"z_m has shape {z.shape}; expected (ny, nx) = ({y.size}, {x.size})")
        if np.any(np.diff(x) <= 0) or np.any(np.diff(y) <= 0):
            raise TerrainError(source, "x_m and y_m must be strictly increasing")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise TerrainError(source, "x_m and y_m must be finite")
        holes = ~np.isfinite(z)
        if holes.all():
            raise TerrainError(source, "the map has no heights (every cell is NaN or no-data)")
        self.x_m, self.y_m, self.z_m, self.holes = x, y, z.copy(), holes
        if holes.any():
            from scipy import ndimage

            nearest = ndimage.distance_transform_edt(holes, return_distances=False, return_indices=True)
            z = z[tuple(nearest)]
            reach = 2 * self.HOLE_REACH_CELLS + 1
            self._near_hole = ndimage.binary_dilation(holes, structure=np.ones((reach, reach), bool))
        else:
            self._near_hole = None
        self._spline = RectBivariateSpline(x, y, z.T, kx=3, ky=3)
        self._pieces = None  # the spline's bicubic patches, made at the first vectorised evaluation
        self._uniform = (None, None)
        self._bounds = ((float(x[0]), float(x[-1])), (float(y[0]), float(y[-1])))

    def local_frame(self) -> "Heightmap":
        """This heightmap in its local frame (see the module docstring): the grid translated by -``origin``, with
        ``origin`` = (first x node, first y node, median height) in this heightmap's frame."""
        shift = np.array([self.x_m[0], self.y_m[0], np.nanmedian(self.z_m)])
        local = Heightmap(self.x_m - shift[0], self.y_m - shift[1], self.z_m - shift[2], source=self.source,
                          origin_m=self.origin_m + shift)
        return local

    def near_holes(self, x, y) -> np.ndarray:
        """Whether the points' heights depend on a hole (bool, the shape of x and y)."""
        shape = np.broadcast_shapes(np.shape(x), np.shape(y))
        if self._near_hole is None:
            return np.zeros(shape, bool)
        i = np.clip(np.searchsorted(self.x_m, np.asarray(x, dtype=float)), 0, self.x_m.size - 1)
        j = np.clip(np.searchsorted(self.y_m, np.asarray(y, dtype=float)), 0, self.y_m.size - 1)
        return self._near_hole[j, i] | self._near_hole[np.maximum(j - 1, 0), np.maximum(i - 1, 0)]

    def check_solid(self, x: float, y: float, what: str) -> None:
        """Refuse a point whose height the map's holes decide (TerrainError)."""
        if bool(self.near_holes(x, y)):
            x, y = x + self.origin_m[0], y + self.origin_m[1]
            raise TerrainError(self.source, f"{what} at (x, y) = ({x:.3f}, {y:.3f}) m needs the map's holes (NaN "
                               "heights within two cells); move the rover or fill them")

    def evaluate(self, x, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h [m], h_x, h_y [-]) at arrays of points, in one pass: the spline is, on each of its knot spans, a
        bicubic polynomial, whose 16 coefficients are computed once (:meth:`_patches`); equal to scipy's
        evaluation to round-off."""
        if self._pieces is None:
            self._pieces = self._patches()
            self._uniform = tuple(_regular(g) for g in (self.x_m, self.y_m))
        kx, ky, coefficients, (wx, wy) = self._pieces
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        ix, iy = self._span(kx, self._uniform[0], x), self._span(ky, self._uniform[1], y)
        sx, sy = (x - kx[ix]) / wx[ix], (y - ky[iy]) / wy[iy]
        # each point's 16 coefficients, gathered as one 128-byte row (a column gather costs 16 scattered reads);
        # a[4 i + j] multiplies sx^i sy^j
        a = np.moveaxis(np.take(coefficients, ix * (ky.size - 1) + iy, axis=0), -1, 0)
        along, slope = [], []  # per power of sx: the polynomial in sy and its derivative (Horner)
        for i in range(4):
            c0, c1, c2, c3 = a[4 * i], a[4 * i + 1], a[4 * i + 2], a[4 * i + 3]
            along.append(c0 + sy * (c1 + sy * (c2 + sy * c3)))
            slope.append(c1 + sy * (2.0 * c2 + 3.0 * sy * c3))
        h = along[0] + sx * (along[1] + sx * (along[2] + sx * along[3]))
        hx = (along[1] + sx * (2.0 * along[2] + 3.0 * sx * along[3])) / wx[ix]
        hy = (slope[0] + sx * (slope[1] + sx * (slope[2] + sx * slope[3]))) / wy[iy]
        return h, hx, hy

    @staticmethod
    def _span(knots, uniform, values):
        """The knot span of each value: by arithmetic on a regular grid (knots at the grid's nodes but the second
        and the second last, not-a-knot), else by search."""
        if uniform is not None:
            origin, step = uniform
            return np.clip(np.floor((values - origin) / step).astype(np.intp) - 1, 0, knots.size - 2)
        return np.clip(np.searchsorted(knots, values, side="right") - 1, 0, knots.size - 2)

    def _patches(self):
        """(x knots, y knots, coefficients (spans x · spans y, 16), span widths): the spline's polynomial on each
        knot span, from its values at 4 x 4 points of the span (an exact fit: it is a bicubic there)."""
        tx, ty = (np.unique(t) for t in self._spline.get_knots())
        wx, wy = np.diff(tx), np.diff(ty)
        nodes = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
        vandermonde_inverse = np.linalg.inv(np.vander(nodes, 4, increasing=True))
        xs = (tx[:-1, None] + wx[:, None] * nodes[None]).ravel()
        ys = (ty[:-1, None] + wy[:, None] * nodes[None]).ravel()
        # on the grid xs x ys (sorted; a span's last node is the next one's first): the tensor-product evaluation,
        # 25 times faster than as scattered points and the same values (0.43 s -> 0.017 s for 256 x 256 nodes)
        values = self._spline(xs, ys, grid=True)
        values = values.reshape(wx.size, 4, wy.size, 4).transpose(0, 2, 1, 3)  # (sx, sy, 4, 4)
        coefficients = np.einsum("ia,xyab,jb->xyij", vandermonde_inverse, values, vandermonde_inverse)
        return tx, ty, np.ascontiguousarray(coefficients.reshape(-1, 16)), (wx, wy)

    def heights(self, x, y) -> np.ndarray:
        """h at arrays of points [m] (vectorised :meth:`height`)."""
        return self.evaluate(x, y)[0]

    def gradients(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(h_x, h_y) at arrays of points [-] (vectorised :meth:`gradient`)."""
        return self.evaluate(x, y)[1:]

    def signed_distances_m(self, points) -> np.ndarray:
        """Vectorised :meth:`signed_distance_m` over points (..., 3) [m]."""
        points = np.asarray(points, dtype=float)
        h, hx, hy = self.evaluate(points[..., 0], points[..., 1])
        return (points[..., 2] - h) / np.sqrt(1.0 + hx * hx + hy * hy)

    @property
    def name(self):
        return f"heightmap {Path(self.source).name}"

    def _ev(self, x, y, dx=0, dy=0) -> float:
        return float(self._spline.ev(x, y, dx=dx, dy=dy))

    def height(self, x, y):
        return self._ev(x, y)

    def gradient(self, x, y):
        return self._ev(x, y, 1, 0), self._ev(x, y, 0, 1)

    def hessian(self, x, y):
        return self._ev(x, y, 2, 0), self._ev(x, y, 1, 1), self._ev(x, y, 0, 2)

    def bounds_m(self):
        return self._bounds

    @classmethod
    def from_file(cls, path) -> "Heightmap":
        """A heightmap from ``.npz`` (arrays x_m (nx), y_m (ny), z_m (ny, nx)) or a CSV of x_m,y_m,z_m rows on a
        regular grid (any order)."""
        path = Path(path)
        if not path.is_file():
            raise TerrainError(path, "heightmap file not found; give an .npz (x_m, y_m, z_m) or a CSV x_m,y_m,z_m")
        if path.suffix.lower() == ".npz":
            try:
                with np.load(path, allow_pickle=False) as data:
                    return cls(data["x_m"], data["y_m"], data["z_m"], source=str(path))
            except TerrainError:
                raise
            except Exception as e:  # noqa: BLE001 - zipfile and numpy raise many kinds of errors
                raise TerrainError(path, f"is not a heightmap .npz with x_m, y_m, z_m ({type(e).__name__})") from e
        from .io import read_csv_numbers

        try:
            rows = read_csv_numbers(path)
        except (OSError, UnicodeDecodeError, ValueError) as e:
            raise TerrainError(path, f"{e}; expected columns x_m,y_m,z_m") from e
        if rows.ndim != 2 or rows.shape[1] != 3 or rows.shape[0] < 16:
            raise TerrainError(path, "a heightmap CSV needs columns x_m,y_m,z_m and at least 4 x 4 grid points")
        xs, ys = np.unique(rows[:, 0]), np.unique(rows[:, 1])
        if xs.size * ys.size != rows.shape[0]:
            raise TerrainError(path, f"the points are not a regular grid ({rows.shape[0]} points, {xs.size} x "
                               f"values, {ys.size} y values); give every (x, y) pair of the grid once")
        z = np.full((ys.size, xs.size), np.nan)
        z[np.searchsorted(ys, rows[:, 1]), np.searchsorted(xs, rows[:, 0])] = rows[:, 2]
        if np.isnan(z).sum() > np.isnan(rows[:, 2]).sum():
            raise TerrainError(path, "the points are not a regular grid (a pair repeats); give every (x, y) once")
        return cls(xs, ys, z, source=str(path))


def _regular(nodes):
    """(origin, step) of evenly spaced nodes (to 1e-9 of the step), else None."""
    step = np.diff(nodes)
    if nodes.size < 4 or np.max(np.abs(step - step.mean())) > 1e-9 * step.mean():
        return None
    return float(nodes[0]), float(step.mean())


def make_terrain(slope_deg: float | None = None, profile=None) -> Surface:
    """Terrain from CLI-style options: a profile file (or Terrain), else a slope in [deg], else flat ground."""
    if profile is not None and slope_deg not in (None, 0.0):
        raise TerrainError("terrain", "give either a slope or a profile, not both")
    if isinstance(profile, Surface):
        return profile
    if profile is not None:
        return Profile.from_csv(profile)
    return Plane(float(slope_deg or 0.0))
