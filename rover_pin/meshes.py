"""Mesh files referenced by URDFs: where they are, and the wheel size a mesh gives.

A URDF names a mesh as a relative path (to the URDF's folder), an absolute path or ``file://`` URI, or
``package://NAME/REST``. A package is found through ``package_dirs`` {NAME: folder} first, then the ROS convention:
each folder of the ``ROS_PACKAGE_PATH`` environment variable that holds a subfolder NAME, then the ``share`` folders
of this Python environment (where example-robot-data installs its ``example-robot-data`` package, so its URDFs'
``package://example-robot-data/...`` meshes resolve), then next to the URDF. trimesh (which yourdfpy brings) reads the
file, and is imported only when a mesh wheel is measured.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import URDFError


def resolve_mesh(filename: str, urdf_dir: Path | None, package_dirs: dict | None = None) -> Path | None:
    """The file a URDF mesh name points to, or None when it cannot be found."""
    return next((c for c in mesh_candidates(filename, urdf_dir, package_dirs) if c.is_file()), None)


def mesh_candidates(filename: str, urdf_dir: Path | None, package_dirs: dict | None = None) -> list[Path]:
    """The files a URDF mesh name may be, in the order :func:`resolve_mesh` tries them."""
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://"):].partition("/")
        folders = []
        if package_dirs and package in package_dirs:
            folders.append(Path(package_dirs[package]))
        for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
            if entry:
                folders.append(Path(entry) / package)
        folders += [share / package for share in share_folders()]
        if urdf_dir is not None:  # a package checked out next to (or above) the URDF's folder
            folders += [urdf_dir / package, urdf_dir.parent / package, urdf_dir.parent.parent / package]
        candidates = [folder / rest for folder in folders]
    else:
        path = Path(filename[len("file://"):] if filename.startswith("file://") else filename)
        candidates = [path] if path.is_absolute() else ([urdf_dir / path] if urdf_dir is not None else [])
    return candidates


def share_folders() -> list[Path]:
    """The ``share`` folders of this Python environment: sys.prefix's, and cmeel's (pip's example-robot-data and
    Pinocchio wheels put their data under site-packages/cmeel.prefix/share)."""
    import sys
    import sysconfig

    candidates = [Path(sys.prefix) / "share", Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"]
    return [c for c in candidates if c.is_dir()]


def missing_meshes(filenames, urdf_dir: Path | None, package_dirs: dict | None = None) -> list[str]:
    """The mesh names among ``filenames`` that :func:`resolve_mesh` cannot find (each once, in order)."""
    return [name for name in dict.fromkeys(filenames) if resolve_mesh(name, urdf_dir, package_dirs) is None]


def wheel_size_from_mesh(path: Path, scale, origin: np.ndarray, axis: np.ndarray, link: str) -> tuple:
    """Radius [m], width [m] and off-axis offset [m] of a wheel mesh about a joint axis.

    Args:
        path: The mesh file.
        scale: The URDF mesh scale (3,).
        origin: The collision origin in the joint (link) frame, 4x4.
        axis: Unit joint axis in the joint frame.
        link: The link's name (for messages).

    The radius is the largest distance of a vertex from the axis, the width the vertex extent along it, and the
    offset the distance of the vertices' bounding-box centre from the axis (about 0 for a wheel centred on it).
    """
    try:
        import trimesh

        mesh = trimesh.load(str(path), force="mesh")
        vertices = np.asarray(mesh.vertices, dtype=float)
    except Exception as e:  # noqa: BLE001 - trimesh raises many kinds of errors on bad files
        raise URDFError(path, f"cannot read the mesh of wheel link '{link}' ({type(e).__name__})") from e
    if vertices.ndim != 2 or vertices.shape[0] < 3 or not np.all(np.isfinite(vertices)):
        raise URDFError(path, f"the mesh of wheel link '{link}' has no usable vertices")
    points = (vertices * np.asarray(scale, dtype=float)) @ origin[:3, :3].T + origin[:3, 3]
    along = points @ axis
    radial = points - np.outer(along, axis)
    centre = 0.5 * (radial.min(axis=0) + radial.max(axis=0))
    radius = float(np.max(np.linalg.norm(radial - centre, axis=1)))
    return radius, float(along.max() - along.min()), float(np.linalg.norm(centre))
