"""``rover-pin fit`` and ``rover-pin validate``: identify a soil from single-wheel testbed data, and check a soil
against such data."""

from __future__ import annotations


from ._common import _fmt, _g, _table
from ..commands.wheel import soil_with_slip_sinkage

FIGURE_SUFFIXES = (".png", ".svg", ".pdf")
QUANTITY_LABELS = {"drawbar_pull_N": ("DP", "N", 1.0), "sinkage_m": ("z", "mm", 1e3), "torque_Nm": ("T", "N·m", 1.0)}
"""Per quantity: its symbol, the unit the tables show it in, and the factor from its SI value to that unit."""


def _check_plot(path):
    from ..errors import OptionError
    from ..io import check_writable_target

    if path is None:
        return
    if not path.lower().endswith(FIGURE_SUFFIXES):
        raise OptionError("--plot", path, "must end in .png, .svg or .pdf")
    check_writable_target(path)


def _cmd_fit(args) -> int:
    import numpy as np

    from ..errors import OptionError
    from ..io import atomic_write_text, check_writable_target, dumps
    from ..terramechanics import load_soil
    from ..terramechanics.fit import fit_soil, validation_payload, verdict
    from ..terramechanics.measurements import read_measurements
    from ..terramechanics.soil import soil_to_toml

    _check_plot(args.plot)
    if args.out is not None:
        if not args.out.lower().endswith(".toml"):
            raise OptionError("--out", args.out, "must end in .toml (the fitted soil)")
        check_writable_target(args.out)
    data = read_measurements(args.data)
    start = soil_with_slip_sinkage(args, load_soil(args.start))
    held = np.zeros(len(data), dtype=bool)
    if args.holdout is not None:
        held[args.holdout - 1::args.holdout] = True
        if held.all() or not held.any():
            raise OptionError("--holdout", args.holdout, f"must leave points on both sides ({len(data)} points)")
    free = None if args.free is None else [name.strip() for name in args.free.split(",") if name.strip()]
    if args.model == "auto":
        result, selection = _auto(data.subset(~held), start, free, args)
    else:
        result = fit_soil(data.subset(~held), start, free=free, model=args.model, starts=args.starts)
        selection = {"mode": "forced", "model": args.model, "slip_sinkage": start.slip_sinkage,
                     "how": "--model and --slip-sinkage as given"}
    model = result.model
    rms = ", ".join(f"{k} {_g(v)}" for k, v in result.rms.items() if v is not None)
    soil = result.soil.with_values(stress_model=model, source=f"fitted by rover-pin fit to {data.path} (sha256 {data.digest}) from "
                                          f"{start.name}, {model} model, slip-sinkage {result.soil.slip_sinkage}; "
                                          f"RMS {rms}")
    payload = fit_payload(result, soil)
    picked = next((c for c in selection.get("candidates", []) if c["selected"]), {})
    payload["verdict"], payload["reasons"] = verdict(result, picked.get("cv_score"), picked.get("fitted_score"))
    payload["selection"] = {k: v for k, v in selection.items() if k != "candidates"}
    if "candidates" in selection:
        payload["candidates"] = selection["candidates"]
    if held.any():
        payload["validation"] = validation_payload(soil, data.subset(held), model)
    if args.out is not None:
        atomic_write_text(args.out, soil_to_toml(soil))
    if args.plot is not None:
        from ..viz.fit_figure import plot_fit

        plot_fit(args.plot, soil, data.subset(~held), model, held=data.subset(held) if held.any() else None,
                 title=f"{soil.name}: fit to {len(result.data)} points")
    if args.json:
        print(dumps(payload))
        return 0
    print(_fit_report(payload, data))
    for path in (args.out, args.plot):
        if path is not None:
            print(f"wrote {path}")
    return 0


def _auto(data, start, free, args):
    """The selected fit of ``fit --model auto`` and the selection record (candidates as JSON)."""
    from ..errors import InputError
    from ..terramechanics.fit import CANDIDATES, fit_auto

    from .study import _Counter

    pool = [c for c in CANDIDATES if args.slip_sinkage is None or c[1] == args.slip_sinkage]
    candidates, chosen, how = fit_auto(data, start, starts=args.starts, free=free, candidates=pool,
                                       progress=_Counter("fit: candidate models", args.json))
    if chosen is None:
        reasons = "; ".join(f"{c.model}/{c.slip_sinkage}: {c.reason}" for c in candidates)
        raise InputError(f"every candidate model failed to fit ({reasons})")
    picked = candidates[chosen]
    return picked.result, {"mode": "auto", "model": picked.model, "slip_sinkage": picked.slip_sinkage, "how": how,
                           "candidates": [c.to_dict(k == chosen) for k, c in enumerate(candidates)]}


def fit_payload(result, soil) -> dict:
    """The fit JSON contract."""
    import math

    from ..terramechanics.fit import lug_warnings, point_values

    points = []
    data = result.data
    for k in range(len(data)):
        points.append({"line": int(data.lines[k]), "radius_m": float(data.radius_m[k]),
                       "width_m": float(data.width_m[k]), "load_N": float(data.load_N[k]),
                       "slip": float(data.slip[k]), "measured": point_values(data.measured, k),
                       "lug_height_m": float(data.lug_height_m[k]),
                       "fitted": point_values(result.predicted, k), "out_of_model": bool(result.predicted["saturated"][k])})
        engaged = float(result.predicted["lugs_in_contact"][k])
        if math.isfinite(engaged):
            points[-1]["lugs_in_contact"] = engaged
    names = [p.name for p in result.parameters]
    warnings = [f"{p.name} not identifiable: {p.reason}" for p in result.parameters if not p.identifiable]
    warnings += lug_warnings(data, result.predicted)
    return {"model": result.model, "soil": soil.to_dict(), "parameters": [p.to_dict() for p in result.parameters],
            "correlation": {"names": names, "matrix": result.correlation.tolist()}, "rms": result.rms,
            "points": points, "data": {"path": data.path, "sha256": data.digest, "notes": list(data.notes)},
            "starts": result.starts, "dof": result.dof, "warnings": warnings}


