"""rover-pin: observative and predictive analysis of wheeled rovers on soft soil, built on Pinocchio.

The public API is imported lazily so that ``import rover_pin`` stays cheap:

    >>> from rover_pin import load_rover, analyze
    >>> result = analyze(load_rover("urdf/rover2d.urdf"), accel_m_s2=0.2)
"""

__version__ = "0.1.0"

_API = {
    "load_rover": ("rover_pin.model", "load_rover"),
    "Rover": ("rover_pin.model", "Rover"),
    "analyze": ("rover_pin.observative", "analyze"),
    "ObservativeProblem": ("rover_pin.observative", "ObservativeProblem"),
    "ObservativeResult": ("rover_pin.observative", "ObservativeResult"),
    "split_weights": ("rover_pin.observative", "split_weights"),
    "Surface": ("rover_pin.terrain", "Surface"),
    "Plane": ("rover_pin.terrain", "Plane"),
    "Slope": ("rover_pin.terrain", "Slope"),
    "Flat": ("rover_pin.terrain", "Flat"),
    "Profile": ("rover_pin.terrain", "Profile"),
    "Heightmap": ("rover_pin.terrain", "Heightmap"),
    "indicators": ("rover_pin.indicators", "indicators"),
}


def __getattr__(name):
    if name in _API:
        import importlib

        module, attribute = _API[name]
        return getattr(importlib.import_module(module), attribute)
    raise AttributeError(f"module 'rover_pin' has no attribute {name!r}")


__all__ = sorted(_API) + ["__version__"]
