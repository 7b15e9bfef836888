"""A request's rover: the URDF read with the model options (--wheel, --forward, --hold, ...), once per request."""

from __future__ import annotations


def model_options(request, spatial: bool = False, steer=None, hold_steering: bool = True) -> dict:
    """The keyword arguments of :func:`rover_pin.model.rover_from_urdf_bytes` that a request's model options give
    (``spatial``: the 3-D model, steering held at ``steer`` [rad], or kept in the model for a steering profile when
    ``hold_steering`` is False)."""
    return dict(lock_passive=getattr(request, "lock_passive", False), wheels=dict(request.wheel),
                forward=request.forward, package_dirs=dict(request.package_dir), spatial=spatial, steer=steer,
                hold_steering=hold_steering, hold_joints=list(getattr(request, "hold", [])),
                free_joints=list(getattr(request, "free_joints", [])),
                differential=getattr(request, "differential", None), couple=list(getattr(request, "couple", [])))


def load_rover(urdf, com_shift_m: float | None = None, **options):
    """The rover of a URDF file or a shipped rover's name, with the chassis COM moved ``com_shift_m`` [m] along the
    chassis x axis first (> 0 forward) when it is given and not 0. The path is resolved once; ``options`` are
    :func:`rover_pin.model.rover_from_urdf_bytes`'s."""
    from ..model import read_urdf_bytes, rover_from_urdf_bytes
    from ..shipped import resolve_urdf
    from ..urdf_build import with_chassis_com_shift

    path = resolve_urdf(urdf)
    data, source = read_urdf_bytes(path), str(urdf)
    if com_shift_m:
        data = with_chassis_com_shift(data.decode("utf-8"), com_shift_m).encode("utf-8")
        source = f"{urdf} (chassis COM {com_shift_m:+g} m along x)"
    return rover_from_urdf_bytes(data, source=source, urdf_dir=path.resolve().parent, **options)


def load_rover_for(request, spatial: bool = False, steer=None, hold_steering: bool = True):
    """The rover a request's model options describe (:func:`model_options`), with its --com-shift if it has one."""
    return load_rover(request.urdf, getattr(request, "com_shift", None),
                      **model_options(request, spatial, steer, hold_steering))


load_rover_from_args = load_rover_for  # the command line's old name


def model_notes(rover) -> list[str]:
    """Lines that say how the URDF was read, when it was not read as it stands."""
    notes = []
    if rover.forward_axis != "+x":
        notes.append(f"note: the URDF's forward axis is {rover.forward_axis}; the model was turned about z so that "
                     "forward is +x (REP 103), and every result is in that frame.")
    sized = [f"{w.joint} ({w.size_source})" for w in rover.wheels if w.size_source in ("mesh", "given")]
    if sized:
        notes.append("note: wheel sizes from meshes or given: " + ", ".join(sized) + ".")
    return notes


