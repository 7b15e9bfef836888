"""A Juno rover approximation (paper, Section 5), derived from the paper's numbers where they suffice.

Public facts (../shared/reference/juno.md): bare rover 317.5 kg, payload 111.4 kg (428.9 kg in all), four wheels
coupled per side, overall size 1.38 x 1.6 x 0.75 m. The paper's observative front-minus-rear normal-force
differences are 1571.6 N (A) and 812.3 N (B), and the payload moves 0.91 m back from A to B.

**Derived** (flat ground, static, per-axle loads N_f + N_r = W = M g; N_f - N_r = 2 W d / L, with d the total COM's
distance ahead of the wheelbase midpoint and L the wheelbase):

* Moving the payload back by s = 0.91 m moves d by -m_p s / M, so Delta(N_f - N_r) = -2 m_p g s / L.
* If B were still front-heavy (+812.3 N), L = 2 m_p g s / (1571.6 - 812.3) = 2.62 m, longer than the rover (at most
  1.6 m). So B is rear-heavy (N_f - N_r = -812.3 N), and L = 2 m_p g s / (1571.6 + 812.3) = 0.834 m.
* d_A = 1571.6 L / (2 W) = 0.156 m; d_B = d_A - m_p s / M = -0.081 m.
* The bare rover's COM follows from the payload position (assumed below): x_bare = (M d_A - m_p x_A) / m_bare.

**Assumed** (not public): length 1.38 m with the chassis centred on the wheelbase, so the front tip is 0.69 m ahead of
the midpoint (payload A at x = +0.69 m, B at -0.22 m); wheel radius 0.25 m, width 0.20 m, 15 kg each (part of the
bare mass); track 1.40 m between wheel centres (1.6 m overall width); COM heights above the wheel centres 0.20 m
(chassis) and 0.35 m (payload). None of these assumptions changes the static normal-force differences, which the
derivation fixes; they matter for acceleration and drawbar-load effects.
"""

from __future__ import annotations

from dataclasses import dataclass

from .closed_form import STANDARD_GRAVITY_M_S2
from .urdf_build import PayloadSpec, RoverSpec, WheelSpec, box_inertia, build_urdf


@dataclass(frozen=True)
class JunoParams:
    """Inputs of the Juno approximation; see the module docstring for which are public and which assumed."""

    bare_mass_kg: float = 317.5
    payload_mass_kg: float = 111.4
    normal_difference_a_N: float = 1571.6
    normal_difference_b_N: float = -812.3
    payload_shift_m: float = 0.91
    front_tip_x_m: float = 0.69
    wheel_radius_m: float = 0.25
    wheel_width_m: float = 0.20
    wheel_mass_kg: float = 15.0
    track_m: float = 1.40
    chassis_com_height_m: float = 0.20
    payload_com_height_m: float = 0.35
    chassis_size_m: tuple = (1.38, 1.0, 0.40)
    g: float = STANDARD_GRAVITY_M_S2

    @property
    def total_mass_kg(self) -> float:
        return self.bare_mass_kg + self.payload_mass_kg

    @property
    def wheelbase_m(self) -> float:
        """L = 2 m_p g s / (dN_A - dN_B) [m]."""
        return (2 * self.payload_mass_kg * self.g * self.payload_shift_m
                / (self.normal_difference_a_N - self.normal_difference_b_N))

    @property
    def com_ahead_a_m(self) -> float:
        """Total COM ahead of the wheelbase midpoint in configuration A [m]."""
        return self.normal_difference_a_N * self.wheelbase_m / (2 * self.total_mass_kg * self.g)

    @property
    def bare_com_x_m(self) -> float:
        """Bare rover COM (chassis and wheels) ahead of the wheelbase midpoint [m]."""
        return (self.total_mass_kg * self.com_ahead_a_m - self.payload_mass_kg * self.front_tip_x_m) / self.bare_mass_kg

    def payload_x_m(self, configuration: str) -> float:
        """Payload position ahead of the wheelbase midpoint [m] in configuration 'A' or 'B'."""
        return self.front_tip_x_m - (0.0 if configuration.upper() == "A" else self.payload_shift_m)

    def spec(self, configuration: str = "A") -> RoverSpec:
        """RoverSpec of configuration 'A' or 'B'. The chassis frame is at the wheelbase midpoint, wheel-centre height."""
        chassis_mass = self.bare_mass_kg - 4 * self.wheel_mass_kg
        chassis_com_x = self.bare_com_x_m * self.bare_mass_kg / chassis_mass  # wheels are centred on the midpoint
        half_base, half_track = self.wheelbase_m / 2, self.track_m / 2
        wheels = []
        for side, y in (("left", half_track), ("right", -half_track)):
            wheels.append(WheelSpec(f"front_{side}_wheel_joint", (half_base, y, 0.0), self.wheel_radius_m,
                                    self.wheel_width_m, self.wheel_mass_kg))
            wheels.append(WheelSpec(f"rear_{side}_wheel_joint", (-half_base, y, 0.0), self.wheel_radius_m,
                                    self.wheel_width_m, self.wheel_mass_kg, mimic=f"front_{side}_wheel_joint"))
        return RoverSpec(
            name=f"juno_{configuration.lower()}", chassis_mass_kg=chassis_mass, chassis_size_m=self.chassis_size_m,
            chassis_inertia_kg_m2=tuple(box_inertia(chassis_mass, self.chassis_size_m).diagonal()),
            chassis_com_m=(chassis_com_x, 0.0, self.chassis_com_height_m), wheels=wheels,
            payloads=[PayloadSpec("payload", (self.payload_x_m(configuration), 0.0, self.payload_com_height_m),
                                  self.payload_mass_kg, (0.3, 0.4, 0.2))])

    def urdf(self, configuration: str = "A") -> str:
        return build_urdf(self.spec(configuration))
