r"""One sampled law for several H∞ tracking controllers of a batch (their group law).

The controllers of a :func:`fjr_pin.simulate_batch` batch that share a design robot, a
reference (hence one feedforward memo), a hold rule and a torque limit differ only in
their designs α_i — e.g. the γ grid and the degrees of a study.  Their loops are driven
by one law: at sample k, for the stacked states X (B, 4n) of all their loops,

.. math::
    E = X - x^*(t_k),\qquad
    U_b = \operatorname{sat}\big(u^*_{hold,k} + (1-\lambda_{b,k})\,\alpha_{i_{b,k}}(E_b)
          + \lambda_{b,k}\,\alpha_{j_{b,k}}(E_b)\big),

with the monomials of degree ≤ d_max of every row built once
(:func:`fjr_pin.hinf.fastpoly.monomial_rows`) and, per degree d present, one matrix
product of the stacked coefficients of all degree-d designs with the first
:math:`\sum_{j\le d} N_j` monomials (the prefix property of the colex basis), so that
every design is evaluated on every row by a handful of numpy calls instead of one
polynomial evaluation per controller.  Row b takes the output of its own controller's
design(s): ``i = j``, λ = 0 for a fixed schedule; for ``schedule="reference"`` the two
designs bracketing t_k and their blend weight
(:meth:`~fjr_pin.control.HinfTrackingController._blend`).  Row by row this is the
controller's own :meth:`~fjr_pin.control.HinfTrackingController.sampled` (the same
arithmetic; matrix products of other shapes may round differently, at 1e-16 relative).

Every design is evaluated on every row, so this pays off for small designs: when the
stacked coefficients exceed :data:`DENSE_COEFFICIENTS` numbers, the rows of each
controller are evaluated by its own sampled law instead (the ungrouped cost).  Memory:
O(B × Σ_d N_d) per sample (the monomials) plus O(B × designs × n) outputs; batches whose
monomial table would exceed :data:`CHUNK_VALUES` numbers are evaluated in row chunks.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import NDArray

from fjr_pin._validation import FloatArray
from fjr_pin.control.base import SampledLaw, TrackingController, clipped_law
from fjr_pin.exceptions import ParameterError
from fjr_pin.hinf.fastpoly import FastEvaluator, jit, monomial_rows

if TYPE_CHECKING:  # pragma: no cover
    from fjr_pin.control.hinf import HinfTrackingController

__all__ = ["CHUNK_VALUES", "COMPILED", "DENSE_COEFFICIENTS", "dense_group", "hinf_group_law"]

#: evaluate the rows by the compiled kernel :func:`_rows_kernel` when numba is there
COMPILED = True

#: most monomial values (rows × monomials) evaluated at once; larger batches are chunked
CHUNK_VALUES = 1 << 20
#: most stacked coefficients (all designs of a group) evaluated on every row
DENSE_COEFFICIENTS = 1 << 14


def _rows_kernel(X: FloatArray, xk: FloatArray, ffk: FloatArray, own: NDArray[np.intp],
                 Ik: NDArray[np.intp], Jk: NDArray[np.intp], Lk: FloatArray,
                 blocks: NDArray[np.int64], C: FloatArray, tot: NDArray[np.int64],
                 limit: FloatArray, clip: bool, buf: FloatArray,
                 out: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """The numpy path of :func:`hinf_group_law` row by row, in one compiled call.

    Row b: e = X_b − x*(t_k), its monomials in ``buf`` by the scaled copies ``blocks``
    (:func:`fjr_pin.hinf.fastpoly._kernel`), α of the designs of its owner o = own[b]
    (coefficient rows ``Ik[o] + f`` and ``Jk[o] + f`` of ``C``, the first ``tot[row]``
    monomials), blended by ``Lk[o]`` where it is not 0, plus the held feedforward, clipped
    to ±limit if ``clip`` (a NaN stays NaN).
    """
    n = X.shape[1]
    m = out.shape[1]
    for b in range(X.shape[0]):
        buf[0] = 1.0
        for c in range(n):
            buf[1 + c] = X[b, c] - xk[c]
        for q in range(blocks.shape[0]):
            d0, ln, s0 = blocks[q, 0], blocks[q, 1], blocks[q, 2]
            xl = buf[1 + blocks[q, 3]]
            for r in range(ln):
                buf[d0 + r] = xl * buf[s0 + r]
        o = own[b]
        lam = Lk[o]
        for f in range(m):
            row = Ik[o] + f
            acc = 0.0
            for r in range(tot[row]):
                acc += C[row, r] * buf[r]
            if lam != 0.0:
                row = Jk[o] + f
                acc2 = 0.0
                for r in range(tot[row]):
                    acc2 += C[row, r] * buf[r]
                acc = (1.0 - lam) * acc + lam * acc2
            u = ffk[f] + acc
            if clip:
                if u < -limit[f]:
                    u = -limit[f]
                elif u > limit[f]:
                    u = limit[f]
            out[b, f] = u
    return out


def _evaluator(design: Any) -> FastEvaluator:
    """The stacked-coefficient evaluator of a design's feedback u*(x) (built with it)."""
    return cast(FastEvaluator, design._fast)


