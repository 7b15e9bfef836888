"""Soils for Bekker / Wong-Reece wheel models: a frozen dataclass, a built-in library, and TOML files.

Units are in the field names. Pressure-sinkage (Eq. 11 of the paper, Bekker's form):
``sigma = (kc / b + kphi) * zeta^n`` with zeta the local sinkage [m] and b the wheel width [m]. With
``pressure_form = "reece"`` the same fields are read as Reece's form ``sigma = (c kc + b kphi) (zeta / b)^n``, where
kc is Reece's k'c [-] and kphi is gamma k'phi [N/m^3] (used by the Wong-Reece check case in soils.md).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from ..errors import SoilError

SLIP_SINKAGE_MODELS = ("none", "lyasko", "ding")


@dataclass(frozen=True)
class Soil:
    """Terrain parameters.

    Attributes:
        name: Short name.
        n: Sinkage exponent [-].
        c_Pa: Cohesion [Pa].
        phi_deg: Internal friction angle [deg].
        kc_N_m_n1: Cohesive modulus kc [N/m^(n+1)] (Reece form: k'c [-]).
        kphi_N_m_n2: Frictional modulus kphi [N/m^(n+2)] (Reece form: gamma k'phi [N/m^3]).
        K_m: Shear deformation modulus K [m].
        c1: Wong-Reece maximum-stress angle coefficient, theta_m = (c1 + c2 i) theta_1 [-].
        c2: Wong-Reece coefficient [-].
        rear_ratio: Wong-Reece rear-angle ratio lambda, theta_2 = -acos(1 - lambda z / r) [-]; 0 gives theta_2 = 0.
        pressure_form: "bekker" (default) or "reece".
        source: Where the values come from, and which are assumed.
        K_y_m: Lateral shear deformation modulus K_y [m] (Janosi-Hanamoto for the lateral shear of the 3-D
            model); None (the default) takes K_m.
        density_kg_m3: Bulk density rho [kg/m^3], for the side-wall bulldozing of the 3-D model only (weight density
            rho g). 1600 kg/m^3 (Ishigami et al. 2007's value) unless given: an assumption for the library soils.
        slip_sinkage: How sinkage grows with slip under a load (equations in :mod:`.wheel`): "none" (the paper's
            model, the default), "lyasko" (Lyasko 2010) or "ding" (Ding et al. 2011, with ``n1``).
        n1: Ding's slip coefficient of the sinkage exponent, n(i) = n + n1 i for i >= 0 [-] (with "ding" only).
        lug_shear_fraction: Grousered wheels only: the soil shears at r_s = r + lambda h, a fraction lambda in
            [0, 1] of the lug height h beyond the rim (:mod:`.wheel`) [-]; 1 (the default) shears at the lug tips.
        reload_modulus_Pa_m: Multi-pass only: K_e [Pa/m], the slope of the soil's elastic unloading and
            reloading line in a rut (:mod:`.ruts`). 2e8 Pa/m unless given, the elastic stiffness of the
            Chrono::Vehicle SCM demonstrations for lunar-like soil: an assumption for the library soils.
        stress_model: The stress model the soil was identified with ("bekker" or "wong-reece"; ``rover-pin fit``
            writes it), which ``validate`` then uses unless told otherwise; None (the library soils) for either.
    """

    name: str
    n: float
    c_Pa: float
    phi_deg: float
    kc_N_m_n1: float
    kphi_N_m_n2: float
    K_m: float
    c1: float = 0.18
    c2: float = 0.32
    rear_ratio: float = 0.0
    pressure_form: str = "bekker"
    source: str = ""
    K_y_m: float | None = None
    density_kg_m3: float = 1600.0
    slip_sinkage: str = "none"
    n1: float = 0.0
    lug_shear_fraction: float = 1.0
    reload_modulus_Pa_m: float = 2e8
    stress_model: str | None = None

    def __post_init__(self):
        for f in ("n", "c_Pa", "phi_deg", "kc_N_m_n1", "kphi_N_m_n2", "K_m", "c1", "c2", "rear_ratio"):
            value = getattr(self, f)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise SoilError(self.name, f"{f} = {value!r} must be a finite number")
        if not 0.0 < self.n <= 3.0:
            raise SoilError(self.name, f"n = {self.n} must be in (0, 3]")
        if self.c_Pa < 0 or self.kc_N_m_n1 < 0 or self.kphi_N_m_n2 < 0:
            raise SoilError(self.name, "c_Pa, kc_N_m_n1 and kphi_N_m_n2 must be >= 0")
        if not 0.0 <= self.phi_deg < 90.0:
            raise SoilError(self.name, f"phi_deg = {self.phi_deg} must be in [0, 90)")
        if self.K_m <= 0:
            raise SoilError(self.name, f"K_m = {self.K_m} must be > 0")
        if self.K_y_m is not None and (isinstance(self.K_y_m, bool) or not isinstance(self.K_y_m, (int, float))
                                       or not math.isfinite(self.K_y_m) or self.K_y_m <= 0):
            raise SoilError(self.name, f"K_y_m = {self.K_y_m!r} must be a finite number > 0 (omit it to use K_m)")
        if isinstance(self.density_kg_m3, bool) or not isinstance(self.density_kg_m3, (int, float)) or not (
                math.isfinite(self.density_kg_m3) and self.density_kg_m3 > 0):
            raise SoilError(self.name, f"density_kg_m3 = {self.density_kg_m3!r} must be a finite number > 0")
        if self.kc_N_m_n1 == 0 and self.kphi_N_m_n2 == 0:
            raise SoilError(self.name, "kc_N_m_n1 and kphi_N_m_n2 cannot both be 0 (the soil would carry no load)")
        if not 0.0 <= self.rear_ratio <= 1.0:
            raise SoilError(self.name, f"rear_ratio = {self.rear_ratio} must be in [0, 1]")
        if self.slip_sinkage not in SLIP_SINKAGE_MODELS:
            raise SoilError(self.name, f"slip_sinkage = {self.slip_sinkage!r} must be one of "
                            f"{', '.join(SLIP_SINKAGE_MODELS)}")
        if isinstance(self.n1, bool) or not isinstance(self.n1, (int, float)) or not math.isfinite(self.n1):
            raise SoilError(self.name, f"n1 = {self.n1!r} must be a finite number")
        if self.slip_sinkage == "ding" and not 0.0 < self.n + self.n1 <= 3.0:
            raise SoilError(self.name, f"n + n1 = {self.n + self.n1} must be in (0, 3] (the exponent at slip 1)")
        if isinstance(self.lug_shear_fraction, bool) or not isinstance(self.lug_shear_fraction, (int, float)) or not (
                0.0 <= self.lug_shear_fraction <= 1.0):
            raise SoilError(self.name, f"lug_shear_fraction = {self.lug_shear_fraction!r} must be in [0, 1]")
        if isinstance(self.reload_modulus_Pa_m, bool) or not isinstance(self.reload_modulus_Pa_m, (int, float)) or not (
                math.isfinite(self.reload_modulus_Pa_m) and self.reload_modulus_Pa_m > 0):
            raise SoilError(self.name, f"reload_modulus_Pa_m = {self.reload_modulus_Pa_m!r} must be a finite number > 0")
        if self.stress_model not in (None, "bekker", "wong-reece"):
            raise SoilError(self.name, f"stress_model = {self.stress_model!r} must be 'bekker' or 'wong-reece'")
        if self.pressure_form not in ("bekker", "reece"):
            raise SoilError(self.name, f"pressure_form = {self.pressure_form!r} must be 'bekker' or 'reece'")
        if self.slip_sinkage == "ding" and self.pressure_form == "reece":
            raise SoilError(self.name, "slip_sinkage = 'ding' needs pressure_form = 'bekker' (Reece's modulus "
                            "holds b^n, which Ding's slip-dependent exponent would change)")

    @property
    def lateral_K_m(self) -> float:
        """K_y [m]: the lateral shear modulus, K_m unless K_y_m is given."""
        return self.K_m if self.K_y_m is None else float(self.K_y_m)

    per_state = False
    """One soil for every wheel state (:class:`~.soil_columns.SoilColumns` holds one per state): the wheel kernels
    ask this, not the type."""

    def take(self, index) -> "Soil":
        """The soil of the states ``index``: this one (a soil is the same for every state)."""
        return self

    def modulus(self, width_m):
        """Pressure modulus k such that sigma = k zeta^n [N/m^(n+2)], for a wheel of width b [m]."""
        if self.pressure_form == "bekker":
            return self.kc_N_m_n1 / width_m + self.kphi_N_m_n2
        return (self.c_Pa * self.kc_N_m_n1 + width_m * self.kphi_N_m_n2) / width_m**self.n

    def with_values(self, **changes) -> "Soil":
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)


def _wong(name, n, kc_k, kphi_k, c_k, phi, K, note):
    return Soil(name, n, c_k * 1e3, phi, kc_k * 1e3, kphi_k * 1e3, K,
                source=f"J. Y. Wong, Theory of Ground Vehicles (Wiley), Bekker-type values; {note}")


LIBRARY: dict[str, Soil] = {s.name: s for s in [
    Soil("paper-table1", 1.0, 800.0, 37.2, 1370.0, 814e3, 0.025, c1=0.40, c2=0.15, rear_ratio=0.0,
         source="Paper Table 1 (Ishigami et al. 2007 lunar regolith simulant, K from the paper); c1, c2 are "
                "Ishigami's a0 = 0.40, a1 = 0.15; rear_ratio 0 (theta_2 = 0, as the paper's Bekker model)"),
    _wong("dry-sand", 1.1, 0.99, 1528.43, 1.04, 28.0, 0.025, "Land Locomotion Lab dry sand; K assumed 25 mm (loose)"),
    _wong("sandy-loam-lll-15", 0.7, 5.27, 1515.04, 1.72, 29.0, 0.015, "LLL 15% moisture; K assumed 15 mm"),
    _wong("sandy-loam-lll-22", 0.2, 2.56, 43.12, 1.38, 38.0, 0.015, "LLL 22% moisture; K assumed 15 mm"),
    _wong("sandy-loam-michigan-11", 0.9, 52.53, 1127.97, 4.83, 20.0, 0.015, "Michigan 11%; K assumed 15 mm"),
    _wong("sandy-loam-michigan-23", 0.4, 11.42, 808.96, 9.65, 35.0, 0.015, "Michigan 23%; K assumed 15 mm"),
    _wong("clayey-soil-thailand-38", 0.5, 13.19, 692.15, 4.14, 13.0, 0.006, "Thailand 38%; K assumed 6 mm (clay)"),
    _wong("clayey-soil-thailand-55", 0.7, 16.03, 1262.53, 2.07, 10.0, 0.006, "Thailand 55%; K assumed 6 mm (clay)"),
    _wong("heavy-clay-wes-25", 0.13, 12.70, 1555.95, 68.95, 34.0, 0.006, "WES 25%; K assumed 6 mm (clay)"),
    _wong("lean-clay-wes-22", 0.2, 16.43, 1724.69, 68.95, 20.0, 0.006, "WES 22%; K assumed 6 mm (clay)"),
    _wong("lete-sand", 0.79, 102.0, 5301.0, 1.3, 31.1, 0.012, "LETE sand; K 12 mm as in the Chrono demo"),
    _wong("upland-sandy-loam-51", 1.10, 74.6, 2080.0, 3.3, 33.7, 0.015, "upland sandy loam 51%; K assumed 15 mm"),
    _wong("snow-us", 1.6, 4.37, 196.72, 1.03, 19.7, 0.025, "US snow; K assumed 25 mm"),
    Soil("lunar-nominal", 1.0, 170.0, 35.0, 1.4e3, 820e3, 0.018,
         source="Nominal lunar soil: Bekker's values, as used by Ding et al. (2015) for planetary rover wheels"),
    Soil("hit-lss1", 1.10, 250.0, 31.9, 15.6e3, 2407.4e3, 0.010, source="HIT-LSS1 lunar soil simulant (Harbin Institute of Technology), as used in Ding et al.'s wheel "
                "studies; the publication of this exact set is not identified: check before relying on it"),
    Soil("dlr-mars", 0.8, 300.0, 17.8, 5.79e3, 180e3, 0.010,
         source="DLR Mars soil simulant (German Aerospace Center), values as collected from public "
                "terramechanics code; the publication is not identified, and K is not given: assumed 10 mm"),
    Soil("azimi-2013", 0.8, 234.0, 30.0, 0.0, 4.1e5, 0.013, c1=0.18, c2=0.32, pressure_form="reece",
         source="Wong-Reece code-to-code check case of Azimi, Kovecses and Angeles (2013), Reece's pressure form"),
]}


SOIL_COLUMNS = (
    # (header, field, format): one format per column, so that a column reads down
    ("n [-]", "n", "{:.2f}"), ("c [Pa]", "c_Pa", "{:.0f}"), ("phi [deg]", "phi_deg", "{:.1f}"),
    ("kc [N/m^(n+1)]", "kc_N_m_n1", "{:.3e}"), ("kphi [N/m^(n+2)]", "kphi_N_m_n2", "{:.3e}"),
    ("K [mm]", "K_m", "{:.1f}"),
)
"""The soil table's columns (``rover-pin soils`` and the report). K is shown in mm (the field holds metres)."""


def soil_table_row(soil: Soil) -> list[str]:
    """One row of the soil table: the name, then :data:`SOIL_COLUMNS` formatted."""
    return [soil.name] + [fmt.format(getattr(soil, f) * (1e3 if f == "K_m" else 1.0)) for _, f, fmt in SOIL_COLUMNS]


def soil_sha256(soil: Soil) -> str:
    """SHA-256 of the soil's canonical TOML (:func:`soil_to_toml`): equal values give equal digests."""
    import hashlib

    return hashlib.sha256(soil_to_toml(soil).encode("utf-8")).hexdigest()


def soil_to_toml(soil: Soil) -> str:
    """The soil as a TOML ``[soil]`` table that :func:`load_soil` reads back (fields left at None are omitted)."""
    import json

    lines = ["[soil]"]
    for name, value in soil.to_dict().items():
        if value is None:
            continue
        lines.append(f"{name} = {json.dumps(value) if isinstance(value, str) else repr(float(value))}")
    return "\n".join(lines) + "\n"


def toml_loads(text: str) -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    return tomllib.loads(text)


def soil_from_mapping(data: dict, name: str, source: str) -> Soil:
    """Build a soil from a mapping of field names (validated; unknown or missing fields are refused)."""
    known = {f.name for f in fields(Soil)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise SoilError(source, f"unknown field(s) {', '.join(unknown)}; known fields: {', '.join(sorted(known))}")
    required = ["n", "c_Pa", "phi_deg", "kc_N_m_n1", "kphi_N_m_n2", "K_m"]
    missing = [f for f in required if f not in data]
    if missing:
        raise SoilError(source, f"missing field(s) {', '.join(missing)}")
    values = dict(data)
    values.setdefault("name", name)
    values.setdefault("source", source)
    return Soil(**values)


def load_soil(name_or_file) -> Soil:
    """A library soil by name, or a soil from a TOML file (a ``[soil]`` table or top-level fields).

    Raises:
        SoilError: Unknown name (the message lists the library), unreadable, malformed or incomplete TOML.
    """
    if isinstance(name_or_file, Soil):
        return name_or_file
    text = str(name_or_file)
    if text in LIBRARY:
        return LIBRARY[text]
    path = Path(text)
    if path.suffix.lower() == ".toml" or path.exists():
        if not path.is_file():
            raise SoilError(text, "soil file not found")
        try:
            data = toml_loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as e:
            raise SoilError(text, f"cannot read the file: {e}") from e
        except ValueError as e:  # tomllib.TOMLDecodeError is a ValueError
            raise SoilError(text, f"malformed TOML ({e})") from e
        table = data.get("soil", data)
        if not isinstance(table, dict):
            raise SoilError(text, "expected a [soil] table")
        return soil_from_mapping(table, name=path.stem, source=str(path))
    raise SoilError(text, f"unknown soil; known soils: {', '.join(LIBRARY)} (or give a .toml file)")
