"""Reading URDF files: one hardened, validated parse from the lxml tree (no yourdfpy, no trimesh on this path).

:func:`parse_urdf` turns URDF bytes into a frozen :class:`Description` of links and joints, after refusing what
URDF never needs (DTDs, entities) and what the C++ parser would only complain about on stderr (duplicate names,
joints to missing links, several root links, cycles, mimics of missing joints, numbers that are not numbers). Every
fault is one :class:`~rover_pin.errors.URDFError` naming the element.

Frames: every ``origin`` is the 4x4 transform from the child frame to the parent frame, ``xyz`` [m] then fixed-axis
``rpy`` [rad] (R = Rz(yaw) Ry(pitch) Rx(roll)), as the URDF specification defines it.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np

from .errors import URDFError

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
FORWARD_AXES = {"+x": 0.0, "-x": 180.0, "+y": -90.0, "-y": 90.0}
"""Yaw [deg] about +z that turns a rover whose forward axis is the key into REP 103's +x forward."""


@dataclass(frozen=True)
class Geometry:
    """A shape: ``kind`` is box, cylinder, sphere or mesh. Sizes [m]; a cylinder's axis is its local z."""

    kind: str
    size_m: tuple = ()
    radius_m: float = 0.0
    length_m: float = 0.0
    filename: str = ""
    scale: tuple = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Shape:
    """A visual or collision shape: its origin in the link frame (4x4), geometry, and colour (RGBA or None)."""

    origin: np.ndarray
    geometry: Geometry
    rgba: tuple | None = None


@dataclass(frozen=True)
class Inertial:
    """Mass [kg], inertia about the COM in the inertial frame [kg·m^2], and that frame in the link frame (4x4)."""

    origin: np.ndarray
    mass_kg: float
    inertia_kg_m2: np.ndarray


@dataclass(frozen=True)
class Link:
    name: str
    inertial: Inertial | None
    visuals: tuple
    collisions: tuple


@dataclass(frozen=True)
class Mimic:
    """q_follower = multiplier · q_leader + offset."""

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Joint:
    """A joint: ``origin`` is the child (joint) frame in the parent link frame; ``axis`` is a unit vector in it."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    mimic: Mimic | None = None


@dataclass(frozen=True)
class Description:
    """A parsed URDF: robot name, links and joints (document order), and the root link's name."""

    name: str
    links: tuple
    joints: tuple
    root_link: str

    def link(self, name: str) -> Link:
        return next(link for link in self.links if link.name == name)

    def joint(self, name: str) -> Joint:
        return next(joint for joint in self.joints if joint.name == name)