def hinf_group_law(ctrls: Sequence[HinfTrackingController], times: NDArray[np.float64],
                   periods: NDArray[np.float64]) -> SampledLaw:
    """The law (a :data:`~fjr_pin.control.base.PositionalLaw`) of ``ctrls[p]`` at position p.

    ``ctrls`` share one group key (checked: one design robot and reference, hold rule and
    torque limit, no integral action); the same controller may drive several positions.
    See the module docstring.
    """
    first = ctrls[0]
    key = first._group_key()
    if key is None or any(c._group_key() != key for c in ctrls):
        raise ParameterError(
            "hinf_group_law() takes H∞ tracking controllers of one group (one design "
            "robot and reference, hold rule and torque limit, no integral action); got "
            f"{len({c._group_key() for c in ctrls})} different groups — run the others in "
            "their own groups.")
    uniq: dict[int, int] = {}
    for c in ctrls:
        uniq.setdefault(id(c), len(uniq))
    owners = list({id(c): c for c in ctrls}.values())
    ctrl_of_pos = np.array([uniq[id(c)] for c in ctrls], dtype=np.intp)
    # every distinct design once, grouped by its degree (one product per degree)
    designs: dict[int, Any] = {}
    for c in owners:
        for d in c.designs:
            designs.setdefault(id(d), d)
    if not dense_group(owners):
        return _per_controller(owners, ctrl_of_pos, times, periods)
    h0 = float(periods[0]) if periods.size else None
    for c in owners:
        c.prepare(times, h0)  # the shared memo: the first builds x*, u*
    xs, ff = first.sample_arrays(np.asarray(times, dtype=float), periods)
    m = first.n_joints
    by_degree: dict[int, list[Any]] = {}
    for d in designs.values():
        by_degree.setdefault(int(d.degree), []).append(d)
    degrees = sorted(by_degree)
    row0: dict[int, int] = {}  # first output row of each design in the stacked outputs
    products: list[tuple[FloatArray, int]] = []  # (coefficients (D·m, total_d), total_d)
    for deg in degrees:
        group = by_degree[deg]
        for d in group:
            row0[id(d)] = m * len(row0)
        products.append((np.ascontiguousarray(np.vstack([_evaluator(d).coef_t for d in group])),
                         _evaluator(group[0]).total))
    top = _evaluator(by_degree[degrees[-1]][0])
    steps, total = top.steps, top.total
    # per controller and sample: the rows of its two designs and the blend weight
    K = times.shape[0]
    I_ = np.empty((len(owners), K), dtype=np.intp)
    J_ = np.empty((len(owners), K), dtype=np.intp)
    LAM = np.zeros((len(owners), K))
    for o, c in enumerate(owners):
        if len(c.designs) == 1:
            I_[o] = J_[o] = row0[id(c.designs[0])]
            continue
        for k, t in enumerate(times.tolist()):
            i, j, lam = c._blend(t)
            I_[o, k], J_[o, k] = row0[id(c.designs[i])], row0[id(c.designs[j])]
            LAM[o, k] = 0.0 if i == j else lam
    blended = bool(np.any(LAM != 0.0))
    limit = first.torque_limit
    clip = bool(np.any(np.isfinite(limit)))
    low = -limit
    out_cols = np.arange(m)
    chunk = max(1, CHUNK_VALUES // total)

    def outputs(E: FloatArray) -> FloatArray:
        """Every design's α at every row of ``E``: (designs · m, rows)."""
        buf = monomial_rows(E, steps, total)
        parts = [C @ buf[:tot] for C, tot in products]
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=0)

    def rows(k: int, X: NDArray[np.float64], own: NDArray[np.intp]) -> NDArray[np.float64]:
        """The inputs of the rows ``X`` whose controllers are ``own``."""
        B = X.shape[0]
        Ua = outputs(X - xs[k])
        cols = np.arange(B)[:, None]
        a = Ua[I_[own, k][:, None] + out_cols, cols]
        if blended:
            lam = LAM[own, k]
            mix = np.flatnonzero(lam != 0.0)
            if mix.size:
                lm = lam[mix][:, None]
                b = Ua[J_[own[mix], k][:, None] + out_cols, cols[mix]]
                a[mix] = (1.0 - lm) * a[mix] + lm * b
        U: NDArray[np.float64] = ff[k] + a
        if clip:
            U = np.minimum(np.maximum(U, low), limit)
        return U

    kernel = jit(_rows_kernel, fastmath=False, error_model="numpy") if COMPILED else None
    if kernel is not None:
        # per sample, rows by owner: first coefficient rows and blend weights (contiguous)
        Ik_, Jk_, Lk_ = (np.ascontiguousarray(a.T) for a in (I_, J_, LAM))
        C_all = np.zeros((sum(C.shape[0] for C, _ in products), total))
        tot = np.empty(C_all.shape[0], dtype=np.int64)
        at = 0
        for C, tc in products:
            C_all[at : at + C.shape[0], :tc] = C
            tot[at : at + C.shape[0]] = tc
            at += C.shape[0]
        blocks, lim = np.ascontiguousarray(top.blocks), np.ascontiguousarray(limit, dtype=float)
        buf = np.empty(total)

        def compiled(k: int, X: NDArray[np.float64], pos: NDArray[np.intp] | None = None
                     ) -> NDArray[np.float64]:
            own = ctrl_of_pos if pos is None else ctrl_of_pos[pos]
            return cast(NDArray[np.float64], kernel(
                X, xs[k], ff[k], own, Ik_[k], Jk_[k], Lk_[k], blocks, C_all, tot, lim, clip,
                buf, np.empty((X.shape[0], m))))

        return compiled

    def law(k: int, X: NDArray[np.float64], pos: NDArray[np.intp] | None = None
            ) -> NDArray[np.float64]:
        own = ctrl_of_pos if pos is None else ctrl_of_pos[pos]
        if X.shape[0] <= chunk:
            return rows(k, X, own)
        return np.concatenate([rows(k, X[s : s + chunk], own[s : s + chunk])
                               for s in range(0, X.shape[0], chunk)])

    return law


