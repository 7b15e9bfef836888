"""``study KIND``: the paper's parametric studies and the sweeps, as a typed request (:func:`.specs.study_options`)
run by a plain function below both faces; it returns the study's JSON contract and writes its files (CSV, JSON and
figures) in the request's output folder."""

from __future__ import annotations

from dataclasses import fields

FACE_ONLY = ("json",)
"""The request fields that say how a face shows the result, not what the study computes."""
MODEL_FIELDS = ("wheel", "forward", "package_dir", "lock_passive", "hold", "free_joints", "differential", "couple")
"""The request fields that say how the URDF becomes a rover (:func:`.specs.model_options`): they reach the study
as :func:`.model.model_options` gives them to ``analyze``."""


def study(request, progress=None) -> dict:
    """Run the study the request names (its command, "study alpha" ...) with its options; ``progress(done, total,
    stage=None)`` as the points finish."""
    from ..studies.command import run_study_command
    from .model import model_options

    kind = request.command.split()[-1]
    options = {f.name: getattr(request, f.name) for f in fields(request)
               if f.name not in FACE_ONLY and f.name not in MODEL_FIELDS}
    rover_options = None
    if hasattr(request, "forward"):  # every study but juno's reads its rover as analyze does
        rover_options = {k: v for k, v in model_options(request).items()
                         if k not in ("spatial", "steer", "hold_steering")}  # each study chooses its root itself
    return run_study_command(kind, progress=progress, rover_options=rover_options, **options)
