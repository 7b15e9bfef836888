"""The study command as a function: build a study's tasks, run them, write CSV, JSON and figures."""

from __future__ import annotations

STUDY_PARAMETER = {"alpha": "alpha", "radius": "radius_m", "com": "com_x_m"}


def run_study_command(kind, urdf=None, values=None, soil=None, soils=None, field="kphi_N_m_n2", alphas="0:2:5",
                      speed_control=None, drawbar=0.0, condition="equal-power", samples=20, soil_ranges=None,
                      seed=0, duration=None, jobs=None, scheduler=None, cache=None, out=None, progress=None,
                      slips=None, no_multi_pass=False, rover_options=None) -> dict:
    """The ``study`` subcommand as a function (also used by ``report``): returns the study and writes its files.

    ``rover_options`` are :func:`rover_pin.model.rover_from_urdf_bytes`'s keyword arguments (the request's --wheel,
    --forward, --hold, --differential ..., as :func:`rover_pin.commands.model.model_options` gives them to
    ``analyze``): they travel with every point to the workers and are part of its cache key. A rover that
    ``analyze`` refuses (a mechanism that cannot stand) is refused in the same words. A study whose every point
    fails is a :class:`~rover_pin.errors.SimulationError` with the first point's reason."""
    from pathlib import Path

    from ..errors import InputError, OptionError
    from ..io import atomic_write_text, dumps
    from ..model import read_urdf_bytes, rover_from_urdf_bytes
    from ..observative import check_stands
    from . import paper
    from .figures import juno_figure, study_figure
    from ..terramechanics import load_soil

    out = Path(out or f"study-{kind}")
    if not out.parent.exists():
        raise OptionError("out", str(out), f"folder {out.parent} does not exist")
    if kind == "juno":
        from ..shipped import resolve_urdf, shipped_urdf

        a_path = resolve_urdf(urdf) if urdf else shipped_urdf("juno")
        b_path = a_path.with_name(a_path.stem + "_b.urdf") if urdf else shipped_urdf("juno_b")
        soil_obj = load_soil(soil or "dry-sand")
        study = paper.juno_study(read_urdf_bytes(a_path).decode(), read_urdf_bytes(b_path).decode(), soil_obj,
                                 condition=condition, multi_pass=not no_multi_pass)
        out.mkdir(parents=True, exist_ok=True)
        rows = ["name,normal_difference_N,drawbar_pull_N,measured_drawbar_pull_N,slip,motor_torque_Nm"] + [
            f"{c['name']},{c['normal_difference_N']:.6g},{c['drawbar_pull_N']:.6g},{c['measured_drawbar_pull_N']},"
            f"{c['slip']:.6g},{c['motor_torque_Nm']:.6g}" for c in study["configurations"]]
        atomic_write_text(out / "juno.csv", "\n".join(rows) + "\n")
        gains = ["model,multi_pass,shear_memory,drawbar_pull_a_N,drawbar_pull_b_N,gain_b_over_a,measured_gain_b_over_a"]
        gains += [f"{g['model']},{int(g['multi_pass'])},{int(g['shear_memory'])},{g['drawbar_pull_a_N']:.6g},"
                  f"{g['drawbar_pull_b_N']:.6g},{g['gain_b_over_a']:.6g},{g['measured_gain_b_over_a']:.6g}"
                  for g in study["gains"]]
        atomic_write_text(out / "juno_gains.csv", "\n".join(gains) + "\n")
        atomic_write_text(out / "juno.json", dumps(study))
        juno_figure(study, [out / "juno.png", out / "juno.svg", out / "juno.pdf"])
        return study
    if not urdf:
        raise InputError(f"study {kind} needs a URDF, e.g. urdf/rover2d.urdf")
    from ..shipped import resolve_urdf

    # meshes named relative to the URDF resolve in the workers too
    options = {"urdf_dir": str(resolve_urdf(urdf).resolve().parent), **(rover_options or {})}
    if kind == "traverse":
        return _traverse(urdf, soil, values, speed_control, duration, out, progress, options)
    if kind == "com" and condition == "equal-slip":
        return _com_equal_slip(urdf, soil, values, slips, out, progress, options)
    text = read_urdf_bytes(urdf).decode("utf-8")
    rover = rover_from_urdf_bytes(text.encode("utf-8"), source=str(urdf), **options)
    check_stands(rover)
    soil_obj = load_soil(soil or "paper-table1")
    _check_alpha_split(kind, rover, speed_control)
    defaults = {"alpha": "0:2:15", "radius": "0.1:0.25:7", "com": "-0.1:0.1:7", "soil": None}
    if kind == "soil":
        base = getattr(soil_obj, field, None)
        if base is None:
            raise OptionError("field", field, f"choose one of {', '.join(paper.FIELDS)}")
        vals = paper.value_range(values) if values else [0.5 * base, base, 2.0 * base]
        tasks = paper.soil_tasks(text, soil_obj, field, vals, paper.value_range(alphas), duration)
        parameter = "alpha"
    elif kind == "montecarlo":
        from .montecarlo import DEFAULT_RANGES

        ranges = {k: list(v) for k, v in DEFAULT_RANGES.items()}
        if soil_ranges:
            from ..terramechanics.soil import toml_loads

            try:
                ranges = toml_loads(Path(soil_ranges).read_text()).get("ranges", {})
            except (OSError, ValueError) as e:
                raise OptionError("soil_ranges", str(soil_ranges), f"cannot read it ({e})") from e
        tasks = paper.montecarlo_tasks(text, soil_obj, ranges, samples, seed, duration)
        parameter = "sample"
    else:
        vals = paper.value_range(values or defaults[kind])
        if kind == "alpha":
            tasks = paper.alpha_tasks(text, soil_obj, vals, duration)
            for other in (soils.split(",") if soils else []):
                extra_soil = load_soil(other)
                tasks += paper.alpha_tasks(text, extra_soil, vals, duration, extra={"soil": extra_soil.name})
                for t in tasks[-len(vals):]:
                    t["param"]["soil"] = extra_soil.name
        elif kind == "radius":
            tasks = paper.radius_tasks(text, soil_obj, vals, duration)
        else:
            tasks = paper.com_tasks(text, soil_obj, vals, duration, speed=speed_control, drawbar=drawbar,
                                    rover_options=options)
        parameter = STUDY_PARAMETER[kind]
    for task in tasks:
        task["rover_options"] = options
    out.mkdir(parents=True, exist_ok=True)
    study = paper.run_study(kind, tasks, rover.name, soil_obj, jobs=jobs, scheduler=scheduler,
                            cache_dir=cache or out / "cache", progress=progress)
    refuse_all_failed(study)
    if kind in ("alpha", "soil"):
        correlations, notes = paper.rank_correlations(study)
        study["rank_correlation_observative_tangential_vs_slip"] = correlations
        study["rank_correlation_notes"] = notes
    if kind == "com":
        from ..indicators import com_shift_equal_loads
        from ..observative import ObservativeProblem

        problem = ObservativeProblem(rover)
        study["com_shift_equal_loads_m"] = com_shift_equal_loads(problem, problem.solve(accel_m_s2=0.0))[
            "com_shift_equal_loads_m"]
    if kind == "montecarlo":
        from .montecarlo import montecarlo_figure, montecarlo_summary

        study["summary"] = montecarlo_summary(study)
        study["ranges"] = ranges
    _write_study_files(study, parameter, out)
    if kind == "montecarlo":
        montecarlo_figure(study, [out / f"montecarlo.{suffix}" for suffix in ("png", "svg", "pdf")])
    if kind != "montecarlo":
        study_figure(study, parameter, [out / f"{kind}.{suffix}" for suffix in ("png", "svg", "pdf")])
    return study