def dense_group(ctrls: Sequence[HinfTrackingController]) -> bool:
    """Whether the distinct designs of ``ctrls`` stack in one product.

    True when their coefficients number at most :data:`DENSE_COEFFICIENTS`.
    """
    designs = {id(d): d for c in ctrls for d in c.designs}
    return sum(_evaluator(d).coef_t.size for d in designs.values()) <= DENSE_COEFFICIENTS


def _per_controller(owners: Sequence[HinfTrackingController], ctrl_of_pos: NDArray[np.intp],
                    times: NDArray[np.float64], periods: NDArray[np.float64]
                    ) -> SampledLaw:
    """The group's law with the rows of each controller evaluated by its own sampled law.

    A scheduled controller's own law is then the blending one of
    :meth:`TrackingController.sampled_law <fjr_pin.control.base.TrackingController.sampled_law>`,
    clipped to its torque limit.
    """
    laws = [c.sampled_law(times, periods) if len(c.designs) == 1 else
            clipped_law(TrackingController.sampled_law(c, times, periods), c.torque_limit)
            for c in owners]
    m = owners[0].n_joints

    def law(k: int, X: NDArray[np.float64], pos: NDArray[np.intp] | None = None
            ) -> NDArray[np.float64]:
        own = ctrl_of_pos if pos is None else ctrl_of_pos[pos]
        U = np.empty((X.shape[0], m))
        for o in np.unique(own).tolist():
            sel = np.flatnonzero(own == o)
            U[sel] = laws[o](k, X[sel])
        return U

    return law