def transform(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 transform of a URDF origin: translation ``xyz`` [m], fixed-axis roll-pitch-yaw ``rpy`` [rad]."""
    roll, pitch, yaw = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw),
                              math.sin(yaw))
    out = np.eye(4)
    out[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                   [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                   [-sp, cp * sr, cp * cr]]
    out[:3, 3] = xyz
    return out


def rpy_of(rotation: np.ndarray) -> tuple[float, float, float]:
    """Fixed-axis roll, pitch, yaw [rad] of a rotation matrix (the inverse of :func:`transform`'s)."""
    pitch = math.atan2(-rotation[2, 0], math.hypot(rotation[0, 0], rotation[1, 0]))
    if abs(math.cos(pitch)) < 1e-12:  # gimbal lock: put everything in yaw
        return 0.0, pitch, math.atan2(-rotation[0, 1], rotation[1, 1])
    return (math.atan2(rotation[2, 1], rotation[2, 2]), pitch, math.atan2(rotation[1, 0], rotation[0, 0]))


def parse_safe_xml(data: bytes, source):
    """Parse XML with DTDs, entities and network access refused; return the root element of a <robot>.

    URDF never needs a DTD, so any ``<!DOCTYPE`` or ``<!ENTITY`` is refused before parsing: this stops
    entity-expansion bombs and external entities that read local files.
    """
    from lxml import etree

    lowered = data.lower()
    if b"<!doctype" in lowered or b"<!entity" in lowered:
        raise URDFError(source, "contains a DTD or entity declaration, which URDF does not use; remove the "
                        "<!DOCTYPE>/<!ENTITY> lines")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False,
                             remove_blank_text=True, remove_comments=True, remove_pis=True)
    try:
        root = etree.parse(io.BytesIO(data), parser).getroot()
    except etree.XMLSyntaxError as e:
        what = "is empty" if not data.strip() else f"is not well-formed XML ({e.msg})"
        raise URDFError(source, f"{what}; give a URDF file") from e
    if root.tag != "robot":
        raise URDFError(source, f"is XML but not a URDF (root element <{root.tag}>, expected <robot>)")
    return root


def _numbers(element, attribute: str, count: int, source, default=None) -> tuple:
    text = element.get(attribute)
    if text is None:
        if default is None:
            raise URDFError(source, f"<{element.tag}> at line {element.sourceline} has no '{attribute}' attribute")
        return tuple(default)
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise URDFError(source, f"<{element.tag}> at line {element.sourceline}: {attribute}=\"{text}\" is not "
                        f"{count} finite number{'s' if count > 1 else ''}")
    return values


def _origin(parent, source) -> np.ndarray:
    element = parent.find("origin")
    if element is None:
        return np.eye(4)
    return transform(_numbers(element, "xyz", 3, source, (0.0, 0.0, 0.0)),
                     _numbers(element, "rpy", 3, source, (0.0, 0.0, 0.0)))


def _geometry(shape, source) -> Geometry | None:
    element = shape.find("geometry")
    if element is None or not len(element):
        raise URDFError(source, f"<{shape.tag}> at line {shape.sourceline} has no <geometry> shape")
    g = element[0]
    if g.tag == "box":
        return Geometry("box", size_m=_numbers(g, "size", 3, source))
    if g.tag == "cylinder":
        return Geometry("cylinder", radius_m=_numbers(g, "radius", 1, source)[0],
                        length_m=_numbers(g, "length", 1, source)[0])
    if g.tag == "sphere":
        return Geometry("sphere", radius_m=_numbers(g, "radius", 1, source)[0])
    if g.tag == "mesh":
        filename = g.get("filename")
        if not filename:
            raise URDFError(source, f"<mesh> at line {g.sourceline} has no filename")
        scale = g.get("scale")
        values = _numbers(g, "scale", 3, source) if scale is not None and len(scale.split()) == 3 else (
            (_numbers(g, "scale", 1, source)[0],) * 3 if scale is not None else (1.0, 1.0, 1.0))
        return Geometry("mesh", filename=filename, scale=values)
    raise URDFError(source, f"<geometry> at line {element.sourceline}: unknown shape <{g.tag}>; use box, cylinder, "
                    "sphere or mesh")


def _rgba(visual, materials: dict, source):
    material = visual.find("material")
    if material is None:
        return None
    color = material.find("color")
    if color is not None:
        return _numbers(color, "rgba", 4, source)
    return materials.get(material.get("name"))


def _inertial(link, source) -> Inertial | None:
    element = link.find("inertial")
    if element is None:
        return None
    mass = element.find("mass")
    mass_kg = _numbers(mass, "value", 1, source)[0] if mass is not None else 0.0
    inertia = element.find("inertia")
    matrix = np.zeros((3, 3))
    if inertia is not None:
        names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        ixx, ixy, ixz, iyy, iyz, izz = (_numbers(inertia, k, 1, source, (0.0,))[0] for k in names)
        matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return Inertial(_origin(element, source), mass_kg, matrix)


def _unique(names, what: str, source) -> None:
    seen = set()
    for name in names:
        if name in seen:
            raise URDFError(source, f"{what} '{name}' is not unique; give every {what} its own name")
        seen.add(name)


def parse_urdf(data: bytes, source="<string>") -> Description:
    """Parse and validate URDF bytes (see the module docstring). Raises :class:`URDFError` on any fault."""
    root = parse_safe_xml(data, source)
    materials = {}
    for material in root.findall("material"):
        color = material.find("color")
        if color is not None and material.get("name"):
            materials[material.get("name")] = _numbers(color, "rgba", 4, source)
    links = []
    for element in root.findall("link"):
        name = element.get("name")
        if not name:
            raise URDFError(source, f"<link> at line {element.sourceline} has no name")
        visuals = tuple(Shape(_origin(v, source), _geometry(v, source), _rgba(v, materials, source))
                        for v in element.findall("visual"))
        collisions = tuple(Shape(_origin(c, source), _geometry(c, source)) for c in element.findall("collision"))
        links.append(Link(name, _inertial(element, source), visuals, collisions))
    if not links:
        raise URDFError(source, "has no <link>; a URDF needs at least one link")
    _unique([link.name for link in links], "link", source)
    link_names = {link.name for link in links}
    joints = []
    for element in root.findall("joint"):
        name, kind = element.get("name"), element.get("type")
        if not name:
            raise URDFError(source, f"<joint> at line {element.sourceline} has no name")
        if kind not in JOINT_TYPES:
            raise URDFError(source, f"joint '{name}' has type {kind!r}; use one of {', '.join(JOINT_TYPES)}")
        ends = {}
        for end in ("parent", "child"):
            tag = element.find(end)
            ends[end] = None if tag is None else tag.get("link")
            if ends[end] not in link_names:
                raise URDFError(source, f"joint '{name}': its {end} link {ends[end]!r} is not a <link> of the file")
        axis_tag = element.find("axis")
        axis = np.array(_numbers(axis_tag, "xyz", 3, source) if axis_tag is not None else (1.0, 0.0, 0.0))
        norm = float(np.linalg.norm(axis))
        if kind in ("revolute", "continuous", "prismatic") and norm < 1e-9:
            raise URDFError(source, f"joint '{name}' has a zero axis; give <axis xyz=\"...\"> a direction")
        mimic_tag = element.find("mimic")
        mimic = None
        if mimic_tag is not None:
            mimic = Mimic(mimic_tag.get("joint") or "",
                          _numbers(mimic_tag, "multiplier", 1, source, (1.0,))[0],
                          _numbers(mimic_tag, "offset", 1, source, (0.0,))[0])
        joints.append(Joint(name, kind, ends["parent"], ends["child"], _origin(element, source),
                            axis / norm if norm > 0 else axis, mimic))
    _unique([j.name for j in joints], "joint", source)
    root_link = _check_tree(links, joints, source)
    return Description(root.get("name") or "robot", tuple(links), tuple(joints), root_link)


def _check_tree(links, joints, source) -> str:
    """The links must form one tree: one parent per link, one root, no cycle, mimics of existing joints."""
    parent_of = {}
    for joint in joints:
        if joint.child in parent_of:
            raise URDFError(source, f"link '{joint.child}' is the child of two joints ('{parent_of[joint.child]}' "
                            f"and '{joint.name}'); a URDF is a tree")
        parent_of[joint.child] = joint.name
    roots = [link.name for link in links if link.name not in parent_of]
    if len(roots) != 1:
        shown = ", ".join(roots[:5]) if roots else "none (the joints form a cycle)"
        raise URDFError(source, f"needs exactly one root link, has {len(roots)}: {shown}; connect every link to the "
                        "chassis with a joint")
    names = {j.name for j in joints}
    for joint in joints:
        if joint.mimic is not None and (joint.mimic.joint not in names or joint.mimic.joint == joint.name):
            raise URDFError(source, f"joint '{joint.name}' mimics {joint.mimic.joint!r}, which is not another joint "
                            "of the file")
    return roots[0]


def rotate_chassis_text(root_element, root_link: str, yaw_deg: float) -> None:
    """Turn the chassis frame by ``yaw_deg`` [deg] about its z axis, in place on the lxml tree: the root link's
    shapes and inertial, and the origins of the joints it parents, are expressed in the turned frame."""
    from lxml import etree

    rotation = transform(rpy=(0.0, 0.0, math.radians(yaw_deg)))

    def turn(parent):
        element = parent.find("origin")
        old = _origin(parent, "URDF")
        new = rotation @ old
        if element is None:
            element = etree.SubElement(parent, "origin")
        element.set("xyz", " ".join(repr(float(v)) for v in new[:3, 3]))
        element.set("rpy", " ".join(repr(float(v)) for v in rpy_of(new[:3, :3])))

    for link in root_element.findall("link"):
        if link.get("name") == root_link:
            for part in [*link.findall("inertial"), *link.findall("visual"), *link.findall("collision")]:
                turn(part)
    for joint in root_element.findall("joint"):
        parent = joint.find("parent")
        if parent is not None and parent.get("link") == root_link:
            turn(joint)
