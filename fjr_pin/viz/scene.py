r"""Meshcat scenes of flexible-joint runs: animations, offline pages and the live viewer.

Meshcat
-------
:func:`animate` draws three copies of the robot and animates them in real time along a
:class:`~fjr_pin.sim.SimulationResult`:

* the links at q(t), opaque;
* the motors at θ(t), an orange "motor ghost" (the spring twist q − θ is the gap between
  the two);
* the reference q_d(t), a green ghost;
* for an output-feedback run (``simulate(..., sensors=)``), the observer's estimate q̂(t),
  a purple ghost.

A ghost is by default a stick figure of thin translucent links drawn over the robot
(``ghosts="thin"``), or a full translucent copy of its shapes (``ghosts="solid"``); each
can be left out (``show_motor``, ``show_reference``, ``show_estimate``).  The floor grid
(:func:`floor_grid`) lies under the whole motion.

The visual geometry is the URDF's (cylinders, spheres, boxes, meshes through
``package://`` URIs), reduced with the same locked joints as the robot; when it cannot be
loaded (no URDF text, a missing mesh) simple capsules are drawn between the joint frames.
Either way it is a ``pin.GeometryModel`` whose meshcat shapes come from Pinocchio's
``MeshcatVisualizer`` loaders (:mod:`fjr_pin.viz.geometry`, which also says why the scene
tree is built here).

By default :func:`animate` records into an *offline* visualizer (no server, no network):
``vis.static_html()`` then returns a self-contained page (meshcat's JavaScript inline)
that plays the animation on load.  The page also reads its URL fragment:

* ``#t=1.25`` pauses the animation at t = 1.25 s (seconds from the start of the run);
* ``controls=0`` hides meshcat's control panel (``#t=1.25&controls=0``), ``legend=0`` the
  legend, ``grid=0`` the floor grid, ``hide=motor,reference`` those layers.

``window.fjrSeek(t)`` does the same from a browser console.  :func:`serve` starts a live
meshcat server on loopback instead and returns its URL; its page has the same legend
(:func:`fjr_pin.viz.page.live_page_html`).

The matplotlib figures are in :mod:`fjr_pin.viz.plots`.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict, Unpack

import numpy as np
import pinocchio as pin

from fjr_pin._io import as_file_path, check_replace, write_user_file
from fjr_pin._validation import did_you_mean, result_array
from fjr_pin.exceptions import ArgumentError, DimensionError, ParameterError
from fjr_pin.viz.geometry import (
    VisualPart,
    capsule_model,
    clean_name,
    compact_mesh_class,
    load_robot_geometry,
    meshcat_geometry,
    own_color,
    part_points,
    parts_from_geometry,
    shape_name,
    visual_model,
)
from fjr_pin.viz.page import LEGEND_PROPERTY, page_html

if TYPE_CHECKING:  # pragma: no cover
    import meshcat

    from fjr_pin.robot.model import FlexibleJointRobot

__all__ = [
    "GHOST_STYLES",
    "LAYERS",
    "LayerOptions",
    "VisualPart",
    "animate",
    "build_animation",
    "floor_grid",
    "load_robot_geometry",
    "offline_visualizer",
    "save_html",
    "serve",
    "close_servers",
]

#: The three robot copies and their default RGBA colours.
LAYERS: dict[str, tuple[float, float, float, float]] = {
    "link": (0.30, 0.42, 0.62, 1.0),
    "motor": (1.00, 0.55, 0.00, 0.35),
    "reference": (0.10, 0.70, 0.25, 0.35),
}
#: Colours of every layer, including the estimate q̂ drawn for output-feedback runs.
_COLORS = {**LAYERS, "estimate": (0.55, 0.25, 0.75, 0.35)}
_ROOT = "fjr"
_MAX_FPS = 60.0
_BACKGROUND = (1.0, 1.0, 1.0)
#: every keyword of :func:`animate` (for "did you mean")
_KEYWORDS = ("vis", "loop", "play", "grid", "colors", "ghosts", "show_motor",
             "show_reference", "show_estimate", "fps")
#: How the ghosts are drawn (:func:`animate`'s ``ghosts``).
GHOST_STYLES = ("thin", "solid")
#: Colour of the floor grid's lines.
_GRID_COLOR = 0xB4B4B4


# =============================================================================== checks


def _result_arrays(robot: FlexibleJointRobot, result: Any) -> tuple[np.ndarray, np.ndarray]:
    """(t (K+1,), x (K+1, 4n)) of ``result``, checked against ``robot``."""
    if not hasattr(robot, "model") or not hasattr(robot, "n_joints"):
        raise ParameterError(
            f"`robot` must be a FlexibleJointRobot (fjr_pin.load_robot), got "
            f"{type(robot).__name__}")
    n = robot.n_joints
    t = result_array(result, "t")
    x = result_array(result, "x")
    if t.ndim != 1 or t.size < 1:
        raise DimensionError(f"`result.t` must be a non-empty (K+1,) array, found {t.shape}.")
    if x.ndim != 2 or x.shape != (t.size, 4 * n):
        raise DimensionError(
            f"`result.x` must have shape (K+1, 4n) = ({t.size}, {4 * n}) for robot "
            f"'{robot.name}' with n = {n} joints, but found {x.shape}; was the result "
            f"simulated with a different robot?"
        )
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise DimensionError("`result.t` must be strictly increasing.")
    return t, x


def _reference_array(robot: FlexibleJointRobot, result: Any, k: int) -> np.ndarray | None:
    q_d = getattr(result, "q_d", None)
    if q_d is None:
        return None
    q_d = np.asarray(q_d, dtype=float)
    if q_d.shape != (k, robot.n_joints):
        raise DimensionError(
            f"`result.q_d` must have shape (K+1, n) = ({k}, {robot.n_joints}), "
            f"found {q_d.shape}."
        )
    if not np.all(np.isfinite(q_d)):
        return None  # no reference (not a tracking controller)
    return q_d


# =============================================================================== offline


class _OfflineWindow:
    """A stand-in for meshcat's ``ViewerWindow`` that keeps the scene in memory.

    It implements the server's scene tree, so ``Visualizer.static_html()`` works with no
    server, no port and no network.
    """

    web_url: str | None = None
    server_proc: None = None

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.info: dict[str, Any] = {}
        self.animation: dict[str, Any] | None = None  # the lowered set_animation command

    def send(self, command: Any) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        cmd = data["type"]
        if cmd == "set_animation":  # kept as data: the page packs its keyframes itself
            self.animation = data
            return
        packed = umsgpack.packb(data)
        path = [p for p in str(data["path"]).split("/") if p]
        if cmd == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if cmd == "set_object":
            node.object = packed
            node.properties = []
        elif cmd == "set_transform":
            node.transform = packed
        elif cmd == "set_property":
            node.properties.append(packed)
        else:
            raise ParameterError(f"the offline meshcat window cannot handle '{cmd}' commands.")

    def commands(self, *, animation: bool = True) -> list[bytes]:
        """The scene as msgpack commands: objects, properties, transforms, then the animation."""
        import umsgpack
        from meshcat.servers.tree import walk

        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if animation and self.animation is not None:
            out.append(umsgpack.packb(self.animation))
        return out

    def get_scene(self) -> str:
        title = f"fjr_pin: {self.info['robot']}" if "robot" in self.info else "fjr_pin"
        return page_html(self.commands(animation=False), self.info, title=title,
                         animation=self.animation)

    def wait(self) -> str:
        raise ParameterError(
            "this is an offline meshcat visualizer (no server); use `fjr_pin.viz.serve(...)` "
            "for a live viewer or `save_html(...)` for a page."
        )

    def get_image(self) -> Any:
        self.wait()

    def open(self) -> _OfflineWindow:
        self.wait()
        return self

    def close(self) -> None:
        pass


def offline_visualizer() -> meshcat.Visualizer:
    """A ``meshcat.Visualizer`` that records its scene in memory (no server, no network).

    ``vis.static_html()`` returns a self-contained page; ``vis.wait()`` and
    ``vis.get_image()`` raise instead of blocking.
    """
    return _visualizer(_OfflineWindow())


def _visualizer(window: _OfflineWindow) -> meshcat.Visualizer:
    import meshcat

    return meshcat.Visualizer(window=window)


# =============================================================================== animation


def _frame_times(t: np.ndarray, fps: float | None) -> tuple[np.ndarray, float]:
    """Playback times (from t[0]) on a uniform grid of ≤ 60 frames per second."""
    T = float(t[-1] - t[0])
    if fps is None:
        rate = 1.0 / float(np.median(np.diff(t))) if t.size > 1 else _MAX_FPS
        fps = min(_MAX_FPS, rate)
    else:
        fps = float(fps)
        if not (0.0 < fps <= _MAX_FPS) or not math.isfinite(fps):
            raise ParameterError(f"`fps` must be in (0, {_MAX_FPS:g}] frames/s, got {fps}.")
    if T <= 0.0:
        return np.zeros(1), fps
    k = int(math.floor(T * fps + 1e-9))
    tau = np.arange(k + 1) / fps
    if T - tau[-1] > 1e-9:
        tau = np.append(tau, T)
    return tau, fps


def _interp(t: np.ndarray, y: np.ndarray, ti: np.ndarray) -> np.ndarray:
    if t.size == 1:
        return np.repeat(y[:1], ti.size, axis=0)
    return np.column_stack([np.interp(ti, t, y[:, i]) for i in range(y.shape[1])])


def _joint_node(model: pin.Model, j: int) -> str:
    return f"{j:02d}_{clean_name(model.names[j])}"


class LayerOptions(TypedDict, total=False):
    """Which layers to animate and how often, for :func:`build_animation` and :func:`animate`.

    ``show_motor`` (default True): the motor ghost at θ(t); ``show_reference`` (default
    True): the reference ghost at q_d(t), skipped if ``q_d`` is absent or NaN;
    ``show_estimate`` (default True): the estimate ghost at q̂(t) of an output-feedback
    run; ``fps`` (default None): the keyframe rate, ≤ 60 frames/s, None for min(60, the
    data rate).
    """

    show_motor: bool
    show_reference: bool
    show_estimate: bool
    fps: float | None


def _layer_trajectories(
    robot: FlexibleJointRobot, result: Any, layers: LayerOptions, caller: str
) -> tuple[np.ndarray, float, dict[str, np.ndarray]]:
    """Keyframe times, rate and the joint positions of each layer.

    ``layers`` are the :class:`LayerOptions` given to ``caller`` (the defaults are here);
    another keyword raises :class:`~fjr_pin.exceptions.ArgumentError` (a ``TypeError``).
    """
    unknown = sorted(set(layers) - set(LayerOptions.__annotations__))
    if unknown:
        raise ArgumentError(
            f"{caller}() got unexpected keyword argument(s) {unknown}; the layer options are "
            f"{', '.join(LayerOptions.__annotations__)}.{did_you_mean(unknown[0], _KEYWORDS)}"
        )
    show_motor = layers.get("show_motor", True)
    show_reference = layers.get("show_reference", True)
    show_estimate = layers.get("show_estimate", True)
    fps = layers.get("fps")
    t, x = _result_arrays(robot, result)
    n = robot.n_joints
    tau, rate = _frame_times(t, fps)
    ti = t[0] + tau
    out = {"link": _interp(t, x[:, :n], ti)}
    if show_motor:
        out["motor"] = _interp(t, x[:, 2 * n : 3 * n], ti)
    if show_reference:
        q_d = _reference_array(robot, result, t.size)
        if q_d is not None:
            out["reference"] = _interp(t, q_d, ti)
    x_hat = getattr(result, "x_hat", None)
    if x_hat is not None and show_estimate:  # output feedback: q̂ where the observer gave one
        q_hat = np.asarray(x_hat, dtype=float)[:, :n]
        ok = np.all(np.isfinite(q_hat), axis=1)
        if ok.any():
            out["estimate"] = _interp(t[ok], q_hat[ok], ti)
    return tau, rate, out


def build_animation(
    robot: FlexibleJointRobot, result: Any, *, vis: meshcat.Visualizer | None = None,
    **layers: Unpack[LayerOptions],
) -> meshcat.animation.Animation:
    """The keyframes of :func:`animate` as a ``meshcat.animation.Animation``.

    One clip per joint node ``/fjr/<layer>/<jj>_<joint>`` (layers ``"link"`` at q,
    ``"motor"`` at θ, ``"reference"`` at q_d) with ``position`` and ``quaternion``
    tracks: the joint placement ``oMi`` from forward kinematics of ``robot.model``.
    Frames are uniform in time at ``fps`` (default: the data rate, at most 60 frames/s);
    keyframe ``k`` is at ``k / fps`` seconds after ``result.t[0]``.  ``layers``: the
    keywords of :class:`LayerOptions`.
    """
    import meshcat
    from meshcat.animation import Animation, AnimationClip, AnimationTrack

    tau, rate, layer_q = _layer_trajectories(robot, result, layers, "build_animation")
    base = (vis if vis is not None else meshcat.Visualizer(window=_OfflineWindow()))[_ROOT]
    model = robot.model
    data = model.createData()
    frames = list(tau * rate)
    anim = Animation(default_framerate=rate)
    for layer, Q in layer_q.items():
        pos = np.zeros((model.njoints, tau.size, 3))
        quat = np.zeros((model.njoints, tau.size, 4))
        for k in range(tau.size):
            pin.forwardKinematics(model, data, Q[k])
            for j in range(1, model.njoints):
                oMi = data.oMi[j]
                pos[j, k] = oMi.translation
                quat[j, k] = pin.Quaternion(oMi.rotation).coeffs()  # x, y, z, w (three.js)
        for j in range(1, model.njoints):
            path = base[layer][_joint_node(model, j)].path
            tracks = {
                "position": AnimationTrack("position", "vector3", list(frames),
                                           pos[j].tolist()),
                "quaternion": AnimationTrack("quaternion", "quaternion", list(frames),
                                             quat[j].tolist()),
            }
            anim.clips[path] = AnimationClip(tracks=tracks, fps=rate)
    return anim


def _material(color: Sequence[float], *, on_top: bool = False) -> Any:
    """A meshcat material of RGBA ``color``; ``on_top`` draws it over the opaque links."""
    import meshcat.geometry as g

    r, gg, b, a = (float(c) for c in color)
    rgb = (int(round(255 * r)) << 16) | (int(round(255 * gg)) << 8) | int(round(255 * b))
    if on_top:  # a thin ghost: seen through the links it follows, never hidden by them
        return g.MeshLambertMaterial(color=rgb, opacity=min(a, 1.0), transparent=True,
                                     depthWrite=False, depthTest=False)
    if a >= 1.0:
        return g.MeshLambertMaterial(color=rgb, opacity=a, transparent=False)
    # translucent ghosts write no depth: overlapping surfaces of one ghost (and of the
    # two ghosts) blend evenly instead of hiding each other in a mottled pattern
    return g.MeshLambertMaterial(color=rgb, opacity=a, transparent=True, depthWrite=False)


def _placeholder() -> Any:
    """A vanishing box, replaced in the page by a geometry sent once (``info["shared"]``)."""
    import meshcat.geometry as g

    return g.Box([1e-6, 1e-6, 1e-6])


def _css(color: Sequence[float]) -> str:
    r, g, b = (float(c) for c in color[:3])
    a = float(color[3]) if len(color) > 3 else 1.0
    return f"rgba({round(255 * r)}, {round(255 * g)}, {round(255 * b)}, {max(a, 0.75):.2f})"


#: Legend text of each layer (the page shows it beside the layer's colour).
LAYER_LABELS: dict[str, str] = {
    "link": "links at q(t)",
    "motor": "motor ghost at θ(t): offset from the links by the spring twist q − θ, "
             "not a tracking error",
    "reference": "reference ghost at q_d(t): its gap to the links is the tracking error",
    "estimate": "estimate ghost at q̂(t): the observer's estimate of the links",
}


def _extreme_poses(Q: np.ndarray, budget: int = 40) -> np.ndarray:
    """Select the frames of ``Q`` that bound the motion.

    Frames of ``Q`` (K, n) that bound the motion: each joint's minimum and maximum,
    plus up to ``budget`` evenly spaced frames.
    """
    idx = set(np.linspace(0, len(Q) - 1, min(budget, len(Q))).astype(int).tolist())
    idx |= set(np.argmin(Q, axis=0).tolist()) | set(np.argmax(Q, axis=0).tolist())
    return np.asarray(Q[sorted(idx)])


def scene_bounds(robot: FlexibleJointRobot, parts: Sequence[VisualPart],
                 qs: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Return the corners of the world box holding the robot's shapes.

    (lower, upper) corners [m] of the world box holding every shape of ``robot`` at the
    poses ``qs`` (forward kinematics of each shape's bounding points).
    """
    model, data = robot.model, robot.model.createData()
    pts = [np.zeros((1, 3))]
    local = [(p, part_points(p)) for p in parts]
    for q in qs:
        pin.forwardKinematics(model, data, q)
        pts.append(np.array([data.oMi[j].translation for j in range(model.njoints)]))
        for p, P in local:
            M = np.asarray(data.oMi[p.joint].homogeneous) @ p.placement
            pts.append(P @ M[:3, :3].T + M[:3, 3])
    allp = np.vstack(pts)
    return allp.min(axis=0), allp.max(axis=0)


