"""Planar N-link test chains, written as URDF text.

The chain hangs in the vertical x-z plane: every joint is revolute about the
horizontal y axis, gravity is along −z, and q = 0 is the whole chain hanging
straight down (the convention of ``urdf/spong_1dof.urdf`` and
``urdf/yang_fu_2dof.urdf``).  Link i carries a mass at ``com_fraction·link_length``
below its joint with a small positive rotational inertia, so M(q) stays well
conditioned for any N.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from fjr_pin._io import write_user_file
from fjr_pin._memory import check_model_size
from fjr_pin._validation import per_joint
from fjr_pin.exceptions import ParameterError

__all__ = ["planar_chain_urdf", "write_planar_chain"]


def _links(
    value: float | Sequence[float], name: str, n: int, unit: str, positive: bool
) -> list[float]:
    names = [f"link{i + 1}" for i in range(n)]
    arr = per_joint(value, name, n, joint_names=names, positive=positive, unit=unit)
    return [float(v) for v in arr]


def planar_chain_urdf(
    n_links: int,
    *,
    link_length: float | Sequence[float] = 1.0,
    link_mass: float | Sequence[float] = 1.0,
    link_inertia: float | Sequence[float] | None = None,
    com_fraction: float = 1.0,
    name: str | None = None,
) -> str:
    """Return the URDF text of a planar N-link revolute chain in a vertical plane.

    Parameters
    ----------
    n_links : int
        Number of links and (revolute, bounded) joints, N ≥ 1.
    link_length : float or (N,) array
        l_i [m]: distance from joint i to joint i+1.
    link_mass : float or (N,) array
        m_i [kg], > 0.
    link_inertia : float or (N,) array, optional
        Rotational inertia of link i about its centre of mass [kg·m²], > 0.
        Default 0.01·m_i·l_i² ("point-ish" masses).
    com_fraction : float
        Centre of mass at ``com_fraction·l_i`` from joint i along the link, in (0, 1].
    name : str, optional
        Robot name, default ``"planar_<N>"``.

    Joints are named ``joint1 … jointN``; q = 0 hangs straight down.
    """
    if not isinstance(n_links, int | np.integer) or isinstance(n_links, bool) or n_links < 1:
        raise ParameterError(f"`n_links` must be an integer >= 1, but is {n_links!r}.")
    n = int(n_links)
    check_model_size(n, name or f"planar_{n}")  # before building n links of text
    lengths = _links(link_length, "link_length", n, "m", True)
    masses = _links(link_mass, "link_mass", n, "kg", True)
    if link_inertia is None:
        inertias = [0.01 * m * length**2 for m, length in zip(masses, lengths, strict=True)]
    else:
        inertias = _links(link_inertia, "link_inertia", n, "kg·m²", True)
    if not (0.0 < float(com_fraction) <= 1.0):
        raise ParameterError(
            f"`com_fraction` must be in (0, 1] (fraction of the link length), "
            f"but is {com_fraction}."
        )
    robot = name or f"planar_{n}"
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- planar {n}-link chain, vertical x-z plane, joints about y, q = 0 hangs down -->",
        f'<robot name="{robot}">',
        '  <link name="base"/>',
    ]
    for i in range(n):
        li, mi, ii = lengths[i], masses[i], inertias[i]
        c = float(com_fraction) * li
        lines += [
            f'  <link name="link{i + 1}">',
            "    <inertial>",
            f'      <origin xyz="0 0 {-c!r}" rpy="0 0 0"/>',
            f'      <mass value="{mi!r}"/>',
            f'      <inertia ixx="{ii!r}" ixy="0" ixz="0" iyy="{ii!r}" iyz="0" izz="{ii!r}"/>',
            "    </inertial>",
            "    <visual>",
            f'      <origin xyz="0 0 {-li / 2!r}" rpy="0 0 0"/>',
            f'      <geometry><cylinder radius="0.02" length="{li!r}"/></geometry>',
            "    </visual>",
            "  </link>",
        ]
    for i in range(n):
        parent = "base" if i == 0 else f"link{i}"
        z = 0.0 if i == 0 else -lengths[i - 1]
        lines += [
            f'  <joint name="joint{i + 1}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="link{i + 1}"/>',
            f'    <origin xyz="0 0 {z!r}" rpy="0 0 0"/>',
            '    <axis xyz="0 1 0"/>',
            '    <limit lower="-1e6" upper="1e6" effort="1e6" velocity="1e6"/>',
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_planar_chain(path: str | os.PathLike[str], n_links: int, *,
                       overwrite: bool = False, **kwargs: object) -> str:
    """Write :func:`planar_chain_urdf` to ``path`` (atomically) and return the path as a string.

    Keyword arguments are those of :func:`planar_chain_urdf`.  The file ends with
    fjr_pin's signature (an XML comment); an existing file at ``path`` is replaced only
    if fjr_pin wrote it and it is unchanged since, or with ``overwrite=True`` (else
    :class:`~fjr_pin.exceptions.ParameterError`).
    """
    text = planar_chain_urdf(n_links, **kwargs)  # type: ignore[arg-type]
    write_user_file(path, text, overwrite=overwrite, name="path", sign="xml")
    return os.fspath(path)
