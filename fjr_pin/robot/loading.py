"""Loading robots: URDF text checks, joint selection, the TOML beside a URDF, example-robot-data.

Everything here works on Pinocchio models and files and knows nothing of the flexible-joint
class, which calls these functions from its constructors
(:meth:`~fjr_pin.robot.model.FlexibleJointRobot.from_urdf` and friends):

* :func:`prepare_urdf_text` checks joint types, names and axes and turns ``continuous``
  joints into bounded ``revolute`` ones (nq = nv);
* :func:`build_model` builds the Pinocchio model and locks the joints not selected;
* :func:`urdf_parameters` merges the TOML beside a URDF with explicit arguments;
* :data:`ERD_ARMS` / :func:`erd_urdf_path` name the example-robot-data arms.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from fjr_pin._io import missing_file
from fjr_pin._validation import did_you_mean
from fjr_pin.exceptions import ModelError, ParameterError, UnsupportedJointError, URDFNotFoundError
from fjr_pin.robot.parameters import read_parameters_file

__all__ = [
    "ERD_ARMS",
    "build_model",
    "check_fixed_base",
    "check_joint_types",
    "erd_urdf_path",
    "prepare_urdf_text",
    "read_text",
    "select_joints",
    "urdf_parameters",
]

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
_UNBOUNDED = {
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
}
_CONTINUOUS_LIMIT = "1e6"  # rad; a "continuous" joint becomes a revolute joint with these bounds

# example-robot-data fixed-base serial arms: name -> (loader class, default joints or None).
# Grippers / fingers are locked by the default joint selection.
ERD_ARMS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "ur3": ("UR3Loader", None),
    "ur5": ("UR5Loader", None),
    "ur10": ("UR10Loader", None),
    "panda": ("PandaLoader", tuple(f"panda_joint{i}" for i in range(1, 8))),
    "kinova": ("KinovaLoader", None),
    "xarm7": ("xArm7Loader", None),
    "z1": ("Z1Loader", tuple(f"joint{i}" for i in range(1, 7))),
    "double_pendulum": ("DoublePendulumLoader", None),
}



def erd_urdf_path(name: str) -> Path:
    """The URDF file of an example-robot-data arm, without loading it."""
    from example_robot_data import robots_loader as rl

    loader = getattr(rl, ERD_ARMS[name][0])
    sub: str = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    root: str = rl.getModelPath(sub)
    return Path(root) / sub


def prepare_urdf_text(text: str, where: str) -> tuple[str, list[str]]:
    """Check joint types and turn ``continuous`` joints into bounded ``revolute`` ones.

    Pinocchio models a continuous joint as an unbounded revolute joint with nq = 2
    (cos, sin) and nv = 1; the flexible-joint state needs nq = nv = n, so the joint
    becomes a plain revolute joint with the same axis and placement.

    Returns the rewritten URDF text and the names of the converted joints.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{where} is not valid XML: {exc}") from exc
    if root.tag != "robot":
        raise ModelError(f"{where} is not a URDF: the root element is <{root.tag}>, not <robot>.")
    for tag in ("link", "joint"):
        seen: set[str] = set()
        for el in root.findall(tag):  # direct children (<transmission> nests <joint>)
            el_name = el.get("name", "")
            if el_name in seen:
                raise ModelError(
                    f"{where} has two <{tag}> elements named '{el_name}'; URDF names must be "
                    f"unique: rename one of them."
                )
            seen.add(el_name)
    for link in root.findall("link"):
        check_inertial(link, where)
    check_joint_elements(root, where)
    converted: list[str] = []
    for joint in root.findall("joint"):  # not the <joint> references inside <transmission>
        jtype = joint.get("type", "")
        name = joint.get("name", "?")
        axis = joint.find("axis")
        if jtype in ("revolute", "continuous", "prismatic") and axis is not None:
            try:
                vec = [float(v) for v in axis.get("xyz", "1 0 0").split()]
            except ValueError:
                vec = []
            if len(vec) != 3 or not all(math.isfinite(v) for v in vec) or not any(vec):
                raise ModelError(
                    f"joint '{name}' in {where} has the axis xyz='{axis.get('xyz')}'; a "
                    f"{jtype} joint needs a non-zero axis of three finite numbers (e.g. "
                    f"xyz='0 0 1')."
                )
        if jtype not in ("revolute", "continuous", "prismatic", "fixed", "floating", "planar"):
            raise UnsupportedJointError(
                f"joint '{name}' in {where} is of type '{jtype}'; only revolute, continuous, "
                f"prismatic and fixed joints are supported (a spring and a motor act on one "
                f"degree of freedom). Make it 'fixed' or split it into 1-DOF joints.",
                joint=name,
                joint_type=jtype,
            )
        if jtype in ("floating", "planar"):
            raise UnsupportedJointError(
                f"joint '{name}' in {where} is of type '{jtype}'; a flexible-joint robot needs "
                f"a fixed-base serial chain of revolute/prismatic joints. Make it 'fixed' or "
                f"remove it.",
                joint=name,
                joint_type=jtype,
            )
        if jtype == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit")
                limit.set("effort", "1e6")
                limit.set("velocity", "1e6")
            limit.set("lower", "-" + _CONTINUOUS_LIMIT)
            limit.set("upper", _CONTINUOUS_LIMIT)
            converted.append(name)
    if not converted:
        return text, converted
    return ET.tostring(root, encoding="unicode"), converted