def _nice_step(span: float) -> float:
    """The spacing of about ten grid cells over ``span`` [m]: 1, 2 or 5 × 10^k."""
    raw = max(span, 1e-3) / 10.0
    k = math.floor(math.log10(raw))
    return float(next(m * 10.0**k for m in (1.0, 2.0, 5.0, 10.0) if m * 10.0**k >= raw))


def floor_grid(lower: np.ndarray, upper: np.ndarray, *, pieces: int = 8) -> np.ndarray:
    """Return the line segments of a floor grid under the scene box [lower, upper].

    The grid lies in the plane z = min(lower_z, 0): at the base's height, or below the
    lowest point of the motion when the arm reaches under its base.  It is a square
    centred under the box, 1.3 times its larger horizontal side, with a spacing of
    1, 2 or 5 × 10^k m (about ten cells).  Each line is cut into ``pieces`` segments so
    that no segment is long enough to pass behind the camera (a line crossing the
    camera's plane is dropped whole by some WebGL renderers, Chromium's software one
    among them).

    Returns
    -------
    numpy.ndarray
        (3, 2 S) float32 world points [m]; columns 2 s and 2 s + 1 are the ends of
        segment s (``meshcat.geometry.LineSegments`` layout).
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    z = min(float(lower[2]), 0.0)
    cx, cy = 0.5 * (lower[:2] + upper[:2])
    side = 1.3 * max(float(upper[0] - lower[0]), float(upper[1] - lower[1]), 0.2)
    step = _nice_step(side)
    m = int(math.ceil(0.5 * side / step))
    ticks = np.arange(-m, m + 1) * step
    cuts = np.linspace(-m * step, m * step, pieces + 1)
    segs = []
    for c in ticks:
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            segs.append([[cx + a, cy + c, z], [cx + b, cy + c, z]])  # along x
            segs.append([[cx + c, cy + a, z], [cx + c, cy + b, z]])  # along y
    return np.asarray(segs, dtype=np.float32).reshape(-1, 3).T.copy()


def _grid_object(lower: np.ndarray, upper: np.ndarray) -> Any:
    import meshcat.geometry as g

    return g.LineSegments(g.PointsGeometry(floor_grid(lower, upper)),
                          g.LineBasicMaterial(color=_GRID_COLOR))


def _camera_view(lower: np.ndarray, upper: np.ndarray) -> dict[str, list[float]]:
    """Return the camera position and orbit target for a scene.

    Camera position and orbit target for a scene whose box [lower, upper] is centred
    on the origin, in the camera parent's frame (meshcat rotates the camera node by
    Rx(π/2): local (x, y, z) is world (x, −z, y)).  The distance fits the box's
    circumscribed sphere into meshcat's 75° vertical field of view with a margin.
    """
    radius = max(0.5 * float(np.linalg.norm(upper - lower)), 0.2)
    d = np.array([0.35, -1.0, 0.45])
    eye = 2.0 * radius * d / np.linalg.norm(d)
    return {"position": [float(eye[0]), float(eye[2]), float(-eye[1])],
            "target": [0.0, 0.0, 0.0]}


def animate(
    robot: FlexibleJointRobot,
    result: Any,
    *,
    vis: meshcat.Visualizer | None = None,
    loop: bool = True,
    play: bool = True,
    grid: bool = True,
    colors: Mapping[str, Sequence[float]] | None = None,
    ghosts: str = "thin",
    **layers: Unpack[LayerOptions],
) -> meshcat.Visualizer:
    """Draw ``robot`` and animate it along ``result`` in real time.

    Parameters
    ----------
    robot : FlexibleJointRobot
        The robot of the run (n joints).
    result : SimulationResult or any object with ``t`` (K+1,) [s], ``x`` (K+1, 4n)
        (x = [q, q̇, θ, θ̇]) and optionally ``q_d`` (K+1, n) [rad].
    vis : meshcat.Visualizer, optional
        Where to draw (e.g. a live ``meshcat.Visualizer()``); default: a new
        :func:`offline_visualizer`.  The subtree ``/fjr`` is replaced.
    loop, play : bool
        Repeat the animation forever; start playing on load.
    grid : bool
        Show the floor grid: lines in the plane z = min(0, the lowest point of the
        motion), under the robot (:func:`floor_grid`); it replaces meshcat's own grid
        (the "Grid" entry of meshcat's control panel switches it).
    colors : mapping, optional
        RGBA overrides per layer (``"link"``, ``"motor"``, ``"reference"``,
        ``"estimate"``).
    ghosts : {"thin", "solid"}
        How the ghosts are drawn.  ``"thin"`` (default): a stick figure of thin
        translucent links (a cylinder from each joint to the next, a small sphere at each
        joint), drawn over the robot so that it is never hidden inside the links and never
        blends with their surfaces; its opacity is twice the colour's alpha (at most 1).
        ``"solid"``: full translucent copies of the robot's visual shapes.
    **layers
        ``show_motor``, ``show_reference``, ``show_estimate`` (bool, default True):
        draw the motor ghost at θ(t), the reference ghost at q_d(t) (skipped if ``q_d``
        is absent or NaN) and the estimate ghost at q̂(t) (output-feedback runs);
        ``fps``: keyframe rate (≤ 60 frames/s), default min(60, data rate)
        (:class:`LayerOptions`).

    Returns
    -------
    meshcat.Visualizer
        ``vis``; ``vis.static_html()`` is a page that plays the run.

    Raises
    ------
    DimensionError
        ``result`` does not fit the robot (e.g. it has a different n).
    ParameterError
        An unknown layer in ``colors`` or an unknown ``ghosts`` style.
    """
    from pinocchio.visualize import MeshcatVisualizer

    if ghosts not in GHOST_STYLES:
        raise ParameterError(f"`ghosts` must be one of {', '.join(map(repr, GHOST_STYLES))}, "
                             f"got {ghosts!r}.")

    _layer_trajectories(robot, result, layers, "animate")  # check the keywords first
    if vis is None:
        vis = offline_visualizer()
    unknown = set(colors or {}) - set(_COLORS)
    if unknown:
        raise ParameterError(f"unknown layer(s) {sorted(unknown)} in `colors`; "
                             f"valid: {', '.join(_COLORS)}.")
    anim = build_animation(robot, result, vis=vis, **layers)
    _, _, layer_q = _layer_trajectories(robot, result, layers, "animate")
    gm = visual_model(robot, True)
    parts = parts_from_geometry(gm)
    model = robot.model
    loader = MeshcatVisualizer(model, visual_model=gm)  # its loaders only: no viewer, no server
    meshes = {p.name: p for p in parts if p.kind == "mesh"}

    def geometry(i: int, obj: Any) -> Any | None:
        # a mesh's triangles were read once into its part; the others go to the loaders
        part = meshes.get(shape_name(i, obj))
        if part is not None and part.vertices is not None and part.faces is not None:
            return compact_mesh_class()(part.vertices, part.faces)
        return meshcat_geometry(loader, obj)

    shapes = [(obj, shape_name(i, obj), geom, own_color(obj))
              for i, obj in enumerate(gm.geometryObjects)
              if (geom := geometry(i, obj)) is not None]
    thin = ghosts == "thin"
    ghost_shapes: list[tuple[Any, str, Any, tuple[float, ...] | None]]
    if thin:  # the ghosts' stick figure: primitives only, a few hundred bytes each
        sticks = capsule_model(robot, thin=True)
        ghost_shapes = [(obj, shape_name(i, obj), meshcat_geometry(loader, obj), None)
                        for i, obj in enumerate(sticks.geometryObjects)]
    else:
        ghost_shapes = shapes
    data = model.createData()
    root = vis[_ROOT]
    root.delete()
    # An offline page holds each mesh once: the ghosts get a placeholder and the page's
    # script gives them the link layer's geometry (``info["shared"]``), with their own
    # material.  A live viewer gets every copy (it has no such script).
    offline = isinstance(vis.window, _OfflineWindow) and "link" in layer_q
    shared: list[list[str]] = []
    for layer, Q in layer_q.items():
        base_color = tuple((colors or {}).get(layer, _COLORS[layer]))
        if len(base_color) == 3:
            base_color = (*base_color, _COLORS[layer][3])
        pin.forwardKinematics(model, data, Q[0])
        for j in range(1, model.njoints):
            node = root[layer][_joint_node(model, j)]
            node.set_transform(np.asarray(data.oMi[j].homogeneous))
        ghost = layer != "link"
        if ghost and thin:
            base_color = (*base_color[:3], min(1.0, 2.0 * float(base_color[3])))
        for obj, name, geom, own in ghost_shapes if ghost else shapes:
            j = int(obj.parentJoint)
            node = root[layer]["base"] if j == 0 else root[layer][_joint_node(model, j)]
            color = own if layer == "link" and own is not None and not colors else base_color
            shape = node[name]
            if ghost and thin:
                shape.set_object(geom, _material(color, on_top=True))
            elif offline and ghost and hasattr(geom, "faces"):
                link = root["link"]["base"] if j == 0 else root["link"][_joint_node(model, j)]
                shared.append([shape.path.lower(), link[name].path.lower()])
                shape.set_object(_placeholder(), _material(color))
            else:
                shape.set_object(geom, _material(color))
            # a quantised mesh (geometry.compact_mesh_class) is scaled back by its node
            shape.set_transform(np.asarray(obj.placement.homogeneous)
                                @ getattr(geom, "dequantize", np.eye(4)))
    vis["/Background"].set_property("top_color", list(_BACKGROUND))
    vis["/Background"].set_property("bottom_color", list(_BACKGROUND))
    vis["/Axes"].set_property("visible", False)
    lower, upper = scene_bounds(robot, parts, [q for Q in layer_q.values()
                                               for q in _extreme_poses(Q)])
    vis["/Grid"].set_object(_grid_object(lower, upper))
    vis["/Grid"].set_property("visible", bool(grid))
    # centre the scene on the origin, where meshcat's orbit target sits (the live viewer
    # cannot move it), and put the camera where it sees the whole box
    shift = np.eye(4)
    shift[:3, 3] = -0.5 * (lower + upper)
    root.set_transform(shift)
    vis["/Grid"].set_transform(shift)
    view = _camera_view(lower, upper)
    vis["/Cameras/default/rotated/<object>"].set_property("position", view["position"])
    vis.set_animation(anim, play=play, repetitions=math.inf if loop else 1)
    t = np.asarray(result.t, dtype=float)
    drawn = [
        {"name": layer, "label": LAYER_LABELS[layer],
         "css": _css(tuple((colors or {}).get(layer, _COLORS[layer])))}
        for layer in layer_q
    ]
    legend = {"robot": robot.name, "n_joints": robot.n_joints,
              "duration": float(t[-1] - t[0]), "t0": float(t[0]), "layers": drawn}
    # the live page (fjr_pin.viz.server) reads its legend from this property of /fjr
    root.set_property(LEGEND_PROPERTY, json.dumps(legend))
    if isinstance(vis.window, _OfflineWindow):
        vis.window.info = {**legend, "fps": float(anim.default_framerate), "camera": view,
                           "bounds": [lower.tolist(), upper.tolist()], "shared": shared}
    return vis


def save_html(
    robot: FlexibleJointRobot, result: Any, path: str | os.PathLike[str], *,
    overwrite: bool = False, **kwargs: Any
) -> Path:
    """Write a self-contained page that plays the animation of :func:`animate`.

    The page inlines meshcat's viewer (no network needed) and the keyframes; it plays on
    load and loops.  Its URL fragment ``#t=SECONDS`` pauses it at that time and
    ``controls=0`` hides the control panel.  ``kwargs`` go to :func:`animate` (``vis`` is
    not accepted: the page is built offline).  An existing file at ``path`` is replaced
    only if fjr_pin wrote it and it is unchanged since (the page ends with fjr_pin's
    signature, an HTML comment), or with ``overwrite=True`` (else
    :class:`~fjr_pin.exceptions.ParameterError`).
    """
    if "vis" in kwargs:
        raise ArgumentError("save_html() builds its own offline visualizer; do not pass `vis`.")
    check_replace(as_file_path(path, "path"), overwrite, "path")  # before building the page
    vis = animate(robot, result, **kwargs)
    return write_user_file(path, vis.static_html(), overwrite=overwrite, name="path",
                           sign="xml")


_LIVE: list[Any] = []


def serve(robot: FlexibleJointRobot, result: Any, *, host: str = "127.0.0.1",
          port: int | None = None, zmq_url: str | None = None, detach: bool = False,
          **kwargs: Any) -> str:
    """Start a meshcat server on loopback, animate ``result`` in it and return its URL.

    The server (:func:`fjr_pin.viz.server.start_server`) listens on ``host`` (default
    127.0.0.1; another address is a :class:`~fjr_pin.viz.server.ExposedServerWarning`)
    and ``port`` (default: the first free one from 7000); the scene is sent over ZMQ on
    127.0.0.1 and is complete when this returns, and the URL answers.  The server stops
    with :func:`close_servers` or at exit, unless ``detach`` (then it outlives this
    process).  ``zmq_url`` sends to an already running server instead.  ``kwargs`` go to
    :func:`animate`.
    """
    import meshcat

    from fjr_pin.viz.server import start_server

    _result_arrays(robot, result)  # fail before starting a server
    url = None
    if zmq_url is None:
        server = start_server(host, port, detach=detach)
        zmq_url, url = server.zmq_url, server.web_url
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL
        vis = meshcat.Visualizer(zmq_url=zmq_url)
    _LIVE.append(vis)
    animate(robot, result, vis=vis, **kwargs)
    return str(url or vis.url())


def close_servers() -> None:
    """Stop the meshcat servers started by :func:`serve`.

    Stop the meshcat servers started by :func:`serve` (detached ones too) and close
    the connections to them.
    """
    from fjr_pin.viz.server import stop_servers

    while _LIVE:
        vis = _LIVE.pop()
        try:
            vis.window.zmq_socket.close(linger=0)
        except Exception:  # pragma: no cover - best effort  # noqa: S110
            pass
    stop_servers()
