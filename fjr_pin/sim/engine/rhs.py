r"""The plant's right-hand side for the compiled interval: the Spong model of one row.

.. math::
    \ddot q = \mathrm{ABA}\big(q, \dot q, K(\theta - q) - D_l\dot q + w_l\big),\qquad
    \ddot\theta = J^{-1}\big(K(q - \theta) - D_m\dot\theta\big) + J^{-1}(u + w_m)

with ``bias = [0, w_l, 0, J⁻¹(u + w_m)]`` the held input.  q̈ comes from

* the **one-joint closed form** :math:`\ddot q = M_0^{-1}(\tau - a - b\cos q - c\sin q)`
  (:func:`fjr_pin.robot.stacked.one_joint_terms`), or
* the **articulated-body algorithm** :func:`aba` (Featherstone's ABA in world axes, the
  passes described in :mod:`fjr_pin.robot.fastaba`, on the arrays it reads from the
  Pinocchio model; about 400 multiply-adds per joint, checked against ``pinocchio.aba``
  by :func:`fjr_pin.sim.engine.interval.compiled_model`).

Plain scalar code, compiled by numba for the interval (:mod:`fjr_pin.sim.engine.interval`);
``P`` (8, B, n) holds per row K, J⁻¹, D_l, D_m and the closed form's M₀⁻¹, a, b, c.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.robot.fastaba import PLACED_IDENTITY, REVOLUTE

IntArray = NDArray[np.int64]

__all__ = ["aba", "compiled_aba", "compiled_spong", "spong_row"]


def aba(q: FloatArray, v: FloatArray, tau: FloatArray, rw: int, parent: IntArray,
        kind: IntArray, placement: FloatArray, axis: FloatArray, inertia: FloatArray,
        armature: FloatArray, gravity: FloatArray, W: FloatArray, IA: FloatArray,
        out: FloatArray, qo: int, vo: int, to: int,
        oo: int) -> None:  # pragma: no cover - compiled
    """q̈ = ABA(q, q̇, τ) of row ``rw``'s model into ``out``: :mod:`fjr_pin.robot.fastaba`'s passes.

    The model arrays are those of :class:`~fjr_pin.robot.fastaba.Articulated` stacked over
    the rows (``placement`` (B, n, 12), ``axis`` (B, n, 3), ``inertia`` (B, n, 13),
    ``armature`` (B, n), ``gravity`` (B, 3)); ``parent`` and ``kind`` (n,) are shared (the
    rows have one tree).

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
            b0, b1, b2 = placement[rw, i, 0], placement[rw, i, 1], placement[rw, i, 2]
            b3, b4, b5 = placement[rw, i, 3], placement[rw, i, 4], placement[rw, i, 5]
            b6, b7, b8 = placement[rw, i, 6], placement[rw, i, 7], placement[rw, i, 8]
            px, py, pz = placement[rw, i, 9], placement[rw, i, 10], placement[rw, i, 11]
            vl0 = vl1 = vl2 = vw0 = vw1 = vw2 = 0.0
        else:
            r0, r1, r2 = W[par, 0], W[par, 1], W[par, 2]
            r3, r4, r5 = W[par, 3], W[par, 4], W[par, 5]
            r6, r7, r8 = W[par, 6], W[par, 7], W[par, 8]
            if kd & PLACED_IDENTITY:
                b0, b1, b2, b3, b4, b5, b6, b7, b8 = r0, r1, r2, r3, r4, r5, r6, r7, r8
            else:
                b0 = r0 * placement[rw, i, 0] + r1 * placement[rw, i, 3] + r2 * placement[rw, i, 6]
                b1 = r0 * placement[rw, i, 1] + r1 * placement[rw, i, 4] + r2 * placement[rw, i, 7]
                b2 = r0 * placement[rw, i, 2] + r1 * placement[rw, i, 5] + r2 * placement[rw, i, 8]
                b3 = r3 * placement[rw, i, 0] + r4 * placement[rw, i, 3] + r5 * placement[rw, i, 6]
                b4 = r3 * placement[rw, i, 1] + r4 * placement[rw, i, 4] + r5 * placement[rw, i, 7]
                b5 = r3 * placement[rw, i, 2] + r4 * placement[rw, i, 5] + r5 * placement[rw, i, 8]
                b6 = r6 * placement[rw, i, 0] + r7 * placement[rw, i, 3] + r8 * placement[rw, i, 6]
                b7 = r6 * placement[rw, i, 1] + r7 * placement[rw, i, 4] + r8 * placement[rw, i, 7]
                b8 = r6 * placement[rw, i, 2] + r7 * placement[rw, i, 5] + r8 * placement[rw, i, 8]
            t9, t10, t11 = placement[rw, i, 9], placement[rw, i, 10], placement[rw, i, 11]
            px = W[par, 9] + r0 * t9 + r1 * t10 + r2 * t11
            py = W[par, 10] + r3 * t9 + r4 * t10 + r5 * t11
            pz = W[par, 11] + r6 * t9 + r7 * t10 + r8 * t11
            vl0, vl1, vl2 = W[par, 18], W[par, 19], W[par, 20]
            vw0, vw1, vw2 = W[par, 21], W[par, 22], W[par, 23]
        # world axis a = Rb·e (X_J leaves the axis unchanged): a column of Rb if aligned
        along = (kd >> 1) & 3
        e0, e1, e2 = axis[rw, i, 0], axis[rw, i, 1], axis[rw, i, 2]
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
        m = inertia[rw, i, 0]
        cx = px + R0 * inertia[rw, i, 1] + R1 * inertia[rw, i, 2] + R2 * inertia[rw, i, 3]
        cy = py + R3 * inertia[rw, i, 1] + R4 * inertia[rw, i, 2] + R5 * inertia[rw, i, 3]
        cz = pz + R6 * inertia[rw, i, 1] + R7 * inertia[rw, i, 2] + R8 * inertia[rw, i, 3]
        # T = I_c Rᵀ (column c of T is I_c · row c of R)
        t0 = inertia[rw, i, 4] * R0 + inertia[rw, i, 5] * R1 + inertia[rw, i, 6] * R2
        t3 = inertia[rw, i, 7] * R0 + inertia[rw, i, 8] * R1 + inertia[rw, i, 9] * R2
        t6 = inertia[rw, i, 10] * R0 + inertia[rw, i, 11] * R1 + inertia[rw, i, 12] * R2
        t1 = inertia[rw, i, 4] * R3 + inertia[rw, i, 5] * R4 + inertia[rw, i, 6] * R5
        t4 = inertia[rw, i, 7] * R3 + inertia[rw, i, 8] * R4 + inertia[rw, i, 9] * R5
        t7 = inertia[rw, i, 10] * R3 + inertia[rw, i, 11] * R4 + inertia[rw, i, 12] * R5
        t2 = inertia[rw, i, 4] * R6 + inertia[rw, i, 5] * R7 + inertia[rw, i, 6] * R8
        t5 = inertia[rw, i, 7] * R6 + inertia[rw, i, 8] * R7 + inertia[rw, i, 9] * R8
        t8 = inertia[rw, i, 10] * R6 + inertia[rw, i, 11] * R7 + inertia[rw, i, 12] * R8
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
        D = armature[rw, i]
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
            x0, x1, x2 = -gravity[rw, 0], -gravity[rw, 1], -gravity[rw, 2]
            x3, x4, x5 = 0.0, 0.0, 0.0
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


