"""The golden cases: CLI runs whose ``--json`` output was recorded from main before the one-geometry redesign
(``tools/gen_golden.py`` wrote ``tests/data/golden.json``). ``tests/test_golden.py`` checks that today's code gives
the same numbers (issue 24), to the tolerances of :data:`TOLERANCE` (issue 37).

The terrain files are written afresh from closed forms, so the cases need no stored data but the answers.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

URDF_DIR = Path(__file__).resolve().parent.parent / "urdf"


def write_terrain_files(folder: Path) -> dict:
    """A bumpy height profile (x_m, z_m) and a heightmap with a cross slope and a bump, as CSV and npz."""
    folder = Path(folder)
    profile = folder / "profile.csv"
    x = np.linspace(-3.0, 3.0, 61)
    z = 0.04 * np.sin(1.3 * x) + 0.05 * x
    profile.write_text("x_m,z_m\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(x, z)), encoding="utf-8")
    heightmap = folder / "heightmap.npz"
    xs, ys = np.linspace(-3.0, 3.0, 41), np.linspace(-2.0, 2.0, 31)
    X, Y = np.meshgrid(xs, ys)
    Z = 0.08 * X + 0.05 * Y + 0.03 * np.exp(-((X - 0.3) ** 2 + (Y + 0.2) ** 2) / 0.3)
    np.savez(heightmap, x_m=xs, y_m=ys, z_m=Z)
    return {"PROFILE": str(profile), "HEIGHTMAP": str(heightmap)}


def _u(name):
    return str(URDF_DIR / f"{name}.urdf")


PLANAR = {
    "rover2d_accel": ["analyze", _u("rover2d"), "--accel", "0.3", "--indicators"],
    "rover2d_torque_slope": ["analyze", _u("rover2d"), "--torque", "5", "--slope", "10"],
    "rover2d_drawbar_height": ["analyze", _u("rover2d"), "--drawbar", "10", "--drawbar-height", "0.05"],
    "juno_accel": ["analyze", _u("juno"), "--accel", "0.2", "--indicators"],
    "juno_alpha_slope": ["analyze", _u("juno"), "--alpha", "1.5", "--slope", "15", "--speed", "0.1"],
    "juno_profile": ["analyze", _u("juno"), "--terrain-profile", "PROFILE", "--x", "0.4", "--accel", "0.1",
                     "--ignore-mimic"],
    "juno_com_shift": ["analyze", _u("juno"), "--com-shift", "0.05", "--slope", "5"],
    "rocker_bogie_accel": ["analyze", _u("rocker_bogie"), "--accel", "0.1", "--indicators"],
    "rocker_bogie_slope_drawbar": ["analyze", _u("rocker_bogie"), "--slope", "8", "--drawbar", "20"],
    "rocker_bogie_split": ["analyze", _u("rocker_bogie"), "--split", "1,2,3", "--torque", "9"],
}

SPATIAL = {
    "juno_3d": ["analyze", _u("juno"), "--3d", "--accel", "0.2"],
    "juno_3d_slope_heading": ["analyze", _u("juno"), "--3d", "--slope", "10", "--heading", "30"],
    "rocker_bogie_3d_slope": ["analyze", _u("rocker_bogie"), "--3d", "--slope", "12", "--heading", "45",
                              "--accel", "0.05"],
    "juno_3d_profile": ["analyze", _u("juno"), "--3d", "--terrain-profile", "PROFILE", "--x", "0.4"],
    "rocker_bogie_3d_heightmap": ["analyze", _u("rocker_bogie"), "--3d", "--heightmap", "HEIGHTMAP", "--x", "0.2",
                                  "--heading", "20"],
    "juno_3d_heightmap_stiffness": ["analyze", _u("juno"), "--3d", "--heightmap", "HEIGHTMAP", "--stiffness",
                                    "1,2,1,2"],
    "juno_3d_heightmap_y_speed": ["analyze", _u("juno"), "--3d", "--heightmap", "HEIGHTMAP", "--y", "0.3",
                                  "--torque", "4"],
    "juno_stability": ["stability", _u("juno"), "--headings", "0:360:9", "--mu", "0.6"],
}

TOLERANCE = {"planar": 1e-9, "spatial": 1e-9}
"""Relative tolerance of each kind's numbers. Not 1e-12: the reactions come out of a KKT solve whose condition
number is 1e3-1e4 on these rovers, so a BLAS that takes another kernel (OpenBLAS with its default core type, say)
moves them by ~1e-16 · cond ≈ 1e-12 relative; 1e-9 is well above that and far below any change of the physics
(a moved wheel, a changed mass or a wrong sign moves them by 1e-3 or more). Forces also get an absolute floor of
1e-9 of the largest wheel load (:func:`load_scale_N`), for components that are zero by symmetry."""


def cases():
    """(name, kind, argv with placeholders) of every golden case."""
    return ([(name, "planar", argv) for name, argv in PLANAR.items()]
            + [(name, "spatial", argv) for name, argv in SPATIAL.items()])


def substitute(argv, files: dict) -> list[str]:
    return [files.get(a, a) for a in argv]


def load_scale_N(recorded) -> float:
    """The largest wheel normal load of a recorded answer [N] (0 if it has no wheels)."""
    wheels = recorded.get("wheels") if isinstance(recorded, dict) else None
    return max((abs(w["normal_N"]) for w in wheels or [] if isinstance(w.get("normal_N"), float)), default=0.0)


def differences(expected, actual, rtol: float, atol: float = 1e-12, path: str = "",
                force_atol_N: float | None = None) -> list[str]:
    """Where two JSON values differ: numbers beyond rtol·|expected| + atol, anything else that is not equal.

    ``force_atol_N`` replaces atol for the forces (fields whose name ends in ``_N``), and as its moment at 1 m for
    the torques (``_Nm``): a component that is zero by symmetry (the lateral reactions of a symmetric rover on an
    extruded profile, Juno's coupling torques) is rounding of the solve, so it is compared with the loads' scale,
    not with its own size."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = [f"{path}.{k}: missing" for k in expected if k not in actual]
        for k in expected:
            if k in actual:
                out += differences(expected[k], actual[k], rtol, atol, f"{path}.{k}", force_atol_N)
        return out
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{path}: {len(expected)} items, now {len(actual)}"]
        return [d for i, (e, a) in enumerate(zip(expected, actual)) for d in
                differences(e, a, rtol, atol, f"{path}[{i}]", force_atol_N)]
    numbers = (int, float)
    if (isinstance(expected, numbers) and isinstance(actual, numbers) and not isinstance(expected, bool)
            and not isinstance(actual, bool)):
        field = path.rsplit(".", 1)[-1].split("[", 1)[0]
        if force_atol_N is not None and field.endswith("_N"):
            atol = force_atol_N
        elif force_atol_N is not None and (field.endswith("_Nm") or "torques_Nm" in field):
            atol = force_atol_N * 1.0  # a moment of that load at 1 m: torques that are zero by symmetry
        if math.isclose(expected, actual, rel_tol=rtol, abs_tol=atol):
            return []
        return [f"{path}: {expected!r}, now {actual!r}"]
    return [] if expected == actual else [f"{path}: {expected!r}, now {actual!r}"]