def _triple(el: ET.Element, attr: str, what: str) -> None:
    """Refuse an ``xyz``/``rpy`` attribute that is not three finite numbers."""
    raw = el.get(attr)
    if raw is None:
        return
    try:
        vec = [float(v) for v in raw.split()]
    except ValueError:
        vec = []
    if len(vec) != 3 or not all(math.isfinite(v) for v in vec):
        raise ModelError(f"{what} has {attr}='{raw}'; it must be three finite numbers "
                         f"(e.g. {attr}='0 0 0').")


def check_joint_elements(root: ET.Element, where: str) -> None:
    """Refuse joints that name a missing link, or have a bad origin or limit.

    Each ``<parent link>`` / ``<child link>`` must be a ``<link>`` of the file; every
    ``<origin>`` (of joints, inertials, visuals) three finite numbers per attribute; a
    ``<limit>``'s ``effort`` and ``velocity`` finite and >= 0, and ``lower <= upper``.
    Each message names the joint or link.
    """
    links = {el.get("name", "") for el in root.findall("link")}
    for link in root.findall("link"):
        for origin in link.iter("origin"):
            for attr in ("xyz", "rpy"):
                _triple(origin, attr, f"an <origin> of link '{link.get('name', '?')}' in {where}")
    for joint in root.findall("joint"):
        what = f"joint '{joint.get('name', '?')}' in {where}"
        for tag in ("parent", "child"):
            el = joint.find(tag)
            name = None if el is None else el.get("link")
            if name is None:
                raise ModelError(f"{what} has no <{tag} link=\"…\"/>; a joint connects a "
                                 f"parent link to a child link: add it.")
            if name not in links:
                raise ModelError(
                    f"{what} names the {tag} link '{name}', which is not a <link> of the "
                    f"file; fix the name, or add <link name=\"{name}\"/>.")
        j_origin = joint.find("origin")
        if j_origin is not None:
            for attr in ("xyz", "rpy"):
                _triple(j_origin, attr, f"the <origin> of {what}")
        limit = joint.find("limit")
        if limit is None:
            continue
        for attr, unit in (("effort", "N·m or N"), ("velocity", "rad/s or m/s")):
            if limit.get(attr) is not None and _number(limit, attr, f"the <limit> of {what}") < 0:
                raise ModelError(f"the <limit> of {what} has {attr}='{limit.get(attr)}'; "
                                 f"the {attr} limit must be >= 0 [{unit}].")
        if limit.get("lower") is not None and limit.get("upper") is not None:
            lo = _number(limit, "lower", f"the <limit> of {what}")
            hi = _number(limit, "upper", f"the <limit> of {what}")
            if lo > hi:
                raise ModelError(f"the <limit> of {what} has lower='{limit.get('lower')}' > "
                                 f"upper='{limit.get('upper')}'; swap them.")


def _number(el: ET.Element, attr: str, what: str) -> float:
    raw = el.get(attr, "0")
    try:
        v = float(raw)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise ModelError(f"{what} has {attr}='{raw}'; it must be a finite number.")
    return v


