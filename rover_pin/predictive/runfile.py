"""Run files (.npz): a predictive run's time series with its rover name, URDF digest and text, and its CSV export.

Format version 1. Arrays: ``t`` (samples,), ``q`` (samples, nq), ``v`` (samples, nv), and per wheel (samples, wheels):
``sinkage_m``, ``slip``, ``traction_N``, ``compaction_resistance_N``, ``normal_N``, ``resisting_torque_Nm``,
``drawbar_pull_N``, ``drive_torque_Nm``; ``forward_speed_m_s`` (samples,). Metadata is one JSON string, ``meta``.
3-D runs (``meta["spatial"]``) add ``lateral_N`` and ``slip_angle_deg`` per wheel and ``com_in_world_m``
(samples, 3), and ``q`` holds free-flyer configurations (x, y, z [m], quaternion x, y, z, w, joints).
``meta["coordinates"]`` names the slots of q and v (:mod:`.runtable`), which the CSV and MATLAB exports use.
"""

from __future__ import annotations

import io
import json

import numpy as np

from ..errors import RunFileError  # noqa: F401 - re-exported for callers of this module
from ..io import atomic_write_bytes, atomic_write_text
from .simulate import OPTIONAL_SERIES, Run

FORMAT_VERSION = 1
SERIES = ("sinkage_m", "slip", "traction_N", "compaction_resistance_N", "normal_N", "resisting_torque_Nm",
          "drive_torque_Nm")
SPATIAL_SERIES = ("lateral_N", "slip_angle_deg", "com_in_world_m")
"""The 3-D runs' further series (:attr:`.dynamics3d.FreeFlyerRoot.run_series`; a test checks they agree). A run
file holds the series its run recorded, and a run read back has those it holds (None for the others)."""


def save_run(run: Run, path, summary: dict | None = None) -> None:
    """Write a run atomically (temporary file, then rename)."""
    meta = {"format": "rover-pin run", "format_version": FORMAT_VERSION, "rover": run.rover,
            "urdf_sha256": run.urdf_sha256, "soil": run.soil, "model": run.model, "terrain": run.terrain,
            "drive": run.drive, "wheel_joints": run.wheel_joints, "integration_wall_s": run.integration_wall_s,
            "rhs_calls": run.rhs_calls, "total_mass_kg": run.total_mass_kg, "partial": run.partial,
            "failure": run.failure, "summary": summary or {}, "spatial": run.spatial, "coordinates": run.coordinates,
            "summary_inputs": run.summary_inputs, "provenance": _provenance()}
    arrays = {name: getattr(run, name) for name in SERIES}
    for name in SPATIAL_SERIES + OPTIONAL_SERIES:
        if getattr(run, name) is not None:
            arrays[name] = getattr(run, name)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, meta=np.array(json.dumps(meta)), urdf=np.array(run.urdf_text), t=run.t, q=run.q,
                        v=run.v, forward_speed_m_s=run.forward_speed_m_s, drawbar_pull_N=run.drawbar_pull_N,
                        **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def _provenance() -> dict:
    from ..provenance import provenance

    return provenance()


def load_run(path) -> Run:
    """Read a run file.

    Raises:
        RunFileError: Missing, not a run file, corrupt, or written in another format version.
    """
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise RunFileError(path, "run file not found; a simulation writes one (rover_pin.predictive.runfile.save_run)")
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != "rover-pin run":
                raise RunFileError(path, "is not a rover-pin run file")
            if meta.get("format_version") != FORMAT_VERSION:
                raise RunFileError(path, f"has format version {meta.get('format_version')}; this rover-pin reads "
                                   f"version {FORMAT_VERSION}: re-run 'rover-pin simulate' to refresh it")
            arrays = {name: data[name] for name in ("t", "q", "v", "forward_speed_m_s", *SERIES)}
            for name in SPATIAL_SERIES + OPTIONAL_SERIES:  # runs without them (planar, or written before them)
                if name in data.files:
                    arrays[name] = data[name]
            urdf = str(data["urdf"])
    except RunFileError:
        raise
    except Exception as e:  # noqa: BLE001 - zipfile, numpy and json raise many kinds of errors on corrupt files
        raise RunFileError(path, f"is corrupt or not a run file ({type(e).__name__}: {e})") from e
    return Run(rover=meta["rover"], urdf_sha256=meta["urdf_sha256"], urdf_text=urdf, soil=meta["soil"],
               model=meta["model"], terrain=meta["terrain"], drive=meta["drive"], wheel_joints=meta["wheel_joints"],
               integration_wall_s=meta["integration_wall_s"], rhs_calls=meta["rhs_calls"],
               total_mass_kg=meta["total_mass_kg"], partial=meta["partial"], failure=meta["failure"],
               extras={"summary": meta.get("summary", {})}, spatial=bool(meta.get("spatial")),
               coordinates=meta.get("coordinates", []), summary_inputs=meta.get("summary_inputs", {}), **arrays)


def save_csv(run: Run, path) -> None:
    """The series as CSV with named columns (:mod:`.runtable`), one row per sample, written atomically."""
    from .runtable import run_columns

    header, table = run_columns(run)
    buffer = io.StringIO()
    np.savetxt(buffer, table, fmt="%.9g", delimiter=",", header=",".join(header), comments="")
    atomic_write_text(path, buffer.getvalue())


def save_mat(run: Run, path, summary: dict | None = None) -> None:
    """The same columns as a MATLAB file (scipy.io.savemat, format 5), written atomically.

    Variables: ``data`` (samples x columns), ``columns`` (a cell array of the column names), ``series`` (a struct
    with one field per column, named as MATLAB allows: :func:`.runtable.matlab_name`), ``wheel_joints``, and
    ``meta_json`` (the run's metadata: rover, URDF SHA-256, soil, terrain, drive, summary)."""
    from scipy.io import savemat

    from .runtable import matlab_name, run_columns

    header, table = run_columns(run)
    fields = [matlab_name(name) for name in header]
    series = {}
    for k, field in enumerate(fields):
        series.setdefault(field, table[:, k])
    meta = {"rover": run.rover, "urdf_sha256": run.urdf_sha256, "soil": run.soil, "model": run.model,
            "terrain": run.terrain, "drive": run.drive, "partial": run.partial, "failure": run.failure,
            "summary": summary if summary is not None else run.extras.get("summary", {})}
    buffer = io.BytesIO()
    savemat(buffer, {"data": table, "columns": np.array(header, dtype=object), "series": series,
                     "wheel_joints": np.array(run.wheel_joints, dtype=object), "meta_json": json.dumps(meta)},
            long_field_names=True, do_compression=True, oned_as="column")
    atomic_write_bytes(path, buffer.getvalue())