def refuse_all_failed(study: dict) -> None:
    """A study with points of which none ran is a failure, not a table of failures (exit status 3)."""
    from ..errors import SimulationError

    points = study.get("points", [])
    if points and all(p.get("failed") for p in points):
        raise SimulationError(f"every point of the study failed; the first: {points[0].get('reason', 'no reason')}")


def _check_alpha_split(kind: str, rover, speed_control) -> None:
    """Refuse once, before running, a study whose drive splits by alpha on a rover without exactly two axles."""
    from ..errors import InputError
    from ..model import axles

    uses_alpha = not (kind == "com" and speed_control is not None)
    count = len(axles(rover))
    if uses_alpha and count != 2:
        raise InputError(f"study {kind} drives {rover.name} by the two-axle split alpha (T_rear = alpha T_front), "
                         f"but it has {count} axles; run its points one by one with simulate and a per-wheel split")


def _write_study_files(study: dict, parameter: str, out) -> None:
    from ..io import atomic_write_text, dumps

    header = [parameter, "accel_m_s2", "joint", "observative_tangential_N", "observative_normal_N",
              "predictive_tangential_N", "predictive_normal_N", "slip", "sinkage_m", "failed"]
    from .engine import RESULT_KEYS

    extra = sorted({k for p in study["points"] for k in p if k not in header and k not in RESULT_KEYS}
                   | ({"speed_mean_m_s"} & {k for p in study["points"] for k in p}))
    rows = [",".join(header + extra + ["warnings"])]
    for p in study["points"]:
        tail = [str(p.get(k, "")) for k in extra] + [";".join(w["code"] for w in p.get("warnings", []))]
        if p.get("failed"):
            rows.append(",".join([str(p.get(parameter, "")), "", "", "", "", "", "", "", "", "1"] + tail))
            continue
        for w in p["wheels"]:
            rows.append(",".join(str(x) for x in [p.get(parameter, ""), p["accel_m_s2"], w["joint"],
                                                   w["observative_tangential_N"], w["observative_normal_N"],
                                                   w["predictive_tangential_N"], w["predictive_normal_N"], w["slip"],
                                                   w["sinkage_m"], 0] + tail))
    atomic_write_text(out / f"{study['study']}.csv", "\n".join(rows) + "\n")
    atomic_write_text(out / f"{study['study']}.json", dumps(study))


