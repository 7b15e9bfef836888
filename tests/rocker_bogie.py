"""A six-wheel rocker-bogie written two ways for the tests: REP 103 (cylinders, frames aligned with the chassis) or
as CAD exporters write it (STL mesh wheels, every joint frame rotated so that the axes read ``0 0 ±1``, optionally
with +y as the forward axis). Both describe the same bodies, so rover-pin must give them the same reactions.

Geometry (REP 103 chassis frame, metres): rocker pivots at (0, ±0.30, 0); on each rocker the front wheel at
(+0.40, 0, -0.20) from the pivot and the bogie pivot at (-0.20, 0, -0.10); on each bogie the middle wheel at
(+0.15, 0, -0.10) and the rear wheel at (-0.25, 0, -0.10). Every wheel centre is 0.20 m below the chassis origin.
"""

from __future__ import annotations

import math

import numpy as np

from rover_pin.urdf import rpy_of

RADIUS_M, WIDTH_M = 0.10, 0.08
WHEEL_MASS_KG, CHASSIS_MASS_KG, ROCKER_MASS_KG, BOGIE_MASS_KG = 1.2, 20.0, 2.0, 1.0


def transmission(joint: str, interface: str = "EffortJointInterface", reduction: float | None = 160) -> str:
    """A ROS 1 ``<transmission>`` for ``joint``, as ROS packages write them (SimpleTransmission, a motor with its
    gear reduction, or none)."""
    gear = f"<mechanicalReduction>{reduction:g}</mechanicalReduction>" if reduction is not None else ""
    return (f'<transmission name="{joint}_trans"><type>transmission_interface/SimpleTransmission</type>'
            f'<joint name="{joint}"><hardwareInterface>hardware_interface/{interface}</hardwareInterface></joint>'
            f'<actuator name="{joint}_motor">{gear}</actuator></transmission>')


def ros2_control(joints) -> str:
    """A ROS 2 ``<ros2_control>`` block commanding ``joints`` by velocity."""
    return ('<ros2_control name="drive" type="system">' + "".join(
        f'<joint name="{joint}"><command_interface name="velocity"/></joint>' for joint in joints)
        + "</ros2_control>")


def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _origin(xyz, rotation) -> str:
    rpy = rpy_of(rotation)
    return (f'<origin xyz="{" ".join(repr(float(v)) for v in xyz)}" '
            f'rpy="{" ".join(repr(float(v)) for v in rpy)}"/>')


def _inertial(mass, diagonal, link_rotation, to_file) -> str:
    """Inertia given about the REP 103 axes (``to_file`` in the file's chassis frame), written in a link whose frame
    is turned by ``link_rotation`` (also in the file's chassis frame)."""
    ixx, iyy, izz = diagonal
    return (f"<inertial>{_origin((0, 0, 0), link_rotation.T @ to_file)}<mass value=\"{mass}\"/>"
            f"<inertia ixx=\"{ixx}\" ixy=\"0\" ixz=\"0\" iyy=\"{iyy}\" iyz=\"0\" izz=\"{izz}\"/></inertial>")


def wheel_stl(path) -> None:
    """A cylinder of the wheel's radius and width along its local z, as a binary STL (64 sides)."""
    import trimesh

    trimesh.creation.cylinder(radius=RADIUS_M, height=WIDTH_M, sections=64).export(str(path))


