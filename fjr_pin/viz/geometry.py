r"""The robot's visual geometry for the meshcat scenes of :mod:`fjr_pin.viz.scene`.

The URDF's ``<visual>`` elements (cylinders, spheres, boxes, meshes through
``package://`` URIs) are loaded by Pinocchio into a ``pin.GeometryModel``, reduced with the
same locked joints as the robot; when that fails (no URDF text, a missing mesh) capsules
between the joint frames are built as a ``pin.GeometryModel`` of coal shapes instead.
:func:`load_robot_geometry` describes it as :class:`VisualPart` s (kinds, sizes,
placements, mesh vertices: for scene bounds and tests); the meshcat shapes themselves are
made by ``pinocchio.visualize.MeshcatVisualizer``'s loaders (:func:`meshcat_geometry`).

The scene itself is built by :mod:`fjr_pin.viz.scene`, not by
``MeshcatVisualizer.loadViewerModel``/``display``: those put every geometry object at its
world pose ``oMg`` under one flat group and move it with ``display(q)`` (one transform per
geometry object per frame, sent to a viewer), while the animation needs one node per joint
(``/fjr/<layer>/<jj>_<joint>``, the shapes its children at their fixed joint-frame
placements) so that a frame is one transform per joint and the four layers are copies of
one tree in their own colours; and ``loadViewerGeometryObject`` fixes the material (Phong,
the file's own materials for ``.dae`` meshes) where the translucent ghosts need theirs.
``initViewer`` without a viewer would also start a server; the offline window of
:mod:`~fjr_pin.viz.scene` needs none.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from fjr_pin.exceptions import ModelError

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.robot.model import FlexibleJointRobot

__all__ = ["VisualPart", "load_robot_geometry"]

_PINOCCHIO_DEFAULT_COLOR = (0.9, 0.9, 0.9, 1.0)


@dataclass(frozen=True)
class VisualPart:
    """One visual shape rigidly attached to joint ``joint`` (0 = the base).

    ``placement`` (4, 4) is the pose of the meshcat shape in the joint frame [m]; meshcat
    cylinders run along their y axis, so it includes the turn from the URDF's z axis.
    ``size``: cylinder (length, radius), sphere (radius,), box (lx, ly, lz) [m]; meshes
    carry ``vertices`` (V, 3) [m] (already scaled) and ``faces`` (F, 3).
    """

    name: str
    joint: int
    placement: np.ndarray  # (4, 4) in the joint frame (includes the shape's own offset)
    kind: str  # "cylinder", "sphere", "box", "mesh"
    size: tuple[float, ...]  # cylinder (length, radius); sphere (r,); box (lx, ly, lz)
    color: tuple[float, ...] | None = None  # RGBA from the URDF material, if any
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


_RX90 = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def _package_dirs(urdf_path: str | None) -> list[str]:
    if urdf_path is None:
        return []
    p = Path(urdf_path).resolve()
    return [str(d) for d in list(p.parents)[:8]]


def parts_from_geometry(gm: Any) -> list[VisualPart]:
    import coal

    parts: list[VisualPart] = []
    for i, obj in enumerate(gm.geometryObjects):
        geo = obj.geometry
        M = np.asarray(obj.placement.homogeneous, dtype=float)
        col = own_color(obj)
        name = shape_name(i, obj)
        j = int(obj.parentJoint)
        if isinstance(geo, coal.Cylinder):
            parts.append(VisualPart(name, j, M @ _RX90, "cylinder",
                               (2 * float(geo.halfLength), float(geo.radius)), col))
        elif isinstance(geo, coal.Capsule):
            h, r = 2 * float(geo.halfLength), float(geo.radius)
            parts.append(VisualPart(name, j, M @ _RX90, "cylinder", (h, r), col))
            for s, sign in (("a", 1.0), ("b", -1.0)):
                T = np.eye(4)
                T[2, 3] = sign * h / 2
                parts.append(VisualPart(name + s, j, M @ T, "sphere", (r,), col))
        elif isinstance(geo, coal.Sphere):
            parts.append(VisualPart(name, j, M, "sphere", (float(geo.radius),), col))
        elif isinstance(geo, coal.Box):
            parts.append(VisualPart(name, j, M, "box", tuple(2 * np.asarray(geo.halfSide)), col))
        elif hasattr(geo, "vertices") and hasattr(geo, "num_tris"):
            verts = np.asarray(geo.vertices(), dtype=float)  # scaled by meshScale on load
            faces = np.array(
                [[int(t[0]), int(t[1]), int(t[2])]
                 for t in (geo.tri_indices(k) for k in range(geo.num_tris))],
                dtype=np.int64,
            ).reshape(-1, 3)
            if verts.size == 0 or faces.size == 0:
                continue
            parts.append(VisualPart(name, j, M, "mesh", (), col, verts, faces))
        else:
            raise ModelError(f"visual '{obj.name}' has an unsupported shape {type(geo).__name__}.")
    return parts


def own_color(obj: Any) -> tuple[float, ...] | None:
    """The URDF material's RGBA of a geometry object, None for Pinocchio's default grey."""
    color = tuple(float(c) for c in np.asarray(obj.meshColor))
    return None if np.allclose(color, _PINOCCHIO_DEFAULT_COLOR) else color


def shape_name(i: int, obj: Any) -> str:
    return f"{i:02d}_{clean_name(obj.name)}"


def clean_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "_"


def _urdf_model(robot: FlexibleJointRobot) -> pin.GeometryModel:
    """Visual geometry of the robot's URDF, reduced with the robot's joint selection."""
    from fjr_pin.robot.loading import prepare_urdf_text

    text = robot.urdf_text
    if text is None:
        raise ModelError(f"robot '{robot.name}' has no URDF text.")
    prepared, _ = prepare_urdf_text(text, f"URDF of '{robot.name}'")
    full = pin.buildModelFromXML(prepared)
    gm = pin.buildGeomFromUrdfString(
        full, prepared, pin.GeometryType.VISUAL, package_dirs=_package_dirs(robot.urdf_path)
    )
    keep = set(robot.joint_names)
    lock = [full.getJointId(nm) for nm in list(full.names)[1:] if nm not in keep]
    if lock:
        reduced, gm = pin.buildReducedModel(full, gm, lock, pin.neutral(full))
    else:
        reduced = full
    if list(reduced.names) != list(robot.model.names):
        raise ModelError(
            f"the visual model of '{robot.name}' has joints {list(reduced.names)}, the robot "
            f"{list(robot.model.names)}."
        )
    if not parts_from_geometry(gm):
        raise ModelError(f"the URDF of '{robot.name}' has no visual geometry.")
    return gm


def capsule_model(robot: FlexibleJointRobot, *, thin: bool = False) -> pin.GeometryModel:
    """Capsules between joint frames (and out to frames attached to the last joints).

    A cylinder (coal's z axis along the segment) with a sphere at its far end for each
    segment, and a sphere at each joint, as a ``pin.GeometryModel`` like the URDF's.
    The radius is 8 % of the longest segment, clipped to [1, 5] cm; ``thin`` (the stick
    figure of the ghosts) takes 2 %, clipped to [3, 10] mm.
    """
    import coal

    model = robot.model
    segments: list[tuple[int, np.ndarray]] = []  # (joint the segment is fixed to, end point)
    for j in range(1, model.njoints):
        segments.append((int(model.parents[j]), np.asarray(model.jointPlacements[j].translation)))
    for f in model.frames:
        if f.parentJoint > 0:
            segments.append((int(f.parentJoint), np.asarray(f.placement.translation)))
    lengths = [float(np.linalg.norm(p)) for _, p in segments]
    scale = max([v for v in lengths if v > 1e-6], default=0.2)
    radius = max(0.003, min(0.010, 0.02 * scale)) if thin else max(0.01, min(0.05, 0.08 * scale))
    gm = pin.GeometryModel()

    def add(name: str, joint: int, rotation: np.ndarray, position: np.ndarray,
            shape: Any) -> None:
        obj = pin.GeometryObject(name, joint, pin.SE3(rotation, position), shape)
        obj.meshColor = np.array(_PINOCCHIO_DEFAULT_COLOR)  # no colour of its own
        gm.addGeometryObject(obj)

    seen: set[tuple[int, tuple[float, ...]]] = set()
    for i, (j, p) in enumerate(segments):
        L = float(np.linalg.norm(p))
        key = (j, tuple(np.round(p, 6)))
        if L < 1e-6 or key in seen:
            continue
        seen.add(key)
        z = p / L
        a = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
        xax = np.cross(a, z)
        xax /= np.linalg.norm(xax)
        R = np.column_stack([xax, np.cross(z, xax), z])
        add(f"seg{i:02d}", j, R, p / 2, coal.Cylinder(radius, L))
        add(f"end{i:02d}", j, np.eye(3), p, coal.Sphere(1.3 * radius))
    for j in range(1, model.njoints):
        add(f"joint{j:02d}", j, np.eye(3), np.zeros(3), coal.Sphere(1.6 * radius))
    return gm


def visual_model(robot: FlexibleJointRobot, fallback: bool) -> pin.GeometryModel:
    """The URDF's visual model, or with ``fallback`` :func:`capsule_model` if it fails."""
    try:
        return _urdf_model(robot)
    except (ModelError, ValueError, RuntimeError, OSError):
        if not fallback:
            raise
        return capsule_model(robot)


def load_robot_geometry(robot: FlexibleJointRobot, *, fallback: bool = True) -> list[VisualPart]:
    """The visual shapes of ``robot``, each rigidly attached to one joint.

    From the URDF's ``<visual>`` elements when possible (meshes resolved from the
    directories above the URDF, as example-robot-data lays them out); otherwise, with
    ``fallback=True``, capsules between the joint frames.
    """
    return parts_from_geometry(visual_model(robot, fallback))


def meshcat_geometry(loader: Any, obj: Any) -> Any | None:
    """The meshcat geometry of one ``pin.GeometryObject``, made by Pinocchio's loaders.

    Primitives go through ``MeshcatVisualizer.loadPrimitive`` (cylinders and capsules along
    z, boxes, spheres, cones, ellipsoids …) and meshes through
    ``pinocchio.visualize.meshcat_visualizer.loadMesh``, which triangulates the coal mesh
    that Pinocchio loaded from the URDF (vertices already scaled by ``meshScale``).  Not
    ``loadViewerGeometryObject``/``loadMeshFromFile``: for a ``.dae`` file they send a
    ``DaeMeshGeometry`` that keeps the file's own materials (the ghosts could not be
    recoloured) and they fix the material (Phong, no ``depthWrite`` choice), which the
    translucent ghosts need (:func:`_material`).
    """
    import coal
    from pinocchio.visualize.meshcat_visualizer import loadMesh

    if isinstance(obj.geometry, coal.ShapeBase):
        geometry = loader.loadPrimitive(obj)
    elif getattr(obj.geometry, "num_tris", 0) == 0:
        return None  # an empty mesh (not drawn, as in load_robot_geometry)
    else:
        geometry = loadMesh(obj.geometry)
    if geometry is None:
        raise ModelError(f"visual '{obj.name}' has an unsupported shape "
                         f"{type(obj.geometry).__name__}.")
    import meshcat.geometry as mg

    if isinstance(geometry, mg.TriangularMeshGeometry) and getattr(geometry, "color", None) is None:
        return compact_mesh_class()(geometry.vertices, geometry.faces)
    return geometry


@functools.lru_cache(maxsize=1)
def compact_mesh_class() -> type:
    """The mesh class (made on first use: meshcat is imported only to draw)."""
    import meshcat.geometry as mg
    import umsgpack

    class _CompactMesh(mg.TriangularMeshGeometry):  # type: ignore[misc]
        """A triangle mesh sent in half the bytes: 16-bit positions and index.

        meshcat sends positions as float32 and the index as 32-bit integers.  Here the
        positions are quantised to normalised int16 about the mesh's centre c with one
        scale s (the largest half-extent: a resolution of s/32767, 15 µm for a 0.5 m
        link), and the index is 16-bit when the mesh has at most 65 536 vertices (every
        arm of example-robot-data).  The node that holds the mesh must apply
        :attr:`dequantize` (x = c + s·x̂) after its own placement.  meshcat's viewer
        reads both arrays (msgpack extensions 0x13 ``Int16Array``, 0x14
        ``Uint16Array``) as three.js does.
        """

        def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
            super().__init__(vertices, faces)
            v = np.asarray(self.vertices, dtype=np.float64)
            lo, hi = (v.min(axis=0), v.max(axis=0)) if v.size else (np.zeros(3), np.zeros(3))
            self.center = 0.5 * (lo + hi)
            self.scale = float(np.max(np.abs(v - self.center))) if v.size else 0.0
            if self.scale <= 0.0:
                self.scale = 1.0

        @property
        def dequantize(self) -> np.ndarray:
            """(4, 4): the transform from the quantised mesh to its own frame [m]."""
            T = np.diag([self.scale, self.scale, self.scale, 1.0])
            T[:3, 3] = self.center
            return T

        def lower(self, object_data: Any) -> dict[str, Any]:
            out: dict[str, Any] = super().lower(object_data)
            v = (np.asarray(self.vertices, dtype=np.float64) - self.center) / self.scale
            q = np.clip(np.round(v * 32767.0), -32767, 32767).astype("<i2")
            out["data"]["attributes"]["position"] = {
                "itemSize": 3, "type": "Int16Array",
                "array": umsgpack.Ext(0x13, np.ascontiguousarray(q).tobytes()),
                "normalized": True}
            if self.vertices.shape[0] <= 65536:
                faces = np.ascontiguousarray(self.faces, dtype="<u2")
                out["data"]["index"] = {"itemSize": 3, "type": "Uint16Array",
                                        "array": umsgpack.Ext(0x14, faces.tobytes()),
                                        "normalized": False}
            return out

    return _CompactMesh


def part_points(p: VisualPart) -> np.ndarray:
    """Return points of a shape in its own frame.

    Points (M, 3) of a shape in its own frame: the corners of its bounding box, or
    (for meshes) up to 200 of its vertices.
    """
    if p.vertices is not None:
        return np.asarray(p.vertices[:: max(1, len(p.vertices) // 200)], dtype=float)
    if p.kind == "cylinder":  # meshcat cylinders run along y
        half = np.array([p.size[1], p.size[0] / 2, p.size[1]])
    elif p.kind == "sphere":
        half = np.full(3, p.size[0])
    else:
        half = np.asarray(p.size, dtype=float) / 2
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
    return np.asarray(signs * half, dtype=float)