def _traverse(urdf, soil, values, speed_control, duration, out, progress, options=None) -> dict:
    from ..io import atomic_write_text, dumps
    from ..model import read_urdf_bytes, rover_from_urdf_bytes
    from ..terramechanics import load_soil
    from . import paper
    from .traverse import traverse_figure, traverse_study

    text = read_urdf_bytes(urdf).decode("utf-8")
    from ..observative import check_stands

    rover = rover_from_urdf_bytes(text.encode("utf-8"), source=str(urdf), spatial=True, **(options or {}))
    check_stands(rover)
    slopes = paper.value_range(values or "0:20:9")
    study = traverse_study(text, load_soil(soil or "dry-sand"), slopes, speed_control or 0.5, duration or 8.0,
                           rover.name, progress, source=str(urdf), rover_options=options)
    refuse_all_failed(study)
    out.mkdir(parents=True, exist_ok=True)
    header = "cross_slope_deg,failed,drift_per_m,heading_error_deg,downhill_load_share,lateral_friction_ratio"
    wheels = [w.joint for w in rover.wheels]
    header += "".join(f",{j}:slip,{j}:sinkage_m,{j}:observative_normal_N" for j in wheels)
    rows = [header]
    for p in study["points"]:
        cells = [f"{p['cross_slope_deg']:g}", str(p["failed"]).lower()]
        if p["failed"]:
            cells += [""] * (4 + 3 * len(wheels))
        else:
            cells += [f"{p[k]:.6g}" if p[k] is not None else "" for k in (
                "drift_per_m", "heading_error_deg", "downhill_load_share", "lateral_friction_ratio")]
            for w in p["wheels"]:
                cells += [f"{w['slip']:.6g}", f"{w['sinkage_m']:.6g}", f"{w['observative_normal_N']:.6g}"]
        rows.append(",".join(cells))
    atomic_write_text(out / "traverse.csv", "\n".join(rows) + "\n")
    atomic_write_text(out / "traverse.json", dumps(study))
    if any(not p["failed"] for p in study["points"]):
        traverse_figure(study, [out / "traverse.png", out / "traverse.svg", out / "traverse.pdf"])
    return study


def _com_equal_slip(urdf, soil, values, slips, out, progress, options=None) -> dict:
    from ..errors import OptionError
    from ..indicators import com_shift_equal_loads
    from ..model import read_urdf_bytes, rover_from_urdf_bytes
    from ..observative import ObservativeProblem
    from ..terramechanics import load_soil
    from . import paper
    from .equal_slip import equal_slip_figure, equal_slip_study

    slips = list(slips) if slips is not None else [0.05, 0.1, 0.2, 0.4]
    bad = [s for s in slips if not 0.0 < s <= 1.0]
    if bad or not slips:
        raise OptionError("slips", bad[0] if bad else slips, "each slip must be in (0, 1]")
    text = read_urdf_bytes(urdf).decode("utf-8")
    from ..observative import check_stands

    rover = rover_from_urdf_bytes(text.encode("utf-8"), source=str(urdf), **(options or {}))
    check_stands(rover)
    shifts = paper.value_range(values or "-0.1:0.1:7")
    study = equal_slip_study(text, load_soil(soil or "paper-table1"), shifts, slips, rover.name, progress=progress,
                             rover_options=options)
    refuse_all_failed(study)
    problem = ObservativeProblem(rover)
    study["com_shift_equal_loads_m"] = com_shift_equal_loads(problem, problem.solve(accel_m_s2=0.0))[
        "com_shift_equal_loads_m"]
    out.mkdir(parents=True, exist_ok=True)
    _write_study_files(study, "com_x_m", out)
    equal_slip_figure(study, [out / f"com.{suffix}" for suffix in ("png", "svg", "pdf")])
    return study
