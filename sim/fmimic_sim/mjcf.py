"""A small MJCF builder: scenes are assembled as XML elements, then compiled by MuJoCo.

Every object the cloud side should know about is a named body registered with `add_object`;
its geoms (primitives or convex meshes, the only kinds MJX collides) make its shape.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mujoco
import numpy as np


# Sides of the prisms that stand in for colliding cylinders (see `Scene._cylinders_to_prisms`).
CYLINDER_SIDES = 16


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    return " ".join(_fmt(x) for x in np.asarray(v, dtype=float).ravel())


def sub(parent: ET.Element, tag: str, **attrs) -> ET.Element:
    """Adds a child element; values may be numbers, sequences or strings."""
    return ET.SubElement(parent, tag, {k: _fmt(v) for k, v in attrs.items() if v is not None})


@dataclass
class Scene:
    """MJCF under construction: option/default/asset/worldbody sections and the object list."""

    name: str
    timestep: float = 0.002
    objects: list[str] = field(default_factory=list)
    nuserdata: int = 0
    _mesh_count: int = 0

    def __post_init__(self):
        self.root = ET.Element("mujoco", model=self.name)
        sub(self.root, "compiler", angle="radian", autolimits="true")
        sub(
            self.root,
            "option",
            timestep=self.timestep,
            cone="elliptic",
            impratio=10,
            integrator="Euler",
        )
        sub(self.root, "size", memory="64M")
        visual = sub(self.root, "visual")
        sub(visual, "headlight", ambient=[0.35, 0.35, 0.35], diffuse=[0.55, 0.55, 0.55])
        sub(visual, "quality", shadowsize=0)
        sub(visual, "map", znear=0.01, zfar=10)
        default = sub(self.root, "default")
        sub(default, "geom", friction=[1.0, 0.005, 0.0001], solref=[0.004, 1], solimp=[0.95, 0.99, 0.001])
        self.asset = sub(self.root, "asset")
        self.worldbody = sub(self.root, "worldbody")
        self.actuator = sub(self.root, "actuator")
        self.sensor = sub(self.root, "sensor")
        self.equality = sub(self.root, "equality")
        self.contact = sub(self.root, "contact")

    def exclude(self, body1: str, body2: str) -> None:
        """Turns off contacts between two bodies (a joint's parts that overlap by design)."""
        sub(self.contact, "exclude", body1=body1, body2=body2)

    def add_object(self, name: str, parent: ET.Element | None = None, **attrs) -> ET.Element:
        """A body whose geoms form one object of the task (one mask id, one pose track)."""
        if name in self.objects:
            raise ValueError(f"object {name!r} added twice")
        self.objects.append(name)
        return sub(self.worldbody if parent is None else parent, "body", name=name, **attrs)

    def add_convex_mesh(self, vertices: np.ndarray) -> str:
        """Registers a convex mesh (MuJoCo collides its convex hull) and returns its name."""
        name = f"{self.name}_mesh{self._mesh_count}"
        self._mesh_count += 1
        sub(self.asset, "mesh", name=name, vertex=np.asarray(vertices, dtype=float))
        return name

    def _cylinders_to_prisms(self) -> None:
        """Colliding cylinders become convex 16-sided prisms (MJX prefers faces of at most 20 vertices) of the same radius and height:
        MJX has no cylinder–box (nor cylinder–mesh) collision, and every scene must run batched
        in MJX. Visual-only cylinders (contype = conaffinity = 0) stay cylinders."""
        for geom in self.root.iter("geom"):
            if geom.get("type") != "cylinder":
                continue
            if geom.get("contype") == "0" and geom.get("conaffinity") == "0":
                continue
            radius, half_height = (float(x) for x in geom.get("size", "").split()[:2])
            angles = np.linspace(0.0, 2 * np.pi, CYLINDER_SIDES, endpoint=False)
            ring = np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=1)
            vertices = np.concatenate([np.hstack([ring, np.full((CYLINDER_SIDES, 1), z)]) for z in (-half_height, half_height)])
            geom.set("type", "mesh")
            geom.set("mesh", self.add_convex_mesh(vertices))
            del geom.attrib["size"]

    def xml(self) -> str:
        self._cylinders_to_prisms()
        if self.nuserdata:
            self.root.find("size").set("nuserdata", str(self.nuserdata))
        return ET.tostring(self.root, encoding="unicode")

    def compile(self) -> mujoco.MjModel:
        return mujoco.MjModel.from_xml_string(self.xml())


def rgba(color, alpha: float = 1.0) -> list[float]:
    return [float(color[0]), float(color[1]), float(color[2]), alpha]