def rocker_bogie_urdf(cad: bool = False, forward: str = "+x", differential: bool = True,
                      mesh_name: str = "wheel.stl") -> str:
    """URDF text of the rover (see the module docstring); ``cad`` writes the CAD-style variant."""
    to_file = _rot_z(math.pi / 2) if forward == "+y" else np.eye(3)  # REP 103 axes in the file's chassis frame
    # A joint frame's axes in the file's chassis frame: aligned, or (CAD) turned so that its z is the left axis.
    turned = to_file @ _rot_x(-math.pi / 2) if cad else np.eye(3)
    left = to_file @ np.array([0.0, 1.0, 0.0])
    links, joints = [], []
    wheel_inertia = (WHEEL_MASS_KG * (3 * RADIUS_M**2 + WIDTH_M**2) / 12, 0.5 * WHEEL_MASS_KG * RADIUS_M**2,
                     WHEEL_MASS_KG * (3 * RADIUS_M**2 + WIDTH_M**2) / 12)
    box = (CHASSIS_MASS_KG * (0.6**2 + 0.15**2) / 12, CHASSIS_MASS_KG * (0.8**2 + 0.15**2) / 12,
           CHASSIS_MASS_KG * (0.8**2 + 0.6**2) / 12)
    eye = np.eye(3)
    links.append(f'<link name="chassis">{_inertial(CHASSIS_MASS_KG, box, eye, to_file)}'
                 f'<visual>{_origin((0, 0, 0), to_file)}<geometry><box size="0.8 0.6 0.15"/></geometry>'
                 "</visual></link>")

    def add_joint(name, kind, parent, parent_rotation, parent_pos, child, child_rotation, pos, axis_in_file,
                  extra=""):
        xyz = parent_rotation.T @ (np.asarray(pos) - parent_pos)
        axis = child_rotation.T @ np.asarray(axis_in_file, dtype=float)
        axis = np.where(np.abs(axis) < 1e-12, 0.0, axis)
        joints.append(f'<joint name="{name}" type="{kind}">{_origin(xyz, parent_rotation.T @ child_rotation)}'
                      f'<parent link="{parent}"/><child link="{child}"/>'
                      f'<axis xyz="{" ".join(repr(float(v)) for v in axis)}"/>{extra}</joint>')

    def add_wheel(name, parent, parent_pos, pos, side):
        # CAD exporters often flip the right side's axis: 0 0 -1 (the joint turns the other way about +y).
        sign = -1.0 if cad and side < 0 else 1.0
        add_joint(f"{name}_joint", "continuous", parent, turned, parent_pos, f"{name}_link", turned, pos,
                  sign * left)
        if cad:
            shape = f'<geometry><mesh filename="{mesh_name}"/></geometry>'  # the STL runs along the frame's z
            shape_rotation = eye
        else:
            shape = f'<geometry><cylinder radius="{RADIUS_M}" length="{WIDTH_M}"/></geometry>'
            shape_rotation = turned.T @ to_file @ _rot_x(-math.pi / 2)  # the cylinder's z along the axis
        links.append(f'<link name="{name}_link">{_inertial(WHEEL_MASS_KG, wheel_inertia, turned, to_file)}'
                     f"<visual>{_origin((0, 0, 0), shape_rotation)}{shape}</visual>"
                     f"<collision>{_origin((0, 0, 0), shape_rotation)}{shape}</collision></link>")

    for side, label in ((1.0, "left"), (-1.0, "right")):
        pivot = to_file @ np.array([0.0, 0.30 * side, 0.0])
        bogie = pivot + to_file @ np.array([-0.20, 0.0, -0.10])
        mimic = '<mimic joint="left_rocker_joint" multiplier="-1"/>' if differential and side < 0 else ""
        limit = '<limit lower="-0.6" upper="0.6" effort="0" velocity="1"/>'
        add_joint(f"{label}_rocker_joint", "revolute", "chassis", eye, np.zeros(3), f"{label}_rocker", turned,
                  pivot, left, limit + mimic)
        links.append(f'<link name="{label}_rocker">{_inertial(ROCKER_MASS_KG, (0.02, 0.03, 0.02), turned, to_file)}'
                     "</link>")
        add_wheel(f"{label}_front_wheel", f"{label}_rocker", pivot, pivot + to_file @ np.array([0.40, 0.0, -0.20]),
                  side)
        add_joint(f"{label}_bogie_joint", "continuous", f"{label}_rocker", turned, pivot, f"{label}_bogie", turned,
                  bogie, left)
        links.append(f'<link name="{label}_bogie">{_inertial(BOGIE_MASS_KG, (0.01, 0.02, 0.01), turned, to_file)}'
                     "</link>")
        add_wheel(f"{label}_middle_wheel", f"{label}_bogie", bogie, bogie + to_file @ np.array([0.15, 0.0, -0.10]),
                  side)
        add_wheel(f"{label}_rear_wheel", f"{label}_bogie", bogie, bogie + to_file @ np.array([-0.25, 0.0, -0.10]),
                  side)
    name = "rocker_bogie_cad" if cad else "rocker_bogie"
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(links + joints) + "\n</robot>\n"


