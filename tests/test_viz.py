"""Tests of fjr_pin.viz: meshcat keyframes, the exported page, and the plots."""

from __future__ import annotations

import base64
import importlib.resources
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from fjr_pin import viz
from fjr_pin.exceptions import DimensionError, FjrPinError, ParameterError
from fjr_pin.robot.model import FlexibleJointRobot

URDF_DIR = Path(str(importlib.resources.files("fjr_pin._urdf")))
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class FakeResult:
    """The attributes of a SimulationResult that viz reads."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    q_d: np.ndarray
    x_star: np.ndarray
    u_star: np.ndarray
    e: np.ndarray
    du: np.ndarray
    metrics: dict[str, float] = field(default_factory=dict)
    success: bool = True


def fake_result(n: int, t_final: float = 3.0, dt: float = 1e-3) -> FakeResult:
    """q_i = 0.9 sin(2t + i), θ = q + 0.1 cos 3t, q_d lagging q by 0.2 s (analytic)."""
    t = np.arange(0.0, t_final + dt / 2, dt)
    ph = np.arange(n)
    q = 0.9 * np.sin(2 * t[:, None] + ph)
    dq = 1.8 * np.cos(2 * t[:, None] + ph)
    th = q + 0.1 * np.cos(3 * t)[:, None]
    dth = dq - 0.3 * np.sin(3 * t)[:, None]
    q_d = 0.9 * np.sin(2 * (t[:, None] - 0.2) + ph)
    x = np.hstack([q, dq, th, dth])
    x_star = np.hstack([q_d, dq, q_d, dq])
    u_star = 5.0 * np.sin(t)[:, None] * np.ones(n)
    u = u_star + 0.3 * np.cos(4 * t)[:, None]
    e = q - q_d
    metrics = {"e_linf": float(np.max(np.abs(e))), "e_l2": 1.0}
    return FakeResult(t, x, u, q_d, x_star, u_star, e, u - u_star, metrics)


def page_commands(html: str) -> list[dict[str, Any]]:
    """The meshcat commands embedded in an exported page, decoded from msgpack."""
    import umsgpack

    m = re.search(r'<script type="application/json" id="fjr-commands">(.*?)</script>', html,
                  flags=re.S)
    assert m is not None, "the page has no embedded command list"
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(m.group(1))]


def animation_of(html: str) -> dict[str, Any]:
    """The page's set_animation command, rebuilt as its script does from the float32
    keyframes of ``fjr-animation`` (meshcat's own command is no longer in the list)."""
    assert not [c for c in page_commands(html) if c["type"] == "set_animation"]
    m = re.search(r'<script type="application/json" id="fjr-animation">(.*?)</script>', html,
                  flags=re.S)
    assert m is not None, "the page has no embedded animation"
    data = json.loads(m.group(1))
    animations = []
    for a in data["animations"]:
        tracks = []
        for tr in a["tracks"]:
            v = np.frombuffer(base64.b64decode(tr["values"]), dtype="<f4").reshape(
                -1, tr["width"])
            tracks.append({"name": tr["name"], "type": tr["type"],
                           "keys": [{"time": float(i), "value": row.tolist()}
                                    for i, row in enumerate(v)]})
        animations.append({"path": a["path"], "clip": {"fps": a["fps"], "name": a["name"],
                                                        "tracks": tracks}})
    options = dict(data["options"])
    if options.get("repetitions") is None:
        options["repetitions"] = math.inf
    return {"type": "set_animation", "animations": animations, "options": options}


# ----------------------------------------------------------------------------- keyframes


def angle_about_y(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation angle of unit quaternions that rotate about the y axis."""
    x, y, z, w = np.asarray(quat_xyzw).T
    assert np.allclose(x, 0, atol=1e-9) and np.allclose(z, 0, atol=1e-9)
    return 2.0 * np.arctan2(y, w)  # type: ignore[no-any-return]


@pytest.mark.parametrize("robot_name", ["spong", "yang_fu"])
def test_keyframes_follow_forward_kinematics(robot_name: str, request: Any) -> None:
    """Every layer's joint nodes carry position/quaternion tracks equal to oMi(q(t_k))
    at uniformly spaced frames (≤ 60 fps) spanning the run in real time."""
    robot: FlexibleJointRobot = request.getfixturevalue(robot_name)
    n = robot.n_joints
    res = fake_result(n)
    anim = viz.build_animation(robot, res)
    paths = {p.lower(): clip for p, clip in anim.clips.items()}
    model, data = robot.model, robot.model.createData()
    expected = {f"/meshcat/fjr/{layer}/{j:02d}_{model.names[j]}"
                for layer in viz.LAYERS for j in range(1, model.njoints)}
    assert set(paths) == expected
    fps = anim.default_framerate
    assert fps == pytest.approx(60.0)
    for path, clip in paths.items():
        layer = path.split("/")[3]
        j = int(path.split("/")[4][:2])
        frames = np.array(clip.tracks["position"].frames)
        times = frames / clip.fps
        assert times[0] == 0.0 and times[-1] == pytest.approx(res.t[-1])
        assert np.allclose(np.diff(times), 1.0 / 60.0)
        src = {"link": res.x[:, :n], "motor": res.x[:, 2 * n : 3 * n], "reference": res.q_d}
        for k in (0, len(times) // 3, len(times) - 1):
            q = np.array([np.interp(times[k], res.t, src[layer][:, i]) for i in range(n)])
            pin.forwardKinematics(model, data, q)
            oMi = data.oMi[j]
            assert np.allclose(clip.tracks["position"].values[k], oMi.translation, atol=1e-9)
            quat = pin.Quaternion(np.array(oMi.rotation)).coeffs()
            got = np.array(clip.tracks["quaternion"].values[k])
            assert min(np.linalg.norm(got - quat), np.linalg.norm(got + quat)) < 1e-9


def test_one_dof_link_rotates_by_q_about_y(spong: FlexibleJointRobot) -> None:
    """The single joint turns about y (URDF axis 0 1 0): the keyframe angle is q(t)."""
    res = fake_result(1)
    anim = viz.build_animation(spong, res, fps=25)
    clip = next(c for p, c in anim.clips.items() if p.lower() == "/meshcat/fjr/link/01_joint1")
    times = np.array(clip.tracks["quaternion"].frames) / clip.fps
    assert clip.fps == 25
    ang = angle_about_y(np.array(clip.tracks["quaternion"].values))
    assert np.allclose(ang, 0.9 * np.sin(2 * times), atol=1e-9)


def test_motor_and_reference_ghosts_can_be_switched_off(spong: FlexibleJointRobot) -> None:
    res = fake_result(1)
    only_link = viz.build_animation(spong, res, show_motor=False, show_reference=False)
    assert {p.lower().split("/")[3] for p in only_link.clips} == {"link"}
    no_ref = FakeResult(**{**res.__dict__, "q_d": np.full_like(res.q_d, np.nan)})
    layers = {p.lower().split("/")[3] for p in viz.build_animation(spong, no_ref).clips}
    assert layers == {"link", "motor"}


def test_estimate_ghost_can_be_switched_off(spong: FlexibleJointRobot) -> None:
    res = fake_result(1)
    with_hat = type("WithEstimate", (), {**res.__dict__, "x_hat": res.x + 0.05})()
    layers = {p.lower().split("/")[3] for p in viz.build_animation(spong, with_hat).clips}
    assert layers == {"link", "motor", "reference", "estimate"}
    off = viz.build_animation(spong, with_hat, show_estimate=False)
    assert {p.lower().split("/")[3] for p in off.clips} == {"link", "motor", "reference"}


# ----------------------------------------------------------------------------- pictures


def float32_array(packed: dict[str, Any]) -> np.ndarray:
    """A numpy array of a meshcat-packed ``Float32Array`` attribute."""
    data = packed["array"]
    return np.frombuffer(getattr(data, "data", data), dtype="<f4")


def grid_points(html: str) -> np.ndarray:
    """(P, 3) end points of the floor grid's segments in an exported page [m]."""
    objs = [c for c in page_commands(html) if c["type"] == "set_object"
            and c["path"].lower() == "/grid"]
    assert len(objs) == 1, "the page sets no floor grid"
    geometry = objs[0]["object"]["geometries"][0]
    return float32_array(geometry["data"]["attributes"]["position"]).reshape(-1, 3)


def lowest_point(robot: FlexibleJointRobot, res: Any, layers: tuple[str, ...]) -> float:
    """The lowest world z [m] of every visual shape's bounding points over every sample
    of the run, for the given layers' joint positions (forward kinematics)."""
    from fjr_pin.viz.geometry import part_points as _part_points

    n = robot.n_joints
    cols = {"link": res.x[:, :n], "motor": res.x[:, 2 * n : 3 * n], "reference": res.q_d}
    model, data = robot.model, robot.model.createData()
    parts = viz.load_robot_geometry(robot)
    low = 0.0
    for layer in layers:
        for q in cols[layer][::10]:
            pin.forwardKinematics(model, data, q)
            for p in parts:
                M = np.asarray(data.oMi[p.joint].homogeneous) @ p.placement
                low = min(low, float(np.min(_part_points(p) @ M[2, :3] + M[2, 3])))
    return low


@pytest.mark.parametrize("robot_name", ["spong", "yang_fu"])
def test_floor_grid_is_under_every_point_of_the_motion(robot_name: str, request: Any,
                                                       tmp_path: Path) -> None:
    """The grid is flat, no higher than the base (z = 0) and below every shape at every
    sample of the run, and within 2 cm of the lowest of them; it spans the motion."""
    robot: FlexibleJointRobot = request.getfixturevalue(robot_name)
    res = fake_result(robot.n_joints)
    html = viz.save_html(robot, res, tmp_path / "a.html").read_text(encoding="utf-8")
    pts = grid_points(html)
    z = pts[:, 2]
    assert np.ptp(z) == 0.0
    low = lowest_point(robot, res, ("link", "motor", "reference"))
    assert z[0] <= min(low, 0.0) + 1e-6
    assert z[0] > low - 0.02
    assert np.ptp(pts[:, 0]) > 0.2 and np.ptp(pts[:, 1]) > 0.2


def test_floor_grid_at_the_base_for_a_motion_above_it() -> None:
    """A box above z = 0 gets its grid at z = 0, a square 1.3 times the box's larger side
    in cells of 1, 2 or 5 × 10^k m, cut into short segments."""
    from fjr_pin.viz.scene import floor_grid

    pts = floor_grid(np.array([-0.2, -0.1, 0.3]), np.array([0.6, 0.3, 1.0]), pieces=4).T
    assert np.all(pts[:, 2] == 0.0)
    assert np.ptp(pts[:, 0]) == pytest.approx(np.ptp(pts[:, 1]))
    assert np.ptp(pts[:, 0]) >= 1.3 * 0.8 - 1e-6
    assert np.mean(pts[:, :2], axis=0) == pytest.approx([0.2, 0.1], abs=1e-6)
    seg = np.linalg.norm(pts[1::2] - pts[0::2], axis=1)
    assert np.allclose(seg, np.ptp(pts[:, 0]) / 4, atol=1e-6)
    # lines along y (constant x): side 1.04 m / 10 = 0.104 m rounds up to 0.2 m cells
    a, b = pts[0::2], pts[1::2]
    along_y = np.isclose(a[:, 0], b[:, 0])
    xs = np.unique(np.round(a[along_y, 0], 6))
    assert np.allclose(np.diff(xs), 0.2)
    assert xs.size == 7  # ±3 cells about the centre cover the 1.04 m square


def ghost_objects(html: str, layer: str) -> list[dict[str, Any]]:
    return [c["object"] for c in page_commands(html) if c["type"] == "set_object"
            and c["path"].lower().startswith(f"/meshcat/fjr/{layer}/")]


@pytest.mark.slow
def test_thin_ghosts_are_a_stick_figure_drawn_over_the_links(tmp_path: Path) -> None:
    """UR5: the link layer has the URDF's meshes; each ghost layer only cylinders and
    spheres (a few millimetres thick), drawn without depth test at twice the colour's
    alpha; ``ghosts="solid"`` gives the ghosts the links' shapes again."""
    robot = FlexibleJointRobot.from_example_robot_data("ur5", stiffness=100.0,
                                                       motor_inertia=0.5)
    res = fake_result(robot.n_joints, t_final=0.3)
    thin = viz.save_html(robot, res, tmp_path / "thin.html").read_text(encoding="utf-8")
    link_types = {o["geometries"][0]["type"] for o in ghost_objects(thin, "link")}
    assert "BufferGeometry" in link_types  # meshes
    for layer in ("motor", "reference"):
        objs = ghost_objects(thin, layer)
        assert objs
        for o in objs:
            geometry, material = o["geometries"][0], o["materials"][0]
            assert geometry["type"] in ("CylinderGeometry", "SphereGeometry")
            size = geometry.get("radiusTop", geometry.get("radius"))
            assert 0.002 < size < 0.02
            assert material["depthTest"] is False and material["transparent"] is True
            assert material["opacity"] == pytest.approx(2 * viz.LAYERS[layer][3])
    solid = viz.save_html(robot, res, tmp_path / "solid.html", ghosts="solid").read_text(
        encoding="utf-8")
    assert len(ghost_objects(solid, "motor")) == len(ghost_objects(solid, "link"))


def test_the_legend_travels_with_the_scene(spong: FlexibleJointRobot, tmp_path: Path) -> None:
    """The /fjr node carries the legend (robot, layers, labels) as a JSON property, which
    the live viewer's page reads; that page has the exported page's legend script."""
    from fjr_pin.viz.page import LEGEND_PROPERTY, live_page_html

    html = viz.save_html(spong, fake_result(1), tmp_path / "a.html",
                         show_reference=False).read_text(encoding="utf-8")
    props = [c for c in page_commands(html) if c["type"] == "set_property"
             and c["path"].lower() == "/meshcat/fjr" and c["property"] == LEGEND_PROPERTY]
    assert len(props) == 1
    legend = json.loads(props[0]["value"])
    assert legend["robot"] == "spong_1dof" and legend["n_joints"] == 1
    assert [layer["name"] for layer in legend["layers"]] == ["link", "motor"]
    assert legend["duration"] == pytest.approx(3.0)
    live = live_page_html()
    assert "window.fjrLegend = function" in live and "window.fjrLegend = function" in html
    assert f'"{LEGEND_PROPERTY}"' in live and 'id="fjr-legend"' in live
    assert 'src="main.min.js"' in live and "viewer.connect()" in live


# ----------------------------------------------------------------------------- page


def test_save_html_is_self_contained_and_plays(spong: FlexibleJointRobot,
                                               tmp_path: Path) -> None:
    """The page inlines meshcat's viewer, the robot's shapes for every layer and the
    keyframes; it autoplays, loops, and loads nothing from the network."""
    res = fake_result(1)
    page = viz.save_html(spong, res, tmp_path / "anim.html")
    html = page.read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in html and len(html) > 100_000  # viewer JS inline
    assert not re.search(r"<script[^>]*\ssrc\s*=", html, flags=re.I)
    assert not re.search(r"<link[^>]*\shref\s*=", html, flags=re.I)
    assert not re.search(r"""(src|href)\s*=\s*["']?https?://""", html, flags=re.I)
    assert not re.search(r"""fetch\(\s*["']https?://""", html)
    cmds = page_commands(html)
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    for layer in viz.LAYERS:
        assert any(p.startswith(f"/meshcat/fjr/{layer}/01_joint1/") for p in objects)
    anim = animation_of(html)
    assert anim["options"]["play"] is True and math.isinf(anim["options"]["repetitions"])
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    assert set(clips) == {f"/meshcat/fjr/{layer}/01_joint1" for layer in viz.LAYERS}
    clip = clips["/meshcat/fjr/link/01_joint1"]
    tracks = {tr["name"]: tr for tr in clip["tracks"]}
    assert set(tracks) == {".position", ".quaternion"}
    keys = tracks[".quaternion"]["keys"]
    assert len(keys) == 181  # 3 s at 60 frames/s
    ang = angle_about_y(np.array([k["value"] for k in keys]))
    times = np.array([k["time"] for k in keys]) / clip["fps"]
    assert np.allclose(ang, 0.9 * np.sin(2 * times), atol=1e-6)
    # the seek hook reads the URL fragment
    assert "fjrSeek" in html and "location.hash" in html


def test_static_html_of_offline_visualizer_matches_save_html(spong: FlexibleJointRobot,
                                                             tmp_path: Path) -> None:
    res = fake_result(1, t_final=1.0)
    vis = viz.animate(spong, res)
    page = viz.save_html(spong, res, tmp_path / "p.html")
    assert animation_of(vis.static_html()) == animation_of(page.read_text(encoding="utf-8"))


def test_offline_visualizer_never_blocks(spong: FlexibleJointRobot) -> None:
    """wait() / get_image() would block without a browser; offline they raise at once."""
    vis = viz.offline_visualizer()
    with pytest.raises(FjrPinError, match="offline"):
        vis.wait()
    with pytest.raises(FjrPinError, match="offline"):
        vis.get_image()


def test_serve_starts_a_loopback_server(spong: FlexibleJointRobot) -> None:
    res = fake_result(1, t_final=0.5)
    try:
        url = viz.serve(spong, res)
        assert re.match(r"http://127\.0\.0\.1:\d+/static/", url)
    finally:
        viz.close_servers()


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "change, exception, match",
    [
        ({"x": np.zeros((3001, 8))}, DimensionError, r"\(3001, 4\).*n = 1 joints.*\(3001, 8\)"),
        ({"t": np.linspace(0, 1, 10)}, DimensionError, r"result\.x"),
        ({"q_d": np.zeros((3001, 2))}, DimensionError, r"result\.q_d"),
        ({"t": np.zeros(3001)}, DimensionError, "strictly increasing"),
    ],
)
def test_result_that_does_not_fit_the_robot_raises(
    spong: FlexibleJointRobot, change: dict[str, Any], exception: type[Exception], match: str
) -> None:
    res = FakeResult(**{**fake_result(1).__dict__, **change})
    with pytest.raises(exception, match=match):
        viz.animate(spong, res)


def test_two_joint_result_on_one_joint_robot_raises(spong: FlexibleJointRobot,
                                                    yang_fu: FlexibleJointRobot) -> None:
    with pytest.raises(DimensionError, match="spong_1dof"):
        viz.save_html(spong, fake_result(2), "unused.html")
    with pytest.raises(DimensionError):
        viz.build_animation(yang_fu, fake_result(1))


@pytest.mark.parametrize("kwargs, exception, match", [
    ({"fps": 0.0}, ParameterError, "fps"),
    ({"fps": 120.0}, ParameterError, "fps"),
    ({"colors": {"ghost": (1, 0, 0, 1)}}, ParameterError, "ghost"),
    ({"speed": 2.0}, TypeError, "speed"),
    ({"ghosts": "outline"}, ParameterError, "`ghosts` must be one of 'thin', 'solid'"),
])
def test_bad_options_raise(spong: FlexibleJointRobot, kwargs: dict[str, Any],
                           exception: type[Exception], match: str) -> None:
    with pytest.raises(exception, match=match):
        viz.animate(spong, fake_result(1, t_final=0.2), **kwargs)


# ----------------------------------------------------------------------------- geometry


def test_urdf_shapes_of_the_shipped_robots(spong: FlexibleJointRobot,
                                           yang_fu: FlexibleJointRobot) -> None:
    """The 1-DOF arm is a 1 m rod (cylinder) with a bob (sphere) at its end."""
    parts = viz.load_robot_geometry(spong)
    kinds = sorted(p.kind for p in parts)
    assert kinds == ["cylinder", "sphere"]
    bob = next(p for p in parts if p.kind == "sphere")
    assert bob.joint == 1 and np.allclose(bob.placement[:3, 3], [0, 0, -1.0])
    rod = next(p for p in parts if p.kind == "cylinder")
    assert rod.size == pytest.approx((1.0, 0.02))
    # meshcat cylinders run along y; the placement turns y onto the URDF's z axis
    assert np.allclose(rod.placement[:3, :3] @ [0, 1, 0], [0, 0, 1])
    assert {p.joint for p in viz.load_robot_geometry(yang_fu)} == {1, 2}


def test_capsules_when_there_is_no_urdf(yang_fu: FlexibleJointRobot) -> None:
    robot = FlexibleJointRobot.from_model(yang_fu.model, stiffness=100.0, motor_inertia=1.0)
    assert robot.urdf_text is None
    parts = viz.load_robot_geometry(robot)
    assert {p.kind for p in parts} == {"cylinder", "sphere"}
    assert all(p.color is None for p in parts)  # drawn in the layer colours, not black
    # a segment from joint 1 to joint 2, fixed to joint 1, as long as the link
    L = float(np.linalg.norm(robot.model.jointPlacements[2].translation))
    assert any(p.joint == 1 and p.kind == "cylinder" and p.size[0] == pytest.approx(L)
               for p in parts)
    with pytest.raises(FjrPinError):
        viz.load_robot_geometry(robot, fallback=False)


def test_meshes_of_an_example_robot_data_arm() -> None:
    """UR5 visuals are meshes resolved through package:// URIs."""
    ur5 = FlexibleJointRobot.from_example_robot_data("ur5", stiffness=100.0, motor_inertia=0.1)
    parts = viz.load_robot_geometry(ur5, fallback=False)
    assert parts and all(p.kind == "mesh" for p in parts)
    assert {p.joint for p in parts} == set(range(ur5.model.njoints))
    assert all(p.vertices is not None and p.vertices.shape[1] == 3 for p in parts)


def test_locked_joints_reduce_the_visual_model() -> None:
    """Panda's fingers are locked: its visuals attach to the 7 arm joints (and the base)."""
    panda = FlexibleJointRobot.from_example_robot_data("panda", stiffness=100.0,
                                                       motor_inertia=0.1)
    parts = viz.load_robot_geometry(panda, fallback=False)
    assert panda.n_joints == 7
    assert max(p.joint for p in parts) == 7 and len(parts) > 8


# ----------------------------------------------------------------------------- plots


def assert_png(path: Path, min_bytes: int = 8_000) -> None:
    import matplotlib.image as mpimg

    assert path.read_bytes()[:8] == PNG_MAGIC
    assert path.stat().st_size > min_bytes
    img = mpimg.imread(path)
    assert img.shape[0] > 200 and img.shape[1] > 300
    assert float(np.std(img[..., :3])) > 0.02  # not a blank canvas


def test_save_all_plots(tmp_path: Path) -> None:
    res = fake_result(2)
    paths = viz.save_all_plots(res, tmp_path / "plots", value_fn=lambda t, x: float(x @ x))
    assert [p.name for p in paths] == ["tracking_error.png", "effort.png", "spring_twist.png",
                                       "value.png"]
    for p in paths:
        assert_png(p)


def test_plots_also_write_svg(tmp_path: Path) -> None:
    paths = viz.plot_tracking_error(fake_result(1), tmp_path / "e", svg=True)
    assert [p.name for p in paths] == ["e.png", "e.svg"]
    assert_png(paths[0])
    assert paths[1].read_text(encoding="utf-8").lstrip().startswith("<?xml")


def test_many_joints_share_one_axes(tmp_path: Path) -> None:
    for p in viz.save_all_plots(fake_result(9, t_final=1.0), tmp_path):
        assert_png(p)


def test_value_plot_calls_value_fn_at_every_sample(tmp_path: Path) -> None:
    res = fake_result(1, t_final=0.5)
    calls: list[float] = []

    def value(t: float, x: np.ndarray) -> float:
        assert x.shape == (4,)
        calls.append(t)
        return 1.0 + float(x @ x)

    assert_png(viz.plot_value(res, value, tmp_path / "v.png")[0])
    assert np.array_equal(calls, res.t)


def test_comparison_plot(tmp_path: Path) -> None:
    a, b = fake_result(2), fake_result(2)
    b = FakeResult(**{**b.__dict__, "e": 0.3 * b.e, "success": False})
    assert_png(viz.plot_comparison({"H∞ d=3": a, "PD": b}, tmp_path / "cmp.png")[0])
    with pytest.raises(DimensionError, match="same number of joints"):
        viz.plot_comparison({"a": a, "b": fake_result(1)}, tmp_path / "bad.png")
    with pytest.raises(ParameterError):
        viz.plot_comparison({}, tmp_path / "bad.png")


@dataclass
class FakeRoa:
    directions: np.ndarray
    radii: np.ndarray
    level_radii: np.ndarray
    scale: np.ndarray
    level: float = 0.5
    s_max: float = 4.0


def test_roa_plot(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    d = rng.standard_normal((24, 4))
    roa = FakeRoa(d / np.linalg.norm(d, axis=1, keepdims=True), rng.uniform(0.5, 4, 24),
                  rng.uniform(0.2, 1, 24), np.ones(4))
    assert_png(viz.plot_roa(roa, tmp_path / "roa.png")[0])


@dataclass
class QuadraticDesign:
    """V(x) = ½ xᵀ P x with P = diag(p)."""

    p: np.ndarray

    @property
    def n_states(self) -> int:
        return int(self.p.size)

    def value(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        return 0.5 * np.sum(self.p * X**2, axis=1)  # type: ignore[no-any-return]


def test_level_slice_of_an_ellipse(tmp_path: Path) -> None:
    """The default extent is 1.4 × the semi-axes √(2c/p_i) of {½ xᵀPx ≤ c}."""
    design = QuadraticDesign(np.array([1.0, 4.0, 9.0, 16.0]))
    assert viz.plots._axis_extent(design.value, 4, 1, 2.0) == pytest.approx(1.0, rel=1e-9)
    assert_png(viz.plot_level_slice(design, 2.0, tmp_path / "slice.png", dims=(0, 1))[0])
    assert_png(viz.plot_level_slice(design, 2.0, tmp_path / "s2.png", dims=(2, 3),
                                    extent=(-2, 2, -1, 1))[0])
    with pytest.raises(DimensionError, match="dims"):
        viz.plot_level_slice(design, 2.0, tmp_path / "bad.png", dims=(0, 0))
    with pytest.raises(ParameterError, match="level"):
        viz.plot_level_slice(design, -1.0, tmp_path / "bad.png")


def test_save_all_plots_does_not_replace_files(tmp_path: Path) -> None:
    """A folder already holding a file of one of its names is refused, nothing written,
    unless overwrite=True."""
    from fjr_pin.exceptions import ParameterError

    (tmp_path / "effort.png").write_bytes(b"my own figure")
    with pytest.raises(ParameterError, match=r"already holds effort\.png; save_all_plots "
                                             r"does not replace files unless "
                                             r"`overwrite=True`"):
        viz.save_all_plots(fake_result(1), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["effort.png"]
    assert (tmp_path / "effort.png").read_bytes() == b"my own figure"
    paths = viz.save_all_plots(fake_result(1), tmp_path, overwrite=True)
    assert [p.name for p in paths] == ["tracking_error.png", "effort.png", "spring_twist.png"]
    assert_png(tmp_path / "effort.png")