def spong_row(y: FloatArray, KY: FloatArray, j: int, r: int, bias: FloatArray,
              P: FloatArray, closed: bool, parent: IntArray, kind: IntArray,
              placement: FloatArray, axis: FloatArray, inertia: FloatArray,
              armature: FloatArray, gravity: FloatArray, W: FloatArray,
              IA: FloatArray) -> None:  # pragma: no cover - compiled
    """ẋ of row ``r`` at ``y`` (4n,) into ``KY[j, r]`` (module docstring).

    ``bias`` (B, 4n) the held inputs, ``closed``: q̈ by the one-joint closed form, else by
    :func:`aba` on the model arrays; ``W``, ``IA`` the ABA's work arrays.  The stage array
    is indexed in place (a row view costs reference-count updates in compiled code).
    """
    n = P.shape[2]
    n2, n3 = 2 * n, 3 * n
    for i in range(n):  # τ into KY[j, r, n:2n] first, then q̈ over it (τ_i is read first)
        q, v, th, thd = y[i], y[n + i], y[n2 + i], y[n3 + i]
        spring = P[0, r, i] * (th - q)
        KY[j, r, i] = v
        KY[j, r, n + i] = spring - P[2, r, i] * v + bias[r, n + i]
        KY[j, r, n2 + i] = thd
        KY[j, r, n3 + i] = P[1, r, i] * (-spring - P[3, r, i] * thd) + bias[r, n3 + i]
    if closed:
        q = y[0]
        KY[j, r, 1] = (KY[j, r, 1] - P[5, r, 0] - P[6, r, 0] * math.cos(q)
                       - P[7, r, 0] * math.sin(q)) * P[4, r, 0]
    else:
        # the offsets typed int64, as from Python (a literal 0 would make numba compile a
        # second specialisation of the ABA, seconds of a first run)
        out, zero = KY[j, r], n - n
        _aba_impl(y, y, out, r, parent, kind, placement, axis, inertia, armature, gravity,
                  W, IA, out, zero, n, n, n)


#: what :func:`spong_row` calls: :func:`aba`, or (once compiled) its compiled version
_aba_impl: Any = aba


def compiled_aba() -> Callable[..., None] | None:
    """:func:`aba` compiled by numba (fast math: sums reassociated at rounding level), or None."""
    from fjr_pin.hinf.fastpoly import jit

    return jit(aba, fastmath=True, error_model="numpy")


def compiled_spong(inline: bool = False) -> Callable[..., None] | None:
    """:func:`spong_row` compiled (strict IEEE order), calling the compiled ABA, or None.

    ``inline``: inlined into its compiled callers (the interval).
    """
    global _aba_impl
    from fjr_pin.hinf.fastpoly import jit

    fast = compiled_aba()
    if fast is None:  # pragma: no cover - numba is a dependency
        return None
    _aba_impl = fast
    return jit(spong_row, fastmath=False, error_model="numpy", inline=inline)