def check_inertial(link: ET.Element, where: str) -> None:
    """Refuse a physically impossible ``<inertial>`` with a :class:`ModelError`.

    Refused: an ``<inertial>`` without ``<mass>``, a negative mass, a zero mass with a
    non-zero inertia tensor, or an inertia tensor that is not positive semidefinite or
    breaks the triangle inequality of principal moments (each ≤ the sum of the other two:
    ``ixx ≤ iyy + izz`` in principal axes).

    Point masses (zero inertia) are allowed; a relative tolerance of 1e-6 of the trace
    absorbs rounding in published URDFs.
    """
    inertial = link.find("inertial")
    if inertial is None:
        return
    what = f"link '{link.get('name', '?')}' in {where}"
    mass = inertial.find("mass")
    if mass is None:
        raise ModelError(f"{what} has an <inertial> without a <mass>; add "
                         f"<mass value=\"…\"/> [kg] to it (or remove the <inertial>).")
    m = _number(mass, "value", f"the <mass> of {what}")
    if m < 0:
        raise ModelError(f"{what} has a negative mass {mass.get('value')} kg; a mass is >= 0.")
    el = inertial.find("inertia")
    if el is None:
        return
    v = {k: _number(el, k, f"the <inertia> of {what}")
         for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    tensor = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                       [v["ixz"], v["iyz"], v["izz"]]])
    if m == 0 and np.any(tensor != 0):
        raise ModelError(
            f"{what} has zero mass but a non-zero inertia tensor; a body with rotational "
            f"inertia has mass: give its <mass>, or set its <inertia> to zero."
        )
    lam = np.linalg.eigvalsh(tensor)  # ascending principal moments
    tol = 1e-6 * float(np.sum(np.abs(lam)))
    moments = ", ".join(f"{x:.6g}" for x in lam)
    if lam[0] < -tol:
        raise ModelError(
            f"{what} has an inertia tensor that is not positive semidefinite (principal "
            f"moments {moments} kg·m²); no body has a negative moment of inertia: check the "
            f"signs of ixx, iyy, izz and the size of the products ixy, ixz, iyz."
        )
    if lam[2] > lam[0] + lam[1] + tol:
        raise ModelError(
            f"{what} has a physically impossible inertia tensor: its largest principal "
            f"moment {lam[2]:.6g} exceeds the sum of the other two ({lam[0]:.6g} + "
            f"{lam[1]:.6g}) kg·m²; a rigid body has each principal moment <= the sum of the "
            f"other two (e.g. ixx <= iyy + izz). Fix the <inertia> of this link."
        )


def mimic_joints(text: str) -> dict[str, str]:
    """``{joint: joint it mimics}`` for the ``<mimic>`` elements of a URDF text."""
    root = ET.fromstring(text)
    out: dict[str, str] = {}
    for joint in root.findall("joint"):
        m = joint.find("mimic")
        if m is not None:
            out[joint.get("name", "?")] = m.get("joint", "?")
    return out


def check_mimic(model: pin.Model, text: str, where: str) -> None:
    """Refuse ``<mimic>`` couplings the flexible-joint model cannot keep.

    Pinocchio reads a mimic joint as an independent joint; the flexible-joint model would
    give it its own spring and motor, breaking the coupling q_m = a·q + b silently.  A
    mimic joint may be locked together with the joint it mimics (the Panda's fingers);
    an actuated mimic joint, or a locked one whose leader moves, is refused.
    """
    actuated = set(list(model.names)[1:])
    for name, leader in mimic_joints(text).items():
        if name in actuated:
            raise UnsupportedJointError(
                f"joint '{name}' in {where} mimics joint '{leader}' (<mimic>); the "
                f"flexible-joint model would make it an independent actuated joint with its "
                f"own spring and motor. Lock it and '{leader}' (leave both out of `joints=`), "
                f"remove the <mimic> element to actuate it independently, or make it "
                f"'fixed'.",
                joint=name,
                joint_type="mimic",
            )
        if leader in actuated:
            raise UnsupportedJointError(
                f"joint '{name}' in {where} mimics the actuated joint '{leader}', but is "
                f"locked, which breaks the coupling; lock '{leader}' too, or remove the "
                f"<mimic> element.",
                joint=name,
                joint_type="mimic",
            )


