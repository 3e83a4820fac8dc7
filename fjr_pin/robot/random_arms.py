r"""Random spatial serial arms with harmonic drives: a benchmark population.

A rule or constant chosen on a few robots says little about arms it has not seen.
:func:`random_arm` draws an arm from a documented distribution, reproducibly from its
index, and assigns it to one of two halves: ``"tune"`` (for choosing rules and
constants) or ``"report"`` (touched only to report).  ``benchmarks/heldout_arms.py``
scores controllers on both halves.

The distribution
----------------
For arm index i (seed ``numpy.random.default_rng([ARM_SEED, i])``):

===================  ===========================================================
quantity             draw
===================  ===========================================================
joints n             uniform on {2, …, 7}
joint axes           joint 1 about the vertical z (base yaw), joint 2 about y
                     (shoulder pitch); each later joint about y (p = 0.5), z
                     (p = 0.3) or x (p = 0.2) of its link frame
link length l_j      uniform on [0.15, 0.6] m, along the link's z (up at q = 0)
link offset d_j      the next joint sits d_j to the side (link x), d_j uniform on
                     [0.03, 0.15] m with alternating sign, as the shoulder and elbow
                     offsets of industrial arms (no joint axis carries a coaxial chain)
link mass m_j        l_j · ρ_j · 0.8^(j−1), ρ_j uniform on [4, 12] kg/m (links get
                     lighter toward the tool)
link inertia         a rod of radius r_j = 0.03 + 0.05·l_j m about its centre:
                     m(3r² + l²)/12 across, m r²/2 along
tool                 a payload p uniform on [0.5, 2] kg: a solid cylinder of radius
                     0.1 m and height 0.1 m whose centre is 0.08 m to the side of
                     and 0.1 m beyond the last link's tip (merged into that link's
                     inertial by the parallel-axis rule)
stiffness k_j        log-uniform on [3e3, 3e4] N·m/rad (harmonic drives)
rotor inertia J_j    log-uniform on [0.05, 1] kg·m² (reflected through the gear)
motor damping D_m    uniform on [0, 1] N·m·s/rad; link damping 0
half                 ``"tune"`` for even i, ``"report"`` for odd i
===================  ===========================================================

At q = 0 the arm stands straight up.  The URDF joint limits are wide (±1e6), so torque
limits are the benchmark's to set (its rule: twice the task's feedforward peak).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import ParameterError
from fjr_pin.robot.model import FlexibleJointRobot

__all__ = ["ARM_SEED", "RandomArm", "random_arm", "random_arms"]

#: the root seed of the population (arm i uses ``default_rng([ARM_SEED, i])``)
ARM_SEED = 20_051_028

Half = Literal["tune", "report"]
_AXES = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}


@dataclass(frozen=True)
class RandomArm:
    """One arm of the population: its draw, its URDF text and its half.

    Attributes
    ----------
    index : int
        i, the arm's index in the population.
    half : {"tune", "report"}
        Which half the arm belongs to.
    axes : tuple of str
        Joint axes ``"x"``, ``"y"`` or ``"z"`` of the link frames.
    link_length, link_offset, link_mass, stiffness, motor_inertia, motor_damping : (n,)
        l [m], d [m], m [kg] (payload excluded), k [N·m/rad], J [kg·m²],
        D_m [N·m·s/rad].
    payload : float
        Tool mass at the last link's tip [kg].
    urdf : str
        The URDF text of the rigid arm.
    """

    index: int
    half: Half
    axes: tuple[str, ...]
    link_length: FloatArray
    link_offset: FloatArray
    link_mass: FloatArray
    payload: float
    stiffness: FloatArray
    motor_inertia: FloatArray
    motor_damping: FloatArray
    urdf: str

    @property
    def name(self) -> str:
        """``arm<index>_<n>dof``."""
        return f"arm{self.index:02d}_{len(self.axes)}dof"

    @property
    def n_joints(self) -> int:
        """n, the number of joints."""
        return len(self.axes)

    def robot(self) -> FlexibleJointRobot:
        """The flexible-joint robot: this URDF with the drawn drives."""
        import pinocchio as pin

        model = pin.buildModelFromXML(self.urdf)
        return FlexibleJointRobot.from_model(
            model, self.stiffness, self.motor_inertia, motor_damping=self.motor_damping,
            link_damping=np.zeros(self.n_joints), name=self.name)


#: the tool: radius and height [m] of its cylinder, its centre from the flange [m]
TOOL_RADIUS, TOOL_HEIGHT, TOOL_CENTRE = 0.1, 0.1, (0.08, 0.0, 0.1)


def _inertial(mass: float, length: float, offset: float, radius: float, payload: float
              ) -> tuple[float, FloatArray, FloatArray]:
    """(mass [kg], centre of mass (3,) [m], inertia about it (3, 3) [kg·m²]) of link j.

    The link is a rod of the given radius from its joint to (offset, 0, length), plus, on
    the last link, the tool cylinder; parts are combined by the parallel-axis rule.
    """
    parts: list[tuple[float, FloatArray, FloatArray]] = []
    c = np.array([offset / 2.0, 0.0, length / 2.0])
    rod_len = math.hypot(offset, length)
    across = mass * (3.0 * radius**2 + rod_len**2) / 12.0
    parts.append((mass, c, np.diag([across, across, mass * radius**2 / 2.0])))
    if payload > 0.0:
        tc = np.array([offset, 0.0, length]) + np.array(TOOL_CENTRE)
        t_across = payload * (3.0 * TOOL_RADIUS**2 + TOOL_HEIGHT**2) / 12.0
        parts.append((payload, tc, np.diag([t_across, t_across,
                                            payload * TOOL_RADIUS**2 / 2.0])))
    m = float(sum(p[0] for p in parts))
    com: FloatArray = np.sum([p[0] * p[1] for p in parts], axis=0) / m
    inertia: FloatArray = np.zeros((3, 3))
    for mi, ci, Ii in parts:
        r = ci - com
        inertia += Ii + mi * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return m, com, inertia


def _xyz(v: Sequence[float] | FloatArray) -> str:
    """Three numbers as URDF text (exact repr of each float)."""
    return " ".join(repr(float(x)) for x in v)


def _urdf(name: str, axes: tuple[str, ...], lengths: FloatArray, offsets: FloatArray,
          masses: FloatArray, payload: float) -> str:
    n = len(axes)
    lines = ['<?xml version="1.0"?>', f'<robot name="{name}">', '  <link name="base"/>']
    for j in range(n):
        li, di = float(lengths[j]), float(offsets[j])
        radius = 0.03 + 0.05 * li
        m, c, I = _inertial(float(masses[j]), li, di, radius, payload if j == n - 1 else 0.0)
        lines += [
            f'  <link name="link{j + 1}">',
            "    <inertial>",
            f'      <origin xyz="{_xyz(c)}" rpy="0 0 0"/>',
            f'      <mass value="{float(m)!r}"/>',
            "      <inertia " + " ".join(
                f'i{a}{b}="{float(I["xyz".index(a), "xyz".index(b)])!r}"'
                for a, b in ("xx", "xy", "xz", "yy", "yz", "zz")) + "/>",
            "    </inertial>",
            "    <visual>",
            f'      <origin xyz="{_xyz([di / 2, 0.0, li / 2])}" '
            f'rpy="0 {float(math.atan2(di, li))!r} 0"/>',
            f'      <geometry><cylinder radius="{float(radius)!r}" '
            f'length="{float(math.hypot(di, li))!r}"/></geometry>',
            "    </visual>",
            "  </link>",
        ]
    for j in range(n):
        parent = "base" if j == 0 else f"link{j}"
        x, z = (0.0, 0.0) if j == 0 else (float(offsets[j - 1]), float(lengths[j - 1]))
        lines += [
            f'  <joint name="joint{j + 1}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="link{j + 1}"/>',
            f'    <origin xyz="{float(x)!r} 0 {float(z)!r}" rpy="0 0 0"/>',
            f'    <axis xyz="{_AXES[axes[j]]}"/>',
            '    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>',
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def random_arm(index: int) -> RandomArm:
    """Arm ``index`` (≥ 0) of the population (see the module docstring for the draw)."""
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or index < 0:
        raise ParameterError(f"`index` must be an integer >= 0, got {index!r}")
    i = int(index)
    rng = np.random.default_rng([ARM_SEED, i])
    n = int(rng.integers(2, 8))
    later = rng.choice(np.array(["y", "z", "x"]), size=max(n - 2, 0), p=[0.5, 0.3, 0.2])
    axes = ("z", "y", *(str(a) for a in later))[:n]
    lengths = rng.uniform(0.15, 0.6, n)
    offsets = rng.uniform(0.03, 0.15, n) * (-1.0) ** np.arange(n)
    masses = lengths * rng.uniform(4.0, 12.0, n) * 0.8 ** np.arange(n)
    payload = float(rng.uniform(0.5, 2.0))
    stiffness = np.exp(rng.uniform(np.log(3e3), np.log(3e4), n))
    inertia = np.exp(rng.uniform(np.log(0.05), np.log(1.0), n))
    damping = rng.uniform(0.0, 1.0, n)
    half: Half = "tune" if i % 2 == 0 else "report"
    name = f"arm{i:02d}_{n}dof"
    return RandomArm(i, half, axes, lengths, offsets, masses, payload, stiffness, inertia,
                     damping, _urdf(name, axes, lengths, offsets, masses, payload))


def random_arms(count: int = 30, half: Half | None = None) -> list[RandomArm]:
    """Arms 0 … ``count`` − 1, or only those of one ``half``."""
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
        raise ParameterError(f"`count` must be an integer >= 0, got {count!r}")
    if half not in (None, "tune", "report"):
        raise ParameterError(f"`half` must be 'tune', 'report' or None, got {half!r}")
    arms = [random_arm(i) for i in range(int(count))]
    return [a for a in arms if half is None or a.half == half]
