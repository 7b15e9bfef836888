"""``study KIND``: the paper's parametric studies and the sweeps, as a typed request (:func:`.specs.study_options`)
run by a plain function below both faces; it returns the study's JSON contract and writes its files (CSV, JSON and
figures) in the request's output folder."""

from __future__ import annotations

from dataclasses import fields

FACE_ONLY = ("json",)
"""The request fields that say how a face shows the result, not what the study computes."""


def study(request, progress=None) -> dict:
    """Run the study the request names (its command, "study alpha" ...) with its options; ``progress(done, total,
    stage=None)`` as the points finish."""
    from ..studies.command import run_study_command

    kind = request.command.split()[-1]
    options = {f.name: getattr(request, f.name) for f in fields(request) if f.name not in FACE_ONLY}
    return run_study_command(kind, progress=progress, **options)