def steered_four_wheeler_urdf(rear_steer: bool = False, half_track: float = 0.35, front: float = 0.45,
                              rear: float = -0.45, com_height: float = 0.12) -> str:
    """A rigid four-wheeler with Ackermann-ready front steering joints (revolute about +z, at the wheel centres),
    and optionally steered rear wheels: chassis 30 kg with its COM ``com_height`` above its origin, wheels 2 kg,
    r = 0.12 m, centres 0.05 m below the chassis origin."""
    r, b, m = 0.12, 0.1, 2.0
    wheel_inertia = (m * (3 * r**2 + b**2) / 12, 0.5 * m * r**2)
    links = ['<link name="chassis"><inertial><origin xyz="0 0 %r"/><mass value="30"/>'
             '<inertia ixx="1.2" ixy="0" ixz="0" iyy="2.0" iyz="0" izz="2.8"/></inertial></link>' % com_height]
    joints = []
    for name, x, y in (("fl", front, half_track), ("fr", front, -half_track), ("rl", rear, half_track),
                       ("rr", rear, -half_track)):
        parent = "chassis"
        steered = name.startswith("f") or rear_steer
        if steered:
            links.append(f'<link name="{name}_knuckle"><inertial><mass value="0.5"/><inertia ixx="0.001" ixy="0" '
                         'ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>')
            joints.append(f'<joint name="{name}_steer_joint" type="revolute"><origin xyz="{x} {y} -0.05"/>'
                          f'<parent link="chassis"/><child link="{name}_knuckle"/><axis xyz="0 0 1"/>'
                          '<limit lower="-1" upper="1" effort="0" velocity="1"/></joint>')
            parent, origin = f"{name}_knuckle", "0 0 0"
        else:
            origin = f"{x} {y} -0.05"
        links.append(f'<link name="{name}_wheel"><inertial><mass value="{m}"/><inertia ixx="{wheel_inertia[0]}" '
                     f'ixy="0" ixz="0" iyy="{wheel_inertia[1]}" iyz="0" izz="{wheel_inertia[0]}"/></inertial>'
                     f'<collision><origin rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="{r}" '
                     f'length="{b}"/></geometry></collision></link>')
        joints.append(f'<joint name="{name}_wheel_joint" type="continuous"><origin xyz="{origin}"/>'
                      f'<parent link="{parent}"/><child link="{name}_wheel"/><axis xyz="0 1 0"/></joint>')
    return '<?xml version="1.0"?>\n<robot name="steered">\n' + "\n".join(links + joints) + "\n</robot>\n"


