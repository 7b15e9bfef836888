"""Make the README's figure of the minimum friction requirement: Juno (its wheels driven apart) on a twisted
surface z = 0.1 x y at (1, 0.8) m, heading 30 deg, where it stands at rest on three wheels. Left: each wheel's friction ratio under the
rover's own split (equal torque) and under the best torques, with mu* and the binding wheels marked; right: the
drive torques of both. Writes docs/traction.png (and .svg with a second argument's suffix).

Usage: python tools/make_traction_figure.py [OUT.png]
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

from rover_pin.model import load_rover
from rover_pin.observative import ObservativeProblem
from rover_pin.terrain import Heightmap
from rover_pin.traction import min_required_friction
from rover_pin.viz.style import RC, legend_and_caption_below, pyplot, save_figure, wheel_label

ROOT = Path(__file__).resolve().parent.parent


def main(out: Path) -> None:
    x = np.linspace(-3.0, 3.0, 61)
    X, Y = np.meshgrid(x, x)
    surface = Heightmap(x, x, 0.1 * X * Y, "twist z = 0.1 x y")
    rover = load_rover(ROOT / "urdf" / "juno.urdf", spatial=True)
    problem = ObservativeProblem(rover, surface, couplings=False, x_m=1.0, y_m=0.8, yaw_deg=30.0)
    result = problem.solve(accel_m_s2=0.0)
    best = min_required_friction(problem, result)
    names = [wheel_label(w.joint) for w in rover.wheels]
    split = [w.friction_ratio if w.in_contact else np.nan for w in result.wheels]
    optimal = [np.nan if r is None else r for r in best.friction_ratios]
    plt = pyplot()
    with plt.rc_context(RC):
        fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.0))
        at = np.arange(len(names))
        left.bar(at - 0.2, split, 0.4, color="C0", label="rover's own split (equal torque per wheel)")
        left.bar(at + 0.2, optimal, 0.4, color="C1", label="best torques")
        left.axhline(best.min_required_friction, color="C1", ls="--", lw=1.0,
                     label=f"min required friction μ* = {best.min_required_friction:.3f}")
        for k, on in enumerate(best.binding):
            if on:
                left.annotate("binding", (k + 0.2, optimal[k]), xytext=(0, 4), textcoords="offset points",
                              ha="center", fontsize=7)
        for k, w in enumerate(result.wheels):
            if not w.in_contact:
                left.annotate(f"lifted ({1e3 * w.gap_m:.0f} mm)", (k, 0.0), xytext=(0, 4),
                              textcoords="offset points", ha="center", fontsize=7)
        left.set_xticks(at, names)
        left.set_ylabel(r"friction ratio $\sqrt{\lambda_t^2 + \lambda_l^2} / \lambda_n$ [-]")
        right.bar(at - 0.2, [w.drive_torque_Nm for w in result.wheels], 0.4, color="C0")
        right.bar(at + 0.2, best.drive_torques_Nm, 0.4, color="C1")
        right.axhline(0.0, color="0.3", lw=0.6)
        right.set_xticks(at, names)
        right.set_ylabel(r"drive (holding) torque $\tau$ [N$\cdot$m]")
        fig.suptitle(f"Juno at rest on {surface.name}, three wheels down: the split needs "
                     f"{np.nanmax(split):.3f}, the best torques {best.min_required_friction:.3f}")
        handles, labels = left.get_legend_handles_labels()
        legend_and_caption_below(fig, handles, labels, "Bars: per wheel, the rover's own split (blue) and the best "
                                 "torques (orange); dashed: the minimum friction requirement, reached at the binding "
                                 "wheels. rover-pin analyze URDF --3d gives both (friction_ratio, "
                                 "optimal_friction_ratio).", ncol=3)
        save_figure(fig, [out])


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "traction.png"
    with tempfile.TemporaryDirectory():
        main(target)
    print(f"wrote {target}")
