"""Soil parameters per wheel state: one array per :class:`~.soil.Soil` field, for batches over many soils.

:func:`~.wheel.wheel_forces` takes a :class:`SoilColumns` wherever it takes a :class:`~.soil.Soil`; state k then sees
the soil of column k (units as in the field names of :class:`~.soil.Soil`). The choice of model (``pressure_form``,
``slip_sinkage``) is shared by every state. The lateral (3-D) terms take a single :class:`~.soil.Soil` only.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..errors import SoilError
from .soil import Soil

NUMERIC_FIELDS = ("n", "c_Pa", "phi_deg", "kc_N_m_n1", "kphi_N_m_n2", "K_m", "c1", "c2", "rear_ratio", "n1",
                  "lug_shear_fraction", "reload_modulus_Pa_m")
"""The fields of :class:`~.soil.Soil` that the wheel model reads, one 1-D array each in :class:`SoilColumns`."""


@dataclass(frozen=True, eq=False)
class SoilColumns:
    """Soils per state: each numeric field an array (states,), each validated as a :class:`~.soil.Soil`."""

    name: str
    n: np.ndarray
    c_Pa: np.ndarray
    phi_deg: np.ndarray
    kc_N_m_n1: np.ndarray
    kphi_N_m_n2: np.ndarray
    K_m: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    rear_ratio: np.ndarray
    n1: np.ndarray
    lug_shear_fraction: np.ndarray
    reload_modulus_Pa_m: np.ndarray
    pressure_form: str = "bekker"
    slip_sinkage: str = "none"
    per_state = True
    """A soil per wheel state (as :attr:`.soil.Soil.per_state` says for one soil)."""

    def modulus(self, width_m):
        """Pressure modulus k per state [N/m^(n+2)] (as :meth:`.soil.Soil.modulus`)."""
        return Soil.modulus(self, width_m)

    def take(self, index) -> "SoilColumns":
        """The columns of the states ``index`` (an index array or a boolean mask)."""
        return SoilColumns(self.name, *(getattr(self, f)[index] for f in NUMERIC_FIELDS),
                           pressure_form=self.pressure_form, slip_sinkage=self.slip_sinkage)

    def __len__(self) -> int:
        return self.n.size


def soil_columns(soils, index=None) -> SoilColumns:
    """Columns of the soils, state k taking ``soils[index[k]]`` (default: one state per soil).

    Raises:
        SoilError: No soils, or soils that differ in ``pressure_form`` or ``slip_sinkage``.
    """
    soils = list(soils)
    if not soils:
        raise SoilError("batch", "needs at least one soil")
    for key in ("pressure_form", "slip_sinkage"):
        kinds = {getattr(s, key) for s in soils}
        if len(kinds) > 1:
            raise SoilError(soils[0].name, f"every soil of a batch needs the same {key}, got {sorted(kinds)}")
    names = {f.name for f in fields(Soil)}
    if not set(NUMERIC_FIELDS) <= names:  # a guard for a renamed Soil field
        raise SoilError("batch", f"Soil lacks {sorted(set(NUMERIC_FIELDS) - names)}")
    index = np.arange(len(soils)) if index is None else np.asarray(index, dtype=int)
    table = np.array([[float(getattr(s, f)) for f in NUMERIC_FIELDS] for s in soils])[index]
    return SoilColumns(f"{len(soils)} soils", *table.T.copy(), pressure_form=soils[0].pressure_form,
                       slip_sinkage=soils[0].slip_sinkage)


def soil_of_states(soil, index):
    """The soil of the states ``index``: a single :class:`~.soil.Soil` as it is, soil columns cut to those states."""
    return soil.take(index)