def check_joint_types(model: pin.Model) -> None:
    """Refuse every joint that is not a bounded 1-DOF revolute or prismatic joint, naming it."""
    for j in range(1, model.njoints):
        short = model.joints[j].shortname()
        name = model.names[j]
        if short in _REVOLUTE or short in _PRISMATIC:
            continue
        if short in _UNBOUNDED:
            raise UnsupportedJointError(
                f"joint '{name}' is an unbounded revolute joint ({short}, nq = 2, nv = 1); "
                f"load the robot with `FlexibleJointRobot.from_urdf`, which turns continuous "
                f"joints into revolute ones, or rebuild the model with bounded revolute joints.",
                joint=name,
                joint_type=short,
            )
        raise UnsupportedJointError(
            f"joint '{name}' is of type {short}; only 1-DOF revolute and prismatic joints "
            f"can carry a spring and a motor. Lock it (`joints=` selects the actuated "
            f"joints) or remove it.",
            joint=name,
            joint_type=short,
        )


def select_joints(model: pin.Model, joints: Sequence[str] | None) -> pin.Model:
    """Keep the joints named in ``joints`` and lock all others at the neutral configuration."""
    if joints is None:
        return model
    if isinstance(joints, str):
        joints = [joints]
    valid = list(model.names)[1:]
    for name in joints:
        if name not in valid:
            raise ModelError(
                f"unknown joint '{name}' in `joints`.{did_you_mean(name, valid)} "
                f"Valid joint names: {', '.join(valid)}."
            )
    if len(set(joints)) != len(joints):
        raise ModelError(f"`joints` lists a joint twice: {list(joints)}.")
    lock = [model.getJointId(name) for name in valid if name not in joints]
    if not lock:
        return model
    return pin.buildReducedModel(model, lock, pin.neutral(model))


def read_text(path: Path, what: str) -> str:
    """The UTF-8 text of ``path``; a file that is not UTF-8 is refused, naming it."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ModelError(
            f"{what} file '{path.name}' is not UTF-8 text ({exc.reason} at byte {exc.start}); "
            f"save it as UTF-8."
        ) from exc


def check_fixed_base(model: pin.Model) -> None:
    """Refuse a free-flyer root: a flexible-joint robot has a fixed base."""
    if not isinstance(model, pin.Model):
        raise ModelError(f"`model` must be a pinocchio.Model, got {type(model).__name__}.")
    if model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer":
        raise UnsupportedJointError(
            f"joint '{model.names[1]}' is a free-flyer root; a flexible-joint robot needs "
            f"a fixed base. Build the model without a root joint.",
            joint=model.names[1],
            joint_type="JointModelFreeFlyer",
        )


def build_model(text: str, where: str, joints: Sequence[str] | None) -> pin.Model:
    """The Pinocchio model of a URDF text (checked by :func:`prepare_urdf_text`).

    Joints not in ``joints`` are locked (:func:`select_joints`).
    """
    prepared, _ = prepare_urdf_text(text, where)
    try:
        model = pin.buildModelFromXML(prepared)
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"Pinocchio cannot build a model from {where}: {exc}") from exc
    model = select_joints(model, joints)
    check_mimic(model, text, where)
    return model


def urdf_parameters(
    path: Path, parameters_file: str | os.PathLike[str] | None, given: dict[str, Any]
) -> dict[str, Any]:
    """Explicit arguments (``given``, ``None`` = not given) over the TOML beside the URDF.

    The TOML is ``parameters_file`` or, by default, the file with the URDF's stem and suffix
    ``.toml``, if present.  ``stiffness`` and ``motor_inertia`` must come from one of them.
    """
    if not path.is_file():
        raise URDFNotFoundError(
            missing_file(path, "URDF file") + "; check the path, or use "
            "`fjr_pin.available_robots()` for the shipped and example-robot-data arms."
        )
    toml = Path(parameters_file) if parameters_file is not None else path.with_suffix(".toml")
    if parameters_file is not None and not toml.is_file():
        raise URDFNotFoundError(missing_file(parameters_file, "parameter file") + ".")
    params = read_parameters_file(toml) if toml.is_file() else {}
    merged = {k: (v if v is not None else params.get(k)) for k, v in given.items()}
    for key in ("stiffness", "motor_inertia"):
        if merged[key] is None:
            raise ParameterError(
                f"`{key}` is required for '{path.name}': pass `{key}=` or write a file "
                f"'{toml.name}' beside the URDF with the key `{key}`."
            )
    for key in ("motor_damping", "link_damping"):
        if merged.get(key) is None:
            merged[key] = 0.0
    return merged
