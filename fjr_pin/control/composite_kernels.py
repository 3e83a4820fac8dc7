r"""Compiled helpers of the composite baselines (:mod:`fjr_pin.control.baselines`).

* :func:`pid_rows` — the stacked law of :class:`~fjr_pin.control.CompositePID` for
  one-joint robots in one compiled call per sample.  Row b (loop position p_b, gains
  K_p, K_d, K_i, K_v of its controller):

  .. math::
      e = q - q^*,\quad \dot e = \dot q - \dot q^*,\quad
      \xi_b \leftarrow \xi_b + \Delta t\, e_{b,\mathrm{last}}\ (k > 0),\\
      u = (M_0 + J)(\ddot q_{d,k} - K_d\dot e - K_p e - K_i\xi_b)
          + a + b\cos q + c\sin q + (D_l + D_m)\dot q - K_v(\dot\theta - \dot q - r_k),

  the same operations in the same order as the numpy law (the closed-form rigid terms
  a + b cos q + c sin q of :mod:`fjr_pin.robot.stacked`; cos and sin may round
  differently from numpy's, at 1e-16 relative); ξ_b and e_b are stored back.
* :func:`gamma_star_memo` — γ* of the composite H∞ slow model, memoised.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.hinf.fastpoly import jit
from fjr_pin.hinf.riccati import gamma_star

__all__ = ["gamma_star_memo", "pid_rows"]

_GAMMA_STARS: dict[bytes, float] = {}


def gamma_star_memo(A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray) -> float:
    """γ* with B_w = B_u (:func:`~fjr_pin.hinf.riccati.gamma_star`), memoised by (A, B, Q, R).

    A gain search builds many candidates of one (A, B, Q, R) — only K_v changes — whose
    γ* bisection (tens of Riccati solves) is then done once.
    """
    key = b"|".join(np.ascontiguousarray(M, dtype=float).tobytes() + str(M.shape).encode()
                    for M in (A, B, Q, R))
    hit = _GAMMA_STARS.get(key)
    if hit is None:
        if len(_GAMMA_STARS) > 4096:
            _GAMMA_STARS.clear()
        hit = _GAMMA_STARS[key] = float(gamma_star(A, B, B, Q, R))
    return hit


def _pid_rows(X: FloatArray, xk: FloatArray, acc: float, rk: float, pos: NDArray[np.intp],
              G: FloatArray, per_position: bool, XI: FloatArray, EE: FloatArray, dt: float,
              advance: bool, one: float, terms: FloatArray, damping: float,
              out: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """The one-joint composite PID law of every row (module docstring), ξ and e stored."""
    a0, b0, c0 = terms[0], terms[1], terms[2]
    for b in range(X.shape[0]):
        p = pos[b]
        g = p if per_position else 0
        Kp, Kd, Ki, Kv = G[g, 0], G[g, 1], G[g, 2], G[g, 3]
        q, v, thd = X[b, 0], X[b, 1], X[b, 3]
        e = q - xk[0]
        ed = v - xk[1]
        xi = XI[p] + dt * EE[p] if advance else XI[p]
        a = acc - Kd * ed - Kp * e - Ki * xi
        u = one * a
        u += a0 + b0 * math.cos(q) + c0 * math.sin(q)
        u += damping * v
        u -= Kv * (thd - v - rk)
        out[b, 0] = u
        XI[p] = xi
        EE[p] = e
    return out


def pid_rows() -> Callable[..., Any] | None:
    """The compiled :func:`_pid_rows` (strict IEEE order, numpy's error model), or None."""
    return jit(_pid_rows, fastmath=False, error_model="numpy")
