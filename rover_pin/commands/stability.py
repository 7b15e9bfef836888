"""``stability``: the static stability envelope of a rover, the largest slope per heading before a wheel lifts or,
with a friction coefficient, slips."""

from __future__ import annotations

from ..errors import OptionError
from .model import load_rover_for


def run(request, load=load_rover_for) -> tuple[dict, object]:
    """(the ``stability --json`` contract, the rover) of a request; draws the figure when ``request.plot`` names
    one."""
    from ..io import check_writable_target
    from ..stability import envelope, envelope_figure
    from ..studies.paper import value_range

    if request.mu is not None and not request.mu > 0:
        raise OptionError("--mu", request.mu, "must be > 0")
    try:
        headings = value_range(request.headings)
    except OptionError as e:
        raise OptionError("--headings", request.headings, e.reason) from e
    rover = load(request, spatial=True)
    plot = check_writable_target(request.plot) if request.plot else None
    if plot is not None and plot.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise OptionError("--plot", str(plot), "must end in .png, .svg or .pdf")
    result = envelope(rover, headings, mu=request.mu, stiffness=request.stiffness)
    if plot is not None:
        envelope_figure(result, [plot])
    result["figure"] = None if plot is None else str(plot)
    result["joint_roles"] = rover.joint_roles
    return result, rover


def stability(request, load=load_rover_for) -> dict:
    """The ``stability --json`` contract of a request."""
    return run(request, load)[0]