def three_bogie_urdf() -> str:
    """A three-bogie rover as such rovers are published (after Rosalind Franklin's): two side bogies pivoting about
    the lateral axis carry the front and middle wheels, a transverse rear bogie pivoting about the forward axis
    carries the rear pair; every wheel hangs from a deploy (knee) joint and a steering joint, both with
    <transmission>s (held), and drives about its own z (the wheel frame turned by -90 deg about x, as CAD exports
    it), with a transmission of its own. Base 40 kg, bogies 2 kg, legs 1 kg, wheels 1.5 kg, r = 0.13 m."""
    radius, width = 0.13, 0.12

    def link(name, mass, com="0 0 0", inertia=0.01, shape=""):
        return (f'<link name="{name}"><inertial><origin xyz="{com}"/><mass value="{mass}"/><inertia ixx="{inertia}" '
                f'ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"/></inertial>{shape}</link>')

    def joint(name, kind, parent, child, xyz, axis, rpy="0 0 0", limit=None):
        bounds = f'<limit lower="{-limit}" upper="{limit}" effort="100" velocity="1"/>' if limit else ""
        return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>{bounds}</joint>')

    cylinder = (f'<collision><geometry><cylinder radius="{radius}" length="{width}"/></geometry></collision>')
    parts = [link("base_link", 40.0, com="0.02 0 0.12", inertia=1.5)]
    legs = []
    for side, y in (("left", 0.42), ("right", -0.42)):
        parts += [link(f"{side}_bogie", 2.0, com="0.1 0 -0.05"),
                  joint(f"{side}_bogie_joint", "revolute", "base_link", f"{side}_bogie", f"0.1 {y} 0.0", "0 1 0",
                        limit=0.5)]
        legs += [(f"{side}_front", f"{side}_bogie", "0.35 0 -0.05"), (f"{side}_middle", f"{side}_bogie",
                                                                       "-0.15 0 -0.05")]
    parts += [link("rear_bogie", 2.0, com="0 0 -0.05"),
              joint("rear_bogie_joint", "revolute", "base_link", "rear_bogie", "-0.55 0 0.0", "1 0 0", limit=0.5)]
    legs += [("left_rear", "rear_bogie", "0 0.42 -0.05"), ("right_rear", "rear_bogie", "0 -0.42 -0.05")]
    for name, parent, xyz in legs:
        parts += [link(f"{name}_leg", 1.0, com="0 0 -0.1"),
                  joint(f"{name}_deploy_joint", "revolute", parent, f"{name}_leg", xyz, "0 1 0", limit=1.6),
                  link(f"{name}_knuckle", 0.5),
                  joint(f"{name}_steer_joint", "revolute", f"{name}_leg", f"{name}_knuckle", "0 0 -0.18", "0 0 1",
                        limit=1.6),
                  link(f"{name}_wheel", 1.5, inertia=0.006, shape=cylinder),
                  joint(f"{name}_wheel_joint", "continuous", f"{name}_knuckle", f"{name}_wheel", "0 0 -0.05",
                        "0 0 1", rpy="-1.5707963267948966 0 0"),
                  transmission(f"{name}_deploy_joint"), transmission(f"{name}_steer_joint"),
                  transmission(f"{name}_wheel_joint")]
    return '<?xml version="1.0"?>\n<robot name="three_bogie">\n' + "\n".join(parts) + "\n</robot>\n"


def oblique_joints_urdf() -> str:
    """A rigid four-wheeler whose chassis carries a mast on a prismatic joint and an arm on a revolute joint about
    an oblique axis (Pinocchio's unaligned joint types), both held by transmissions."""
    base = steered_four_wheeler_urdf()
    extra = ('<link name="mast"><inertial><origin xyz="0 0 0.2"/><mass value="3"/><inertia ixx="0.02" ixy="0" '
             'ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial></link>'
             '<joint name="mast_joint" type="prismatic"><parent link="chassis"/><child link="mast"/>'
             '<origin xyz="0.1 0 0.1"/><axis xyz="0.1 0.2 0.97"/><limit lower="0" upper="0.5" effort="50" '
             'velocity="0.1"/></joint>'
             '<link name="arm"><inertial><origin xyz="0.15 0 0"/><mass value="2"/><inertia ixx="0.01" ixy="0" '
             'ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
             '<joint name="arm_joint" type="revolute"><parent link="mast"/><child link="arm"/>'
             '<origin xyz="0 0 0.4" rpy="0.3 -0.2 0.5"/><axis xyz="0.6 0 0.8"/><limit lower="-2" upper="2" '
             'effort="50" velocity="1"/></joint>')
    for name in ("mast_joint", "arm_joint"):
        extra += transmission(name, "PositionJointInterface", None)
    return base.replace("</robot>", extra + "\n</robot>")