def _candidates_report(payload: dict) -> list[str]:
    """The candidate table of ``fit --model auto``: fitted and cross-validated RMS per quantity, and the scores."""
    if "candidates" not in payload:
        return []

    def rms(values, q):
        if values is None or values.get(q) is None:
            return "-"
        return _fmt(values[q] * QUANTITY_LABELS[q][2], 3)

    rows = []
    for c in payload["candidates"]:
        mark = "*" if c["selected"] else ""
        rows.append([mark, c["model"], c["slip_sinkage"], len(c["free"])]
                    + [rms(c["fitted_rms"], q) for q in QUANTITY_LABELS] + [_fmt(c["fitted_score"], 3)]
                    + [rms(c["cv_rms"], q) for q in QUANTITY_LABELS] + [_fmt(c["cv_score"], 3),
                                                                         c["reason"] or ""])
    units = [f"{symbol} [{unit}]" for symbol, unit, _ in QUANTITY_LABELS.values()]
    headers = (["", "model", "slip-sinkage", "free"] + [f"fit {u}" for u in units] + ["fit score"]
               + [f"CV {u}" for u in units] + ["CV score", "note"])
    selection = payload["selection"]
    return [f"candidate models (RMS per quantity; score: RMS of the errors over each quantity's spread; CV: "
            f"leave-one-slip-out); picked {selection['model']} with slip-sinkage {selection['slip_sinkage']} by "
            f"{selection['how']}", "", _table(headers, rows), ""]


def _lug_line(data) -> list[str]:
    """One line naming the grousers the data give (the fit's wheels carry them), or none for smooth wheels."""
    wheels = sorted({(h, int(n)) for h, n in zip(data.lug_height_m.tolist(), data.lug_count.tolist()) if h > 0})
    if not wheels:
        return []
    return ["grousers from the data (the model's lugs): " + ", ".join(f"{1e3 * h:g} mm high, {n} lugs"
                                                                      for h, n in wheels)]


def _fit_report(payload: dict, data) -> str:
    rows = []
    for p in payload["parameters"]:
        interval = (f"[{_g(p['ci95_low'])}, {_g(p['ci95_high'])}]" if p["identifiable"] else "not identifiable")
        rows.append([p["name"], p["field"], _g(p["value"]), interval])
    lines = [f"fit verdict: {payload['verdict']}" + (f" ({'; '.join(payload['reasons'])})" if payload["reasons"]
                                                      else " (every quantity within 0.3 of its measured spread)"), ""]
    free = len(payload["parameters"])
    lines += _candidates_report(payload) + [
        f"fit of the {payload['model']} model to {data.path} ({len(payload['points'])} points: "
        f"{payload['dof'] + free} measured values for {free} free parameters, {payload['dof']} residual degrees of "
        f"freedom; best of {payload['starts']} starts)", *_lug_line(data), "",
        _table(["parameter", "soil field", "value", "95 % interval"], rows), ""]
    lines.append("RMS error: " + ", ".join(f"{QUANTITY_LABELS[q][0]} {_fmt(v * QUANTITY_LABELS[q][2], 3)} "
                                           f"{QUANTITY_LABELS[q][1]}" for q, v in payload["rms"].items()
                                           if v is not None))
    for warning in payload["warnings"]:
        lines.append(f"warning: {warning}")
    if "validation" in payload:
        lines += ["", _validation_report(payload["validation"], "held-back points")]
    return "\n".join(lines)


def _validation_report(payload: dict, label: str) -> str:
    rows = [[p["line"], _fmt(p["load_N"], 1), _fmt(p["slip"], 3)] +
            [_fmt(None if p["error"][q] is None else p["error"][q] * QUANTITY_LABELS[q][2], 3)
             for q in QUANTITY_LABELS] for p in payload["points"]]
    headers = ["line", "load [N]", "slip"] + [f"error {symbol} [{unit}]" for symbol, unit, _ in QUANTITY_LABELS.values()]
    stats = ", ".join(f"{QUANTITY_LABELS[q][0]} RMS {_fmt(s['rms'] * QUANTITY_LABELS[q][2], 3)} "
                      f"bias {_fmt(s['bias'] * QUANTITY_LABELS[q][2], 3)}" for q, s in payload["errors"].items() if s)
    text = [f"{payload['soil']} against {label} (error = model - measured)", "", _table(headers, rows), "", stats]
    text += [f"warning: {w}" for w in payload["warnings"]]
    return "\n".join(text)


def _cmd_validate(args) -> int:
    from ..io import dumps
    from ..terramechanics import load_soil
    from ..terramechanics.fit import validation_payload
    from ..terramechanics.measurements import read_measurements

    _check_plot(args.plot)
    data = read_measurements(args.data)
    soil = soil_with_slip_sinkage(args, load_soil(args.soil))
    model = args.model or soil.stress_model or "bekker"
    payload = validation_payload(soil, data, model)
    if args.plot is not None:
        from ..viz.fit_figure import plot_fit

        plot_fit(args.plot, soil, data, model, title=f"{soil.name} against {len(data)} points")
    if args.json:
        print(dumps(payload))
        return 0
    print(_validation_report(payload, data.path))
    if args.plot is not None:
        print(f"wrote {args.plot}")
    return 0
