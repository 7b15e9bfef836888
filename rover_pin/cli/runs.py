"""``rover-pin plot`` and ``rover-pin summary``: a saved run file, without re-running it."""

from __future__ import annotations



def _cmd_plot(args) -> int:
    from pathlib import Path

    from ..errors import OptionError
    from ..io import check_writable_target
    from ..predictive.runfile import load_run
    from ..viz.run_figure import plot_run
    from ..viz.style import FORMATS

    out = args.out or str(Path(args.run).with_suffix(".png"))
    if out.rsplit(".", 1)[-1].lower() not in FORMATS:
        raise OptionError("--out", out, "must end in .png, .svg or .pdf")
    check_writable_target(out)
    run = load_run(args.run)
    if not run.t.size:
        raise OptionError("run", args.run, "holds no samples (the simulation failed before its first step)")
    labels = plot_run(run, out)
    print(f"wrote {out} ({len(run.t)} samples; wheels drawn: {', '.join(labels)})")
    return 0


def _cmd_summary(args) -> int:
    from ..io import check_writable_target, dumps
    from ..predictive.runfile import load_run, save_csv, save_mat
    from ..predictive.summary import summarize_saved
    from .simulate import _simulation_report

    for target in (args.csv, args.mat):
        if target:
            check_writable_target(target)
    run = load_run(args.run)
    summary = summarize_saved(run, args.window)
    if args.csv:
        save_csv(run, args.csv)
    if args.mat:
        save_mat(run, args.mat, summary)
    if args.json:
        print(dumps(summary))
        return 0
    print(_simulation_report(summary, args.run))
    if summary.get("observative_note"):
        print(f"observative: {summary['observative_note']}")
    for target in (args.csv, args.mat):
        if target:
            print(f"wrote {target}")
    return 0

