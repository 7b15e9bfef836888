"""Terramechanics of a rigid wheel on soft soil (knows nothing of Pinocchio).

* :mod:`.soil`: the :class:`Soil` dataclass, the built-in library and TOML soils.
* :mod:`.wheel`: vectorised Bekker and Wong-Reece forces, slip and its regularisation.
* :mod:`.problems`: static sinkage, slip curves, and the :class:`Wheel` object.
"""

from .problems import Wheel, bekker_sinkage_approximation, critical_damping_Ns_m, static_sinkage
from .soil import LIBRARY, Soil, load_soil, soil_from_mapping
from .wheel import WheelForces, slip_from_speeds, stress_distribution, wheel_forces

__all__ = ["LIBRARY", "Soil", "Wheel", "WheelForces", "bekker_sinkage_approximation", "critical_damping_Ns_m",
           "load_soil", "soil_from_mapping", "slip_from_speeds", "static_sinkage", "stress_distribution", "wheel_forces"]
