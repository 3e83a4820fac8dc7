r"""A compiled hold interval of :func:`fjr_pin.simulate` for multi-joint plants (numba).

:func:`fjr_pin.simulate`'s sampled loop advances the plant through each hold interval
[t_k, t_{k+1}] with embedded Runge–Kutta trial steps (DOPRI5 or RK4) on the augmented
state buffers ``KY = [y, k_1 … k_S]`` (rows of ``[x, 1]``); every stage is a few numpy
calls and one ``pinocchio.aba``.  For a 7-joint arm those calls' fixed Python cost, not
the arithmetic, is most of an interval.  :func:`interval_reference` is the same loop — the
same stages, error norm, accept/reject rule, step-size controller
(:func:`fjr_pin.sim.integrators.step_factor`), landing on t_{k+1} (the landing rule
:data:`~fjr_pin.sim.integrators.LANDING`), divergence and underflow checks — for one
plant, with the Spong right-hand side

.. math::
    \ddot q = \mathrm{ABA}\big(q, \dot q, K(\theta - q) - D_l\dot q + w_l\big),\qquad
    \ddot\theta = J^{-1}\big(K(q - \theta) - D_m\dot\theta\big) + J^{-1}(u + w_m)

evaluated by a compiled articulated-body algorithm (:func:`aba_reference`, the passes of
:mod:`fjr_pin.robot.fastaba`, on the arrays it reads from the Pinocchio model); compiled,
a whole interval is one call.  The held input enters through the bias row of
:class:`~fjr_pin.sim.plant.Plant` (``LTa[4n] = [0, w_l, 0, J⁻¹(u + w_m)]``), which
:func:`fjr_pin.simulate` keeps up to date (it also keeps the FSAL first stage, corrected
for the input's jump).  The loop differs from the numpy one only by rounding (the tests
compare both paths' trajectories) and in checking ``max_wall_time`` once per interval
instead of every 64 trial steps.

:meth:`CompiledInterval.make` returns None — :func:`fjr_pin.simulate` keeps the numpy
loop with ``pinocchio.aba`` — when the plant has fewer than :data:`MIN_JOINTS` joints (a
one-joint loop is cheap either way, and a 1-DOF job should not import numba for it), when
the integrator is DOP853 or a disturbance is a function of time or the worst case (their
stages are not in the kernel), for a short run in a process without numba yet
(:data:`MIN_WORK`: a 1-DOF or 2-DOF job with small polynomials never imports it), when
numba is missing, and when the model is not supported by :mod:`fjr_pin.robot.fastaba`
(continuous, spherical, free-flyer or mimic joints…).
Compiled once per install (``cache=True``; about 6 s of CPU the first time, then a cached
load).  The ABA, the right-hand side and the interval are in this one module because
numba's on-disk cache of a function is invalidated by changes to its own file only.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.hinf.fastpoly import jit
from fjr_pin.robot.fastaba import (
    PLACED_IDENTITY,
    REVOLUTE,
    WORK_COLUMNS,
    Articulated,
    articulated,
)
from fjr_pin.sim.integrators import LANDING
from fjr_pin.sim.plant import Plant

IntArray = NDArray[np.int64]

__all__ = ["MIN_JOINTS", "MIN_WORK", "CompiledInterval", "FastABA", "aba_reference",
           "compiled_aba", "compiled_interval", "interval_packed", "interval_reference",
           "spong_rhs"]

#: the compiled interval is used from this many joints on
MIN_JOINTS = 2
#: ... and, if numba is not loaded once the first input is computed (a large controller's
#: compiled feedback loads it), from this many hold intervals on: numba's start (≈ 1 s of
#: CPU: import and LLVM set-up) is then repaid by the ≥ 50 µs saved per interval; with
#: numba loaded, loading the cached kernel costs ≈ 0.05 s
MIN_WORK = 20_000
#: end codes of :func:`interval_reference` (0: the plant reached t1)
MAX_STEPS, DIVERGED, UNDERFLOW, NONFINITE, BAD_INPUT = 1, 2, 3, 4, 5
#: largest |q̈ − pinocchio.aba|/(1 + |q̈|) FastABA.make accepts at its check states
_CHECK_TOL = 1e-10


def aba_reference(q: FloatArray, v: FloatArray, tau: FloatArray, parent: IntArray,
                  kind: IntArray, placement: FloatArray, axis: FloatArray,
                  inertia: FloatArray, armature: FloatArray, gravity: FloatArray,
                  W: FloatArray, IA: FloatArray, out: FloatArray, qo: int = 0, vo: int = 0,
                  to: int = 0, oo: int = 0) -> None:  # pragma: no cover - compiled
    """q̈ = ABA(q, q̇, τ) into ``out`` (n,): :mod:`fjr_pin.robot.fastaba`'s three passes.

    ``W`` (n, :data:`WORK_COLUMNS`) and ``IA`` (n, 36) (row-major 6×6) are work arrays;
    ``out`` may be ``tau`` itself (τ_i is read before q̈_i is written).  ``qo``, ``vo``,
    ``to``, ``oo``: offsets of q, q̇, τ, q̈ in their arrays (the right-hand side passes the
    state and ẋ themselves: a slice would cost reference-count updates).  Scalar code
    (compiled by numba; run as Python only by the tests' small cases): per body the pose, S,
    v, c and p^A are kept in locals and stored once, and the arrays are indexed directly
    (a row view costs two atomic reference-count updates in compiled code).
    """
    n = parent.shape[0]
    for i in range(n):
        par = parent[i]
        # pose of the joint's zero in the world: (Rp·R0, pp + Rp·p0)
        kd = kind[i]
        if par < 0:
            b0, b1, b2 = placement[i, 0], placement[i, 1], placement[i, 2]
            b3, b4, b5 = placement[i, 3], placement[i, 4], placement[i, 5]
            b6, b7, b8 = placement[i, 6], placement[i, 7], placement[i, 8]
            px, py, pz = placement[i, 9], placement[i, 10], placement[i, 11]
            vl0 = vl1 = vl2 = vw0 = vw1 = vw2 = 0.0
        else:
            r0, r1, r2 = W[par, 0], W[par, 1], W[par, 2]
            r3, r4, r5 = W[par, 3], W[par, 4], W[par, 5]
            r6, r7, r8 = W[par, 6], W[par, 7], W[par, 8]
            if kd & PLACED_IDENTITY:
                b0, b1, b2, b3, b4, b5, b6, b7, b8 = r0, r1, r2, r3, r4, r5, r6, r7, r8
            else:
                b0 = r0 * placement[i, 0] + r1 * placement[i, 3] + r2 * placement[i, 6]
                b1 = r0 * placement[i, 1] + r1 * placement[i, 4] + r2 * placement[i, 7]
                b2 = r0 * placement[i, 2] + r1 * placement[i, 5] + r2 * placement[i, 8]
                b3 = r3 * placement[i, 0] + r4 * placement[i, 3] + r5 * placement[i, 6]
                b4 = r3 * placement[i, 1] + r4 * placement[i, 4] + r5 * placement[i, 7]
                b5 = r3 * placement[i, 2] + r4 * placement[i, 5] + r5 * placement[i, 8]
                b6 = r6 * placement[i, 0] + r7 * placement[i, 3] + r8 * placement[i, 6]
                b7 = r6 * placement[i, 1] + r7 * placement[i, 4] + r8 * placement[i, 7]
                b8 = r6 * placement[i, 2] + r7 * placement[i, 5] + r8 * placement[i, 8]
            px = W[par, 9] + r0 * placement[i, 9] + r1 * placement[i, 10] + r2 * placement[i, 11]
            py = W[par, 10] + r3 * placement[i, 9] + r4 * placement[i, 10] + r5 * placement[i, 11]
            pz = W[par, 11] + r6 * placement[i, 9] + r7 * placement[i, 10] + r8 * placement[i, 11]
            vl0, vl1, vl2 = W[par, 18], W[par, 19], W[par, 20]
            vw0, vw1, vw2 = W[par, 21], W[par, 22], W[par, 23]
        # world axis a = Rb·e (X_J leaves the axis unchanged): a column of Rb if aligned
        along = (kd >> 1) & 3
        e0, e1, e2 = axis[i, 0], axis[i, 1], axis[i, 2]
        if along == 1:
            a0, a1, a2 = b0, b3, b6
        elif along == 2:
            a0, a1, a2 = b1, b4, b7
        elif along == 3:
            a0, a1, a2 = b2, b5, b8
        else:
            a0 = b0 * e0 + b1 * e1 + b2 * e2
            a1 = b3 * e0 + b4 * e1 + b5 * e2
            a2 = b6 * e0 + b7 * e1 + b8 * e2
        qi = q[qo + i]
        if kd & 1 == REVOLUTE:
            cq, sq = math.cos(qi), math.sin(qi)
            if along == 1:  # R = Rb·R_x(q): columns (b_x, c b_y + s b_z, −s b_y + c b_z)
                R0, R3, R6 = b0, b3, b6
                R1, R4, R7 = cq * b1 + sq * b2, cq * b4 + sq * b5, cq * b7 + sq * b8
                R2, R5, R8 = cq * b2 - sq * b1, cq * b5 - sq * b4, cq * b8 - sq * b7
            elif along == 2:  # R_y(q): (c b_x − s b_z, b_y, s b_x + c b_z)
                R1, R4, R7 = b1, b4, b7
                R2, R5, R8 = cq * b2 + sq * b0, cq * b5 + sq * b3, cq * b8 + sq * b6
                R0, R3, R6 = cq * b0 - sq * b2, cq * b3 - sq * b5, cq * b6 - sq * b8
            elif along == 3:  # R_z(q): (c b_x + s b_y, −s b_x + c b_y, b_z)
                R2, R5, R8 = b2, b5, b8
                R0, R3, R6 = cq * b0 + sq * b1, cq * b3 + sq * b4, cq * b6 + sq * b7
                R1, R4, R7 = cq * b1 - sq * b0, cq * b4 - sq * b3, cq * b7 - sq * b6
            else:
                # R = Rb·(cos q·1 + sin q·[e]× + (1 − cos q)·e eᵀ) (Rodrigues)
                vq = 1.0 - cq
                j0 = cq + vq * e0 * e0
                j1 = vq * e0 * e1 - sq * e2
                j2 = vq * e0 * e2 + sq * e1
                j3 = vq * e0 * e1 + sq * e2
                j4 = cq + vq * e1 * e1
                j5 = vq * e1 * e2 - sq * e0
                j6 = vq * e0 * e2 - sq * e1
                j7 = vq * e1 * e2 + sq * e0
                j8 = cq + vq * e2 * e2
                R0 = b0 * j0 + b1 * j3 + b2 * j6
                R1 = b0 * j1 + b1 * j4 + b2 * j7
                R2 = b0 * j2 + b1 * j5 + b2 * j8
                R3 = b3 * j0 + b4 * j3 + b5 * j6
                R4 = b3 * j1 + b4 * j4 + b5 * j7
                R5 = b3 * j2 + b4 * j5 + b5 * j8
                R6 = b6 * j0 + b7 * j3 + b8 * j6
                R7 = b6 * j1 + b7 * j4 + b8 * j7
                R8 = b6 * j2 + b7 * j5 + b8 * j8
            s0, s1, s2 = py * a2 - pz * a1, pz * a0 - px * a2, px * a1 - py * a0
            s3, s4, s5 = a0, a1, a2
        else:
            R0, R1, R2, R3, R4, R5, R6, R7, R8 = b0, b1, b2, b3, b4, b5, b6, b7, b8
            px, py, pz = px + qi * a0, py + qi * a1, pz + qi * a2
            s0, s1, s2 = a0, a1, a2
            s3 = s4 = s5 = 0.0
        # v_i = v_λ + S q̇, c_i = v_i × (S q̇)
        qd = v[vo + i]
        l0, l1, l2, m0, m1, m2 = s0 * qd, s1 * qd, s2 * qd, s3 * qd, s4 * qd, s5 * qd
        vl0, vl1, vl2 = vl0 + l0, vl1 + l1, vl2 + l2
        vw0, vw1, vw2 = vw0 + m0, vw1 + m1, vw2 + m2
        W[i, 0], W[i, 1], W[i, 2], W[i, 3], W[i, 4], W[i, 5] = R0, R1, R2, R3, R4, R5
        W[i, 6], W[i, 7], W[i, 8] = R6, R7, R8
        W[i, 9], W[i, 10], W[i, 11] = px, py, pz
        W[i, 12], W[i, 13], W[i, 14], W[i, 15], W[i, 16], W[i, 17] = s0, s1, s2, s3, s4, s5
        W[i, 18], W[i, 19], W[i, 20], W[i, 21], W[i, 22], W[i, 23] = vl0, vl1, vl2, vw0, vw1, vw2
        W[i, 24] = vw1 * l2 - vw2 * l1 + vl1 * m2 - vl2 * m1
        W[i, 25] = vw2 * l0 - vw0 * l2 + vl2 * m0 - vl0 * m2
        W[i, 26] = vw0 * l1 - vw1 * l0 + vl0 * m1 - vl1 * m0
        W[i, 27] = vw1 * m2 - vw2 * m1
        W[i, 28] = vw2 * m0 - vw0 * m2
        W[i, 29] = vw0 * m1 - vw1 * m0
        # the body: mass, centre of mass c and I_w = R I_c Rᵀ in world axes
        m = inertia[i, 0]
        cx = px + R0 * inertia[i, 1] + R1 * inertia[i, 2] + R2 * inertia[i, 3]
        cy = py + R3 * inertia[i, 1] + R4 * inertia[i, 2] + R5 * inertia[i, 3]
        cz = pz + R6 * inertia[i, 1] + R7 * inertia[i, 2] + R8 * inertia[i, 3]
        # T = I_c Rᵀ (column c of T is I_c · row c of R)
        t0 = inertia[i, 4] * R0 + inertia[i, 5] * R1 + inertia[i, 6] * R2
        t3 = inertia[i, 7] * R0 + inertia[i, 8] * R1 + inertia[i, 9] * R2
        t6 = inertia[i, 10] * R0 + inertia[i, 11] * R1 + inertia[i, 12] * R2
        t1 = inertia[i, 4] * R3 + inertia[i, 5] * R4 + inertia[i, 6] * R5
        t4 = inertia[i, 7] * R3 + inertia[i, 8] * R4 + inertia[i, 9] * R5
        t7 = inertia[i, 10] * R3 + inertia[i, 11] * R4 + inertia[i, 12] * R5
        t2 = inertia[i, 4] * R6 + inertia[i, 5] * R7 + inertia[i, 6] * R8
        t5 = inertia[i, 7] * R6 + inertia[i, 8] * R7 + inertia[i, 9] * R8
        t8 = inertia[i, 10] * R6 + inertia[i, 11] * R7 + inertia[i, 12] * R8
        i00 = R0 * t0 + R1 * t3 + R2 * t6
        i01 = R0 * t1 + R1 * t4 + R2 * t7
        i02 = R0 * t2 + R1 * t5 + R2 * t8
        i11 = R3 * t1 + R4 * t4 + R5 * t7
        i12 = R3 * t2 + R4 * t5 + R5 * t8
        i22 = R6 * t2 + R7 * t5 + R8 * t8
        # h = I v: h_l = m(v_l + ω × c), h_a = c × h_l + I_w ω; p^A = v ×* h
        hl0 = m * (vl0 + vw1 * cz - vw2 * cy)
        hl1 = m * (vl1 + vw2 * cx - vw0 * cz)
        hl2 = m * (vl2 + vw0 * cy - vw1 * cx)
        ha0 = cy * hl2 - cz * hl1 + i00 * vw0 + i01 * vw1 + i02 * vw2
        ha1 = cz * hl0 - cx * hl2 + i01 * vw0 + i11 * vw1 + i12 * vw2
        ha2 = cx * hl1 - cy * hl0 + i02 * vw0 + i12 * vw1 + i22 * vw2
        W[i, 30] = vw1 * hl2 - vw2 * hl1
        W[i, 31] = vw2 * hl0 - vw0 * hl2
        W[i, 32] = vw0 * hl1 - vw1 * hl0
        W[i, 33] = vw1 * ha2 - vw2 * ha1 + vl1 * hl2 - vl2 * hl1
        W[i, 34] = vw2 * ha0 - vw0 * ha2 + vl2 * hl0 - vl0 * hl2
        W[i, 35] = vw0 * ha1 - vw1 * ha0 + vl0 * hl1 - vl1 * hl0
        # I^A = [[m1, −m[c]×], [m[c]×, I_w + m(|c|²1 − c cᵀ)]]
        mcx, mcy, mcz = m * cx, m * cy, m * cz
        IA[i, 0], IA[i, 1], IA[i, 2], IA[i, 3], IA[i, 4], IA[i, 5] = m, 0.0, 0.0, 0.0, mcz, -mcy
        IA[i, 6], IA[i, 7], IA[i, 8], IA[i, 9], IA[i, 10], IA[i, 11] = 0.0, m, 0.0, -mcz, 0.0, mcx
        IA[i, 12], IA[i, 13], IA[i, 14] = 0.0, 0.0, m
        IA[i, 15], IA[i, 16], IA[i, 17] = mcy, -mcx, 0.0
        y01, y02, y12 = i01 - mcx * cy, i02 - mcx * cz, i12 - mcy * cz
        IA[i, 18], IA[i, 19], IA[i, 20] = 0.0, -mcz, mcy
        IA[i, 21], IA[i, 22], IA[i, 23] = i00 + mcy * cy + mcz * cz, y01, y02
        IA[i, 24], IA[i, 25], IA[i, 26] = mcz, 0.0, -mcx
        IA[i, 27], IA[i, 28], IA[i, 29] = y01, i11 + mcx * cx + mcz * cz, y12
        IA[i, 30], IA[i, 31], IA[i, 32] = -mcy, mcx, 0.0
        IA[i, 33], IA[i, 34], IA[i, 35] = y02, y12, i22 + mcx * cx + mcy * cy
    for i in range(n - 1, -1, -1):
        s0, s1, s2, s3, s4, s5 = W[i, 12], W[i, 13], W[i, 14], W[i, 15], W[i, 16], W[i, 17]
        D = armature[i]
        for r in range(6):
            k = 6 * r
            Ur = (IA[i, k] * s0 + IA[i, k + 1] * s1 + IA[i, k + 2] * s2 + IA[i, k + 3] * s3
                  + IA[i, k + 4] * s4 + IA[i, k + 5] * s5)
            W[i, 36 + r] = Ur
            D += W[i, 12 + r] * Ur
        u = tau[to + i] - (s0 * W[i, 30] + s1 * W[i, 31] + s2 * W[i, 32] + s3 * W[i, 33]
                           + s4 * W[i, 34] + s5 * W[i, 35])
        W[i, 42], W[i, 43] = D, u
        par = parent[i]
        if par < 0:
            continue
        # I^a = I^A − U Uᵀ/D goes to the parent, and p^a = p^A + I^a c + U u/D
        #     = p^A + I^A c + U (u − Uᵀc)/D
        c0, c1, c2, c3, c4, c5 = W[i, 24], W[i, 25], W[i, 26], W[i, 27], W[i, 28], W[i, 29]
        U0, U1, U2, U3, U4, U5 = W[i, 36], W[i, 37], W[i, 38], W[i, 39], W[i, 40], W[i, 41]
        iD = 1.0 / D
        g = (u - (U0 * c0 + U1 * c1 + U2 * c2 + U3 * c3 + U4 * c4 + U5 * c5)) * iD
        for r in range(6):
            Ur = W[i, 36 + r]
            Uq = Ur * iD
            k = 6 * r
            y0, y1, y2 = IA[i, k], IA[i, k + 1], IA[i, k + 2]
            y3, y4, y5 = IA[i, k + 3], IA[i, k + 4], IA[i, k + 5]
            IA[par, k] += y0 - Uq * U0
            IA[par, k + 1] += y1 - Uq * U1
            IA[par, k + 2] += y2 - Uq * U2
            IA[par, k + 3] += y3 - Uq * U3
            IA[par, k + 4] += y4 - Uq * U4
            IA[par, k + 5] += y5 - Uq * U5
            W[par, 30 + r] += (W[i, 30 + r] + y0 * c0 + y1 * c1 + y2 * c2 + y3 * c3 + y4 * c4
                           + y5 * c5 + Ur * g)
    for i in range(n):
        par = parent[i]
        if par < 0:
            x0, x1, x2, x3, x4, x5 = -gravity[0], -gravity[1], -gravity[2], 0.0, 0.0, 0.0
        else:
            x0, x1, x2 = W[par, 44], W[par, 45], W[par, 46]
            x3, x4, x5 = W[par, 47], W[par, 48], W[par, 49]
        x0, x1, x2 = x0 + W[i, 24], x1 + W[i, 25], x2 + W[i, 26]
        x3, x4, x5 = x3 + W[i, 27], x4 + W[i, 28], x5 + W[i, 29]
        qdd = (W[i, 43] - (W[i, 36] * x0 + W[i, 37] * x1 + W[i, 38] * x2 + W[i, 39] * x3
                           + W[i, 40] * x4 + W[i, 41] * x5)) / W[i, 42]
        out[oo + i] = qdd
        W[i, 44], W[i, 45], W[i, 46] = x0 + W[i, 12] * qdd, x1 + W[i, 13] * qdd, x2 + W[i, 14] * qdd
        W[i, 47], W[i, 48], W[i, 49] = x3 + W[i, 15] * qdd, x4 + W[i, 16] * qdd, x5 + W[i, 17] * qdd


def spong_rhs(y: FloatArray, bias: FloatArray, P: FloatArray, arts: tuple[Any, ...],
              W: FloatArray, IA: FloatArray, out: FloatArray) -> None:  # pragma: no cover
    """ẋ at ``y`` (≥ 4n) into ``out[:4n]`` (module docstring); ``P`` (4, n) = K, J⁻¹, D_l, D_m.

    ``bias`` (4n,) is the held ``[0, w_l, 0, J⁻¹(u + w_m)]``; ``arts`` the model's arrays
    (:meth:`fjr_pin.robot.fastaba.Articulated.arrays`), ``W``, ``IA`` the ABA's work arrays.
    """
    n = P.shape[1]
    n2, n3 = 2 * n, 3 * n
    for i in range(n):  # τ into out[n:2n] first, then q̈ over it (τ_i is read first)
        q, v, th, thd = y[i], y[n + i], y[n2 + i], y[n3 + i]
        spring = P[0, i] * (th - q)
        out[i] = v
        out[n + i] = spring - P[2, i] * v + bias[n + i]
        out[n2 + i] = thd
        out[n3 + i] = P[1, i] * (-spring - P[3, i] * thd) + bias[n3 + i]
    _aba_impl(y, y, out, arts[0], arts[1], arts[2], arts[3], arts[4], arts[5], arts[6], W, IA,
              out, 0, n, n, n)


def interval_reference(KY: FloatArray, bias: FloatArray, t0: float, t1: float,
                       st: FloatArray, C: FloatArray, rt: FloatArray, at: FloatArray,
                       ctl: FloatArray, P: FloatArray, arts: tuple[Any, ...], W: FloatArray,
                       IA: FloatArray, Z: FloatArray) -> int:  # pragma: no cover - compiled
    """Integrate ``KY[0, :4n]`` from t0 to t1 in place; 0, or the code of the failure.

    ``KY`` (S+1, ≥ 4n): row 0 the state, row 1 f(state) on entry (both updated), rows
    2…S the stages.  ``C`` (S, S+1) is :meth:`~fjr_pin.sim.integrators.Tableau.
    coefficient_table`; ``rt``, ``at`` (4n,) the tolerances; ``ctl`` = (hmax, hmin, thr,
    cap, expo, SAFETY, FAC_MIN, FAC_MAX); ``st`` = (hs, n_steps, n_rej, trials, t_end, aux0,
    aux1) is read and updated (``t_end``, ``aux`` on a failure: the time, and max |y| for
    DIVERGED or (hs, e) for UNDERFLOW / NONFINITE); ``Z`` (3, ≥ 4n) holds a stage's state,
    the solution and the error estimate.  Codes: MAX_STEPS, DIVERGED, UNDERFLOW,
    NONFINITE (a non-finite norm drove the step below hmin), BAD_INPUT (the first trial
    step is non-finite and so is the held bias).
    """
    n4 = rt.shape[0]
    S = KY.shape[0] - 1
    hmax, hmin, thr, cap, expo = ctl[0], ctl[1], ctl[2], ctl[3], ctl[4]
    safety, fac_min, fac_max = ctl[5], ctl[6], ctl[7]
    hs = st[0]
    y = KY[0]
    ytmp, ynew, err = Z[0], Z[1], Z[2]
    t = t0
    rejected = False
    code = 0
    while True:
        if st[3] >= cap:
            code, st[4] = MAX_STEPS, t
            break
        last = t + LANDING * hs >= t1
        hh = t1 - t if last else hs
        # y + Σ_j (hh a_ij) k_j, one row k_j at a time (contiguous rows: vectorised)
        for i in range(S - 2):
            for c in range(n4):
                ytmp[c] = y[c]
            for j in range(i + 1):
                cj = hh * C[i, 1 + j]
                for c in range(n4):
                    ytmp[c] += cj * KY[1 + j, c]
            _rhs_impl(ytmp, bias, P, arts, W, IA, KY[i + 2])
        for c in range(n4):
            ynew[c] = y[c]
            err[c] = 0.0
        for j in range(S - 1):
            cj = hh * C[S - 2, 1 + j]
            for c in range(n4):
                ynew[c] += cj * KY[1 + j, c]
        _rhs_impl(ynew, bias, P, arts, W, IA, KY[S])
        for j in range(S):
            cj = hh * C[S - 1, 1 + j]
            for c in range(n4):
                err[c] += cj * KY[1 + j, c]
        s2 = 0.0
        amax = 0.0
        bad = False
        for c in range(n4):
            a_new = abs(ynew[c])
            z = err[c] / (max(abs(y[c]), a_new) * rt[c] + at[c])
            s2 += z * z
            if a_new != a_new:
                bad = True
            elif a_new > amax:
                amax = a_new
        en = math.sqrt(s2 / n4)
        st[3] += 1.0
        if en <= 1.0:
            fac = fac_max if en == 0.0 else min(fac_max, max(fac_min, safety * en**expo))
            if rejected:
                fac = min(fac, 1.0)
            h_next = min(hh * fac, hmax)
            st[1] += 1.0
            for c in range(n4):
                y[c] = ynew[c]
                KY[1, c] = KY[S, c]
            if bad or not amax <= thr:
                code, st[4], st[5] = DIVERGED, (t1 if last else t + hh), (
                    math.nan if bad else amax)
                break
            if last:
                hs = min(max(hs, h_next), hmax) if hh < hs else h_next
                break
            t += hh
            hs = h_next
            rejected = False
        else:
            ok = math.isfinite(en)
            if not ok and t == t0:
                finite = True
                for c in range(n4):
                    if not math.isfinite(bias[c]):
                        finite = False
                if not finite:
                    code, st[4] = BAD_INPUT, t0
                    break
            st[2] += 1.0
            rejected = True
            hs = hh * (max(fac_min, safety * en**expo) if ok else fac_min)
            if hs < hmin:
                code = UNDERFLOW if ok else NONFINITE
                st[4], st[5], st[6] = t, hs, en
                break
    st[0] = hs
    return code


#: segments of the packed float array of :func:`interval_packed`, in order
_SEGMENTS = ("st", "C", "rt", "at", "ctl", "P", "placement", "axis", "inertia", "armature",
             "gravity", "W", "IA", "Z")
#: the packed int array: n, S, row length of KY, the segments' offsets (and the end),
#: parents, kinds
_I_OFFSETS = 3


def interval_packed(KY: FloatArray, bias: FloatArray, u: FloatArray, t0: float, t1: float,
                    F: FloatArray, I: IntArray) -> int:  # pragma: no cover - compiled
    """Hold ``u`` (n,) from t0 to t1: :func:`interval_reference` on packed arguments.

    ``F`` holds :data:`_SEGMENTS` back to back and ``I`` their layout
    (:meth:`CompiledInterval.pack`): seven arguments instead of twenty, since each array a
    compiled function receives from Python costs ≈ 0.2 µs to unpack.  First the FSAL stage
    ``KY[1]`` and the bias row are moved to the new input: θ̈ changes by J⁻¹(u − u_prev)
    (u enters θ̈ only, linearly).
    """
    n, S, m = I[0], I[1], I[2]
    o = I[_I_OFFSETS:]
    st = F[o[0]:o[1]]
    C = F[o[1]:o[2]].reshape((S, S + 1))
    rt, at, ctl = F[o[2]:o[3]], F[o[3]:o[4]], F[o[4]:o[5]]
    P = F[o[5]:o[6]].reshape((4, n))
    pl = F[o[6]:o[7]].reshape((n, 12))
    ax = F[o[7]:o[8]].reshape((n, 3))
    inn = F[o[8]:o[9]].reshape((n, 13))
    arm, grav = F[o[9]:o[10]], F[o[10]:o[11]]
    W = F[o[11]:o[12]].reshape((n, WORK_COLUMNS))
    IA = F[o[12]:o[13]].reshape((n, 36))
    Z = F[o[13]:o[14]].reshape((3, m))
    k0 = _I_OFFSETS + len(_SEGMENTS) + 1
    arts = (I[k0:k0 + n], I[k0 + n:k0 + 2 * n], pl, ax, inn, arm, grav)
    n3 = 3 * n
    for i in range(n):
        b = P[1, i] * u[i]
        KY[1, n3 + i] += b - bias[n3 + i]
        bias[n3 + i] = b
    code: int = _interval_impl(KY, bias, t0, t1, st, C, rt, at, ctl, P, arts, W, IA, Z)
    return code


#: what the functions above call: the Python versions, or (once compiled) the compiled ones
_aba_impl: Any = aba_reference
_rhs_impl: Any = spong_rhs
_interval_impl: Any = interval_reference


def compiled_aba() -> Callable[..., None] | None:
    """:func:`aba_reference` compiled (fast math: reassociation; numpy error model), or None."""
    return jit(aba_reference, fastmath=True, error_model="numpy")


def compiled_interval() -> Callable[..., int] | None:
    """:func:`interval_packed` compiled (once; cached on disk), or None without numba.

    The compiled ABA, :func:`spong_rhs` and :func:`interval_reference` are compiled first
    and bound to ``_aba_impl``, ``_rhs_impl``, ``_interval_impl``, so the compiled caller
    calls them compiled (numpy's error model; the right-hand side and the step control in
    strict IEEE order as :mod:`fjr_pin.sim.kernels`, the ABA with
    :data:`~fjr_pin.hinf.fastpoly.FASTMATH`: sums may be reassociated, at rounding level).
    """
    global _aba_impl, _rhs_impl, _interval_impl
    aba = compiled_aba()
    if aba is None:  # pragma: no cover - numba is a dependency
        return None
    _aba_impl = aba
    _rhs_impl = jit(spong_rhs, fastmath=False, error_model="numpy")
    _interval_impl = jit(interval_reference, fastmath=False, error_model="numpy")
    return jit(interval_packed, fastmath=False, error_model="numpy")


class CompiledInterval:
    """The compiled interval of one :func:`fjr_pin.simulate` run (see the module docstring).

    ``__call__(u, t0, t1)`` holds ``u`` and integrates ``KY[0]`` (the loop's state buffer)
    to t1 and returns the end code; :meth:`failure` turns a code into simulate's (status,
    time, message keywords); :meth:`counts` gives (steps, rejected, trials) so far.
    """

    _STATUS = {MAX_STEPS: "max_steps", DIVERGED: "diverged", UNDERFLOW: "step_underflow",
               NONFINITE: "diverged_nonfinite", BAD_INPUT: "controller_error"}

    def __init__(self, fn: Callable[..., int], fast: FastABA, plant: Plant,
                 KY: FloatArray, bias: FloatArray, coef: FloatArray,
                 control: tuple[float, float, float, int, float], rtol: Any, atol: Any,
                 hs: float) -> None:
        from fjr_pin.sim.integrators import FAC_MAX, FAC_MIN, SAFETY

        n = plant.n
        nx = 4 * n
        arts = fast.arts
        parts = {
            "st": np.array([hs, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), "C": coef,
            "rt": np.broadcast_to(rtol, (nx,)), "at": np.broadcast_to(atol, (nx,)),
            "ctl": np.array([*control, SAFETY, FAC_MIN, FAC_MAX], dtype=float),
            "P": np.array([np.broadcast_to(a, (n,)) for a in (plant.K, plant.Jinv, plant.Dl,
                                                              plant.Dm)], dtype=float),
            "placement": arts.placement, "axis": arts.axis, "inertia": arts.inertia,
            "armature": arts.armature, "gravity": arts.gravity,
            "W": np.zeros((n, WORK_COLUMNS)), "IA": np.zeros((n, 36)),
            "Z": np.zeros((3, KY.shape[1])),
        }
        self.F, self.I, views = self.pack([parts[k] for k in _SEGMENTS], n, coef.shape[0],
                                          KY.shape[1], arts)
        self.st, self.thr = views[0], float(control[2])
        self.cap, self.rtol = int(control[3]), rtol
        self.fn, self.KY, self.bias = fn, KY, bias

    @staticmethod
    def pack(parts: list[Any], n: int, S: int, m: int, arts: Articulated
             ) -> tuple[FloatArray, IntArray, list[FloatArray]]:
        """``F`` (the parts back to back), ``I`` (n, S, m, offsets, parents, kinds), views."""
        sizes = [int(np.size(p)) for p in parts]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        F = np.zeros(int(offsets[-1]))
        for p, a, b in zip(parts, offsets[:-1], offsets[1:], strict=True):
            F[a:b] = np.ravel(p)
        I = np.concatenate([[n, S, m], offsets, arts.parent, arts.kind]).astype(np.int64)
        return F, I, [F[a:b] for a, b in zip(offsets[:-1], offsets[1:], strict=True)]

    @staticmethod
    def applies(n_joints: int, inline: bool, plain: bool, work: int) -> bool:
        """Whether a run meets the compiled interval's run-level conditions.

        At least :data:`MIN_JOINTS` joints, a pair with one error estimate (``inline``), no
        disturbance function and no worst case (``plain``), and numba loaded already or at
        least :data:`MIN_WORK` hold intervals of ``work``; the model's conditions are
        :meth:`FastABA.make`'s.
        """
        return (n_joints >= MIN_JOINTS and inline and plain
                and ("numba" in sys.modules or work >= MIN_WORK))

    @classmethod
    def make(cls, plant: Plant, KY: FloatArray, bias: FloatArray,
             coef: FloatArray, inline: bool, plain: bool, n_int: int,
             control: tuple[float, float, float, int, float], rtol: Any, atol: Any,
             hs: float) -> CompiledInterval | None:
        """The kernel for this run, or None (module docstring: when the numpy loop stays).

        ``inline``: the pair has one error estimate (DOPRI5, RK4); ``plain``: no
        disturbance function and no worst case; ``n_int`` hold intervals (see
        :data:`MIN_WORK`; :func:`fjr_pin.simulate` asks after the first input);
        ``control`` = (hmax, hmin, thr, cap, expo).
        """
        if not cls.applies(plant.n, inline, plain, n_int):
            return None
        fast = FastABA.make(plant.model)
        fn = None if fast is None else compiled_interval()
        if fast is None or fn is None:
            return None
        return cls(fn, fast, plant, KY, bias, coef, control, rtol, atol, hs)

    def __call__(self, u: FloatArray, t0: float, t1: float) -> int:
        """Hold ``u`` (n,) and integrate the state from t0 to t1; 0 or the end code."""
        return int(self.fn(self.KY, self.bias, u, t0, t1, self.F, self.I))

    def counts(self) -> tuple[int, int, int]:
        """(accepted steps, rejected steps, trial steps) of the run so far."""
        st = self.st
        return int(st[1]), int(st[2]), int(st[3])

    def failure(self, code: int) -> tuple[str, float, dict[str, Any]]:
        """(status, time, :func:`~fjr_pin.sim.options.failure_message` keywords) of a code."""
        st = self.st
        kw: dict[str, Any] = (
            {"cap": self.cap, "rtol": self.rtol} if code == MAX_STEPS else
            {"amax": float(st[5]), "thr": self.thr} if code == DIVERGED else
            {"hs": float(st[5]), "en": float(st[6])} if code in (UNDERFLOW, NONFINITE) else
            {})
        return self._STATUS[code], float(st[4]), kw


class FastABA:
    """q̈ = ABA(q, q̇, τ) of one Pinocchio model by the compiled kernel, with its work arrays.

    Built by :meth:`make`, which returns None when the model is unsupported
    (:func:`unsupported_reason`), numba is missing, or the kernel disagrees with
    ``pinocchio.aba`` at 16 seeded random states (beyond 1e-10 relative): the callers then
    keep ``pinocchio.aba``.
    """

    def __init__(self, arts: Articulated, fn: Callable[..., None]) -> None:
        self.arts = arts
        self.fn = fn
        self.work = np.zeros((arts.n, WORK_COLUMNS))
        self.inertia_work = np.zeros((arts.n, 36))
        self.args = arts.arrays()

    @classmethod
    def make(cls, model: pin.Model) -> FastABA | None:
        """The compiled ABA of ``model``, checked against ``pinocchio.aba``, or None."""
        arts = articulated(model)
        fn = None if arts is None else compiled_aba()
        if arts is None or fn is None:
            return None
        fast = cls(arts, fn)
        data = model.createData()
        rng = np.random.default_rng(0)
        for _ in range(16):
            q, v, tau = rng.uniform(-1.0, 1.0, (3, arts.n)) * np.array([[3.0], [5.0], [20.0]])
            ref = pin.aba(model, data, q, v, tau)
            if not np.all(np.abs(fast(q, v, tau) - ref) <= _CHECK_TOL * (1.0 + np.abs(ref))):
                return None
        return fast

    def __call__(self, q: FloatArray, v: FloatArray, tau: FloatArray) -> FloatArray:
        """q̈ (n,) [rad/s² or m/s²] at ``q``, ``v``, ``tau`` (n,) (float64, contiguous)."""
        out = np.empty(self.arts.n)
        self.fn(q, v, tau, *self.args, self.work, self.inertia_work, out)
        return out
