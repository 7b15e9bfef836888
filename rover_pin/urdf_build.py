"""Build rover URDFs from parameters with yourdfpy (used by tools/gen_*.py, the tests and parameter studies).

Every rover built here has a chassis root link whose frame is at the chassis COM, wheels as continuous joints
about +y with a cylinder collision shape (axis along y), optional payload links on fixed joints, and optional
``<mimic>`` couplings. Units: [m], [kg], [kg·m^2].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .urdf import transform as _transform

WHEEL_RPY = (np.pi / 2, 0.0, 0.0)
"""Rotation that lays a URDF cylinder (axis z) along the wheel axis y."""


def box_inertia(mass_kg: float, size_m) -> np.ndarray:
    """Inertia tensor [kg·m^2] of a solid box of size (lx, ly, lz) [m] about its centre."""
    lx, ly, lz = size_m
    return np.diag([mass_kg * (ly**2 + lz**2) / 12, mass_kg * (lx**2 + lz**2) / 12, mass_kg * (lx**2 + ly**2) / 12])


def wheel_inertia(mass_kg: float, radius_m: float, width_m: float, axial_kg_m2: float | None = None) -> np.ndarray:
    """Inertia tensor [kg·m^2] of a wheel (solid cylinder about y unless ``axial_kg_m2`` is given)."""
    axial = 0.5 * mass_kg * radius_m**2 if axial_kg_m2 is None else axial_kg_m2
    transverse = mass_kg * (3 * radius_m**2 + width_m**2) / 12
    return np.diag([transverse, axial, transverse])


@dataclass
class WheelSpec:
    """A wheel: joint ``name``, centre ``xyz_m`` in the chassis frame, radius, width, mass, axial inertia."""

    name: str
    xyz_m: tuple
    radius_m: float
    width_m: float
    mass_kg: float
    axial_inertia_kg_m2: float | None = None
    mimic: str | None = None


@dataclass
class PayloadSpec:
    """A rigid payload: link ``name`` at ``xyz_m`` in the chassis frame with a box shape."""

    name: str
    xyz_m: tuple
    mass_kg: float
    size_m: tuple = (0.2, 0.2, 0.2)


@dataclass
class RoverSpec:
    """A rigid-chassis rover. The chassis frame is at the chassis COM (before payloads)."""

    name: str
    chassis_mass_kg: float
    chassis_size_m: tuple
    wheels: list
    chassis_inertia_kg_m2: tuple | None = None
    chassis_com_m: tuple = (0.0, 0.0, 0.0)
    payloads: list = field(default_factory=list)


def build_urdf(spec: RoverSpec) -> str:
    """URDF text of a :class:`RoverSpec`, written by yourdfpy."""
    import yourdfpy as y

    def inertial(mass, inertia, xyz=(0.0, 0.0, 0.0)):
        return y.Inertial(origin=_transform(xyz, (0, 0, 0)), mass=float(mass), inertia=np.asarray(inertia, float))

    def box_link(name, mass, size, inertia=None, com=(0.0, 0.0, 0.0), rgba=(0.6, 0.6, 0.65, 1.0)):
        geometry = y.Geometry(box=y.Box(size=np.asarray(size, float)))
        inertia = box_inertia(mass, size) if inertia is None else np.diag(inertia)
        return y.Link(name=name, inertial=inertial(mass, inertia, com),
                      visuals=[y.Visual(name=f"{name}_visual", origin=_transform(com, (0, 0, 0)), geometry=geometry,
                                        material=y.Material(name=f"{name}_color", color=y.Color(rgba=np.array(rgba))))],
                      collisions=[y.Collision(name=f"{name}_collision", origin=_transform(com, (0, 0, 0)),
                                              geometry=geometry)])

    links = [box_link("chassis", spec.chassis_mass_kg, spec.chassis_size_m, spec.chassis_inertia_kg_m2,
                      spec.chassis_com_m)]
    joints = []
    for p in spec.payloads:
        links.append(box_link(p.name, p.mass_kg, p.size_m, rgba=(0.85, 0.45, 0.1, 1.0)))
        joints.append(y.Joint(name=f"{p.name}_joint", type="fixed", parent="chassis", child=p.name,
                              origin=_transform(p.xyz_m, (0, 0, 0))))
    for w in spec.wheels:
        link_name = w.name.replace("_joint", "") + ("_link" if not w.name.endswith("_joint") else "")
        geometry = y.Geometry(cylinder=y.Cylinder(radius=float(w.radius_m), length=float(w.width_m)))
        shape_origin = _transform((0, 0, 0), WHEEL_RPY)
        links.append(y.Link(
            name=link_name,
            inertial=inertial(w.mass_kg, wheel_inertia(w.mass_kg, w.radius_m, w.width_m, w.axial_inertia_kg_m2)),
            visuals=[y.Visual(name=f"{link_name}_visual", origin=shape_origin, geometry=geometry,
                              material=y.Material(name=f"{link_name}_color",
                                                  color=y.Color(rgba=np.array([0.15, 0.15, 0.15, 1.0]))))],
            collisions=[y.Collision(name=f"{link_name}_collision", origin=shape_origin, geometry=geometry)]))
        joints.append(y.Joint(name=w.name, type="continuous", parent="chassis", child=link_name,
                              origin=_transform(w.xyz_m, (0, 0, 0)), axis=np.array([0.0, 1.0, 0.0]),
                              mimic=None if w.mimic is None else y.Mimic(joint=w.mimic, multiplier=1.0, offset=0.0)))
    return write_urdf(y.Robot(name=spec.name, links=links, joints=joints))


def write_urdf(robot) -> str:
    """URDF text of a yourdfpy ``Robot``, keeping its ``<mimic>`` tags.

    yourdfpy 0.0.60's ``_write_joint`` never calls its own ``_write_mimic``, so mimics would be dropped silently;
    they are added back here with yourdfpy's writer.
    """
    import yourdfpy as y
    from lxml import etree

    urdf = y.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    xml = urdf.write_xml()
    mimics = {j.name: j.mimic for j in robot.joints if j.mimic is not None}
    for element in xml.findall("joint"):
        if element.attrib["name"] in mimics and element.find("mimic") is None:
            urdf._write_mimic(element, mimics[element.attrib["name"]])
    return etree.tostring(xml, pretty_print=True, xml_declaration=True, encoding="utf-8").decode("utf-8")


@dataclass(frozen=True)
class TwoWheelParams:
    """The paper's 5-DOF, two-wheel planar rover (Fig. 2), with the paper's symbols.

    Attributes:
        m_b: Body mass [kg].
        I_b: Body inertia about y at its COM [kg·m^2].
        m_1, m_2: Front and rear wheel masses [kg].
        I_1, I_2: Front and rear wheel inertias about their axes [kg·m^2].
        r: Wheel radius (both) [m].
        width: Wheel width [m].
        b_1: Horizontal distance from the body COM forward to the front wheel centre [m].
        b_2: Horizontal distance from the body COM back to the rear wheel centre [m].
        h: Height of the body COM above the wheel centres [m].
    """

    m_b: float = 24.0
    I_b: float = 1.0
    m_1: float = 3.0
    m_2: float = 3.0
    I_1: float = 0.03375
    I_2: float = 0.03375
    r: float = 0.15
    width: float = 0.10
    b_1: float = 0.30
    b_2: float = 0.30
    h: float = 0.10

    def spec(self, name: str = "rover2d") -> RoverSpec:
        """The :class:`RoverSpec` of these parameters (chassis box 0.8 x 0.4 x 0.15 m, inertia I_b about y)."""
        size = (0.8, 0.4, 0.15)
        box = np.diag(box_inertia(self.m_b, size))
        return RoverSpec(
            name=name, chassis_mass_kg=self.m_b, chassis_size_m=size,
            chassis_inertia_kg_m2=(box[0], self.I_b, box[2]),
            wheels=[WheelSpec("front_wheel_joint", (self.b_1, 0.0, -self.h), self.r, self.width, self.m_1, self.I_1),
                    WheelSpec("rear_wheel_joint", (-self.b_2, 0.0, -self.h), self.r, self.width, self.m_2, self.I_2)])

    def urdf(self, name: str = "rover2d") -> str:
        """URDF text of the rover."""
        return build_urdf(self.spec(name))


def read_robot(urdf_text: str):
    """yourdfpy's model of a URDF, through its public loader, after rover-pin's own validation."""
    import io

    import yourdfpy

    from .urdf import parse_urdf

    parse_urdf(urdf_text.encode("utf-8"), "edited URDF")  # refuse unsafe or invalid XML before yourdfpy sees it
    return yourdfpy.URDF.load(io.BytesIO(urdf_text.encode("utf-8")), build_scene_graph=False, load_meshes=False,
                              build_collision_scene_graph=False, load_collision_meshes=False).robot


def with_chassis_com_shift(urdf_text: str, shift_m: float) -> str:
    """Move the chassis (root link) COM by ``shift_m`` [m] along the chassis x axis (> 0 forward)."""
    from .errors import InputError
    from .limits import COM_SHIFT_M, check_range

    shift_m = check_range("com_shift_m", shift_m, COM_SHIFT_M, "m", "a COM shift on a rover")
    robot = read_robot(urdf_text)
    children = {j.child for j in robot.joints}
    root = next(link for link in robot.links if link.name not in children)
    if root.inertial is None:
        raise InputError(f"the chassis link '{root.name}' has no <inertial> to move")
    origin = np.eye(4) if root.inertial.origin is None else np.array(root.inertial.origin, dtype=float)
    origin[0, 3] += float(shift_m)
    root.inertial.origin = origin
    return write_urdf(robot)
