r"""Matplotlib figures of flexible-joint runs, regions of attraction and comparisons.

One function per figure, each writing a PNG (and optionally an SVG) with the Agg backend
and returning the written paths: :func:`plot_tracking_error`, :func:`plot_effort`,
:func:`plot_spring_twist`, :func:`plot_value`, :func:`plot_roa`,
:func:`plot_level_slice`, :func:`plot_comparison`; :func:`save_all_plots` writes the
standard set for one run.  Units: t [s], q, θ, e [rad], u, Δu [N·m] (m and N for prismatic
joints).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from fjr_pin._validation import result_array
from fjr_pin.exceptions import DimensionError, ParameterError

if TYPE_CHECKING:  # pragma: no cover

    pass


__all__ = [
    "plot_tracking_error",
    "plot_effort",
    "plot_spring_twist",
    "plot_estimation_error",
    "plot_value",
    "plot_roa",
    "plot_level_slice",
    "plot_comparison",
    "save_all_plots",
]



def _figure(rows: int = 1, cols: int = 1, *, height: float = 2.2, width: float = 7.0,
            sharex: bool = True) -> tuple[Any, np.ndarray]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, max(2.6, height * rows + 0.6)), layout="constrained")
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False)
    return fig, axes


def _legend_outside(ax: Any, **kwargs: Any) -> Any:
    """The legend to the right of the axes, outside the data.

    Constrained layout makes room for it; one entry per row.
    """
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     **kwargs)


def _finish(fig: Any, axes: Any, title: str, path: str | os.PathLike[str], svg: bool,
            overwrite: bool) -> list[Path]:
    """A grid and the legend (outside) on each of ``axes``, ``title`` above; :func:`_save`."""
    for ax in axes:
        ax.grid(True, alpha=0.3)
        _legend_outside(ax, fontsize="small")
    fig.suptitle(title, fontsize="medium")
    return _save(fig, path, svg, overwrite)


def _save(fig: Any, path: str | os.PathLike[str], svg: bool, overwrite: bool = False
          ) -> list[Path]:
    """Write ``fig`` to ``path`` (PNG, or SVG by suffix) and, with ``svg``, an SVG beside it.

    An existing file is replaced only if fjr_pin wrote it and it is unchanged since, or
    with ``overwrite`` (:func:`fjr_pin._io.save_user_figure`).
    """
    from fjr_pin._io import as_file_path, check_replace, save_user_figure

    out = as_file_path(path, "path")
    if out.suffix.lower() not in (".png", ".svg"):
        out = out.with_suffix(out.suffix + ".png") if out.suffix else out.with_suffix(".png")
    paths = [out]
    if svg and out.suffix.lower() != ".svg":
        paths.append(out.with_suffix(".svg"))
    for p in paths:  # refuse before writing any
        check_replace(p, overwrite, "path")
    for p in paths:
        save_user_figure(fig, p, overwrite=overwrite, name="path",
                         **({"dpi": 110} if p is out else {}))
    return paths


def _arr(result: Any, name: str, width: int | None = None) -> np.ndarray:
    a = result_array(result, name)
    t = result_array(result, "t")
    if a.ndim != 2 or a.shape[0] != t.size or (width is not None and a.shape[1] != width):
        want = f"({t.size}, {width if width is not None else 'n'})"
        raise DimensionError(f"`result.{name}` must have shape {want}, found {a.shape}.")
    return _drawable(a)


#: Values beyond this magnitude (a diverged run) are not drawn: matplotlib cannot place
#: ticks on an axis near the float range.
_DRAW_LIMIT = 1e100


def _drawable(a: np.ndarray) -> np.ndarray:
    """``a`` with non-finite entries and entries beyond ±1e100 replaced by NaN (gaps)."""
    with np.errstate(invalid="ignore"):
        return np.where(np.abs(a) <= _DRAW_LIMIT, a, np.nan)


def _n(result: Any) -> int:
    u = result_array(result, "u")
    if u.ndim != 2:
        raise DimensionError(f"`result.u` must have shape (K+1, n), found {u.shape}.")
    return int(u.shape[1])


def _per_joint_axes(n: int, *, max_rows: int = 7) -> tuple[Any, np.ndarray, bool]:
    if n <= max_rows:
        fig, axes = _figure(n, 1, height=1.6 if n > 2 else 2.2)
        return fig, axes[:, 0], True
    fig, axes = _figure(1, 1, height=3.5)
    return fig, np.repeat(axes[0, 0], n), False


def _title(result: Any, what: str) -> str:
    if getattr(result, "success", True):
        return what
    return f"{what} (failed: {getattr(result, 'status', '')})"


def plot_tracking_error(result: Any, path: str | os.PathLike[str], *,
                        svg: bool = False,
                        overwrite: bool = False) -> list[Path]:
    """e_i(t) = q_i − q_d,i [rad] for every joint i, one panel per joint (≤ 7 joints)."""
    n = _n(result)
    t = np.asarray(result.t, dtype=float)
    e = _arr(result, "e", n)
    fig, axes, split = _per_joint_axes(n)
    for i in range(n):
        ax = axes[i]
        ax.plot(t, e[:, i], lw=1.2, label=f"joint {i + 1}")
        ax.set_ylabel(f"e{i + 1} [rad]" if split else "e [rad]")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(True, alpha=0.3)
    if not split:
        _legend_outside(axes[0], fontsize="small")
    axes[-1].set_xlabel("t [s]")
    m = getattr(result, "metrics", {}) or {}
    extra = f"  ‖e‖∞ = {m['e_linf']:.3g} rad, ‖e‖₂ = {m['e_l2']:.3g} rad·√s" if (
        "e_linf" in m and "e_l2" in m) else ""
    fig.suptitle(_title(result, "Link tracking error e = q − q_d") + extra, fontsize="medium")
    return _save(fig, path, svg, overwrite)


def plot_effort(result: Any, path: str | os.PathLike[str], *, svg: bool = False,
                overwrite: bool = False) -> list[Path]:
    """Motor torque u(t) and its deviation Δu = u − u* from the feedforward [N·m]."""
    n = _n(result)
    t = np.asarray(result.t, dtype=float)
    u = _arr(result, "u", n)
    du = _arr(result, "du", n)
    u_star = np.asarray(getattr(result, "u_star", np.full_like(u, np.nan)), dtype=float)
    fig, axes = _figure(2, 1, height=2.3)
    a0, a1 = axes[0, 0], axes[1, 0]
    for i in range(n):
        (line,) = a0.plot(t, u[:, i], lw=1.2, label=f"u{i + 1}")
        if u_star.shape == u.shape and np.all(np.isfinite(u_star[:, i])):
            a0.plot(t, u_star[:, i], lw=0.9, ls="--", color=line.get_color(),
                    label=f"u*{i + 1}")
        a1.plot(t, du[:, i], lw=1.2, label=f"Δu{i + 1}")
    a0.set_ylabel("u [N·m]")
    a1.set_ylabel("Δu = u − u* [N·m]")
    a1.set_xlabel("t [s]")
    return _finish(fig, (a0, a1), _title(result, "Control effort"), path, svg, overwrite)


def plot_spring_twist(result: Any, path: str | os.PathLike[str], *,
                      svg: bool = False,
                      overwrite: bool = False) -> list[Path]:
    """Spring twist q_i − θ_i [rad] (link minus motor position) for every joint."""
    n = _n(result)
    t = np.asarray(result.t, dtype=float)
    x = _arr(result, "x", 4 * n)
    fig, axes = _figure(1, 1, height=3.0)
    ax = axes[0, 0]
    for i in range(n):
        ax.plot(t, x[:, i] - x[:, 2 * n + i], lw=1.2, label=f"joint {i + 1}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("q − θ [rad]")
    return _finish(fig, (ax,), _title(result, "Spring twist q − θ"), path, svg, overwrite)


def plot_estimation_error(result: Any, path: str | os.PathLike[str], *,
                          svg: bool = False,
                          overwrite: bool = False) -> list[Path]:
    """Plot the estimation error of an output-feedback run.

    |x̂ − x| of an output-feedback run (``simulate(..., sensors=)``), log scale: positions
    q, θ [rad] on top, rates q̇, θ̇ [rad/s] below, one line per joint and signal.
    """
    n = _n(result)
    t = np.asarray(result.t, dtype=float)
    if getattr(result, "estimation_error", None) is None:
        raise DimensionError(
            "`result.estimation_error` is None: the run had no sensors; simulate with "
            "sensors= and an fp.ObserverBased controller")
    ee = np.abs(_arr(result, "estimation_error", 4 * n))
    fig, axes = _figure(2, 1, height=2.4)
    for ax, blocks, unit in ((axes[0, 0], (("q", 0), ("θ", 2)), "rad"),
                             (axes[1, 0], (("q̇", 1), ("θ̇", 3)), "rad/s")):
        for sym, b in blocks:
            for i in range(n):
                col = ee[:, b * n + i]
                if np.any(np.isfinite(col) & (col > 0)):
                    ax.semilogy(t, np.where(col > 0, col, np.nan), lw=1.0,
                                label=f"{sym}{i + 1}")
        ax.set_ylabel(f"|x̂ − x| [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
        _legend_outside(ax, fontsize="small")
    axes[1, 0].set_xlabel("t [s]")
    fig.suptitle(_title(result, "Estimation error of the observer"), fontsize="medium")
    return _save(fig, path, svg, overwrite)


def plot_value(result: Any, value_fn: Callable[[float, np.ndarray], float],
               path: str | os.PathLike[str], *, svg: bool = False,
               overwrite: bool = False) -> list[Path]:
    """Plot the value V(x − x*(t)) along the run.

    V(x − x*(t)) along the run; ``value_fn(t, x)`` receives the plant state x (4n,)
    (``HinfTrackingController.value`` subtracts x*(t) itself).  Log scale if V > 0.
    """
    n = _n(result)
    t = np.asarray(result.t, dtype=float)
    _arr(result, "x", 4 * n)  # shape check
    raw = np.asarray(result.x, dtype=float)  # x of a diverged run may overflow
    v = _drawable(np.array([float(value_fn(float(tk), xk)) if np.all(np.isfinite(xk))
                            else math.nan for tk, xk in zip(t, raw, strict=True)]))
    fig, axes = _figure(1, 1, height=3.0)
    ax = axes[0, 0]
    ax.plot(t, v, lw=1.2, color="C3")
    if np.all(np.isfinite(v)) and np.all(v > 0):
        ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("V(x − x*)  [units of ½|z|²·s]")
    ax.grid(True, alpha=0.3, which="both")
    fig.suptitle(_title(result, "Storage function along the run"), fontsize="medium")
    return _save(fig, path, svg, overwrite)


def plot_roa(roa: Any, path: str | os.PathLike[str], *, svg: bool = False,
             overwrite: bool = False) -> list[Path]:
    """Plot the region-of-attraction radii per direction.

    Bisection radii of a region-of-attraction estimate per direction (bars, sorted),
    with the extent of the certified sublevel set {V < c*} along the same directions.
    """
    radii = np.asarray(roa.radii, dtype=float)
    if radii.ndim != 1 or radii.size == 0:
        raise DimensionError(f"`roa.radii` must be a non-empty (M,) array, found {radii.shape}.")
    order = np.argsort(radii)
    idx = np.arange(radii.size)
    fig, axes = _figure(1, 1, height=3.2)
    ax = axes[0, 0]
    s_cap = getattr(roa, "s_max", None)
    capped = (radii[order] >= float(s_cap) * (1.0 - 1e-12)) if s_cap is not None \
        else np.zeros(radii.size, dtype=bool)
    ax.bar(idx[~capped], radii[order][~capped], color="C0", alpha=0.8,
           label="simulated (bisection)")
    if np.any(capped):
        ax.bar(idx[capped], radii[order][capped], color="C0", alpha=0.35, hatch="//",
               edgecolor="C0", label="≥ cap: converged at the largest scale tried")
        for i in idx[capped]:
            ax.text(i, radii[order][i], "≥ cap", ha="center", va="bottom", fontsize="x-small")
    lv = np.asarray(getattr(roa, "level_radii", np.zeros(0)), dtype=float)
    if lv.shape == radii.shape and np.any(np.isfinite(lv)):
        ax.plot(idx, lv[order], "o", ms=3, color="C3", label=f"{{V < c*}}, c* = {roa.level:.3g}")
    s_max = getattr(roa, "s_max", None)
    if s_max is not None and np.isfinite(s_max):
        ax.axhline(float(s_max), color="0.4", ls="--", lw=0.8, label="largest scale tried")
    ax.set_xlabel("direction (sorted by radius)")
    ax.set_ylabel("radius [scaled state units]")
    ax.grid(True, alpha=0.3, axis="y")
    _legend_outside(ax, fontsize="small")
    fig.suptitle(f"Region of attraction: min radius {np.min(radii):.3g}, "
                 f"mean {np.mean(radii):.3g}", fontsize="medium")
    return _save(fig, path, svg, overwrite)


def _state_labels(nx: int) -> list[str]:
    if nx % 4:
        return [f"δx{i + 1}" for i in range(nx)]
    n = nx // 4
    out = []
    for name, unit in (("q", "rad"), ("q̇", "rad/s"), ("θ", "rad"), ("θ̇", "rad/s")):
        out += [f"δ{name}{i + 1} [{unit}]" for i in range(n)]
    return out


def _axis_extent(value: Callable[[np.ndarray], np.ndarray], nx: int, dim: int,
                 level: float) -> float:
    """Return the extent of {V ≤ level} along ±e_dim from 0.

    Extent of {V ≤ level} along ±e_dim from 0: the first crossing on a log grid of
    [1e-4, 1e3], refined by bisection (1e3 if V stays below the level).
    """
    s = np.logspace(-4, 3, 141)

    def v_along(r: np.ndarray, sign: float) -> np.ndarray:
        X = np.zeros((r.size, nx))
        X[:, dim] = sign * r
        return np.asarray(value(X), dtype=float).reshape(-1)

    out = []
    for sign in (1.0, -1.0):
        above = np.nonzero(~(v_along(s, sign) <= level))[0]
        if not above.size:
            out.append(float(s[-1]))
            continue
        k = int(above[0])
        lo, hi = (0.0 if k == 0 else float(s[k - 1])), float(s[k])
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if v_along(np.array([mid]), sign)[0] <= level:
                lo = mid
            else:
                hi = mid
        out.append(lo)
    return float(max(out))


def plot_level_slice(
    design: Any,
    level: float,
    path: str | os.PathLike[str],
    dims: tuple[int, int] = (0, 1),
    extent: tuple[float, float, float, float] | None = None,
    *,
    center: ArrayLike | None = None,
    resolution: int = 161,
    labels: Sequence[str] | None = None,
    svg: bool = False,
    overwrite: bool = False,
) -> list[Path]:
    """2-D slice of the sublevel set {δx : V(δx) ≤ c} of a design.

    The two coordinates ``dims`` vary over ``extent = (x_min, x_max, y_min, y_max)``
    (default: 1.4 × the set's extent along each axis), the others are held at ``center``
    (default 0).  ``design.value(X)`` is evaluated on an (N, nx) grid.
    """
    c = float(level)
    if not math.isfinite(c) or c <= 0:
        raise ParameterError(f"`level` must be a finite number > 0, got {level}.")
    nx = int(design.n_states)
    i, j = (int(d) for d in dims)
    if not (0 <= i < nx and 0 <= j < nx) or i == j:
        raise DimensionError(f"`dims` must be two different indices in [0, {nx}), got {dims}.")
    x0 = np.zeros(nx) if center is None else np.asarray(center, dtype=float).reshape(nx)
    if extent is None:
        ei = 1.4 * _axis_extent(design.value, nx, i, c)
        ej = 1.4 * _axis_extent(design.value, nx, j, c)
        extent = (-ei, ei, -ej, ej)
    xs = np.linspace(extent[0], extent[1], resolution)
    ys = np.linspace(extent[2], extent[3], resolution)
    XX, YY = np.meshgrid(xs, ys)
    X = np.tile(x0, (XX.size, 1))
    X[:, i] += XX.ravel()
    X[:, j] += YY.ravel()
    V = np.asarray(design.value(X), dtype=float).reshape(XX.shape)
    fig, axes = _figure(1, 1, height=4.2, width=5.2, sharex=False)
    ax = axes[0, 0]
    inside = np.where(V <= c, 1.0, np.nan)
    ax.contourf(XX, YY, inside, levels=[0.5, 1.5], colors=["C0"], alpha=0.35)
    finite = np.where(np.isfinite(V), V, np.nanmax(np.where(np.isfinite(V), V, 0)))
    ax.contour(XX, YY, finite, levels=[c], colors=["C0"], linewidths=1.5)
    ax.contour(XX, YY, finite, levels=[c / 16, c / 4], colors=["0.5"], linewidths=0.6)
    ax.plot([x0[i]], [x0[j]], "k+")
    names = list(labels) if labels is not None else _state_labels(nx)
    ax.set_xlabel(names[i])
    ax.set_ylabel(names[j])
    ax.grid(True, alpha=0.3)
    fig.suptitle(f"Slice of {{V ≤ {c:.3g}}} (other states at the centre)", fontsize="medium")
    return _save(fig, path, svg, overwrite)


def plot_comparison(results: Mapping[str, Any], path: str | os.PathLike[str], *,
                    svg: bool = False,
                    overwrite: bool = False) -> list[Path]:
    """Plot the tracking errors of several runs overlaid.

    Tracking errors e = q − q_d [rad] of several runs (e.g. controllers) overlaid, one
    panel per joint (≤ 4 joints; otherwise max over joints |e|∞).
    """
    if not results:
        raise ParameterError("`results` is empty; pass a mapping {name: result}.")
    ns = {name: _n(r) for name, r in results.items()}
    if len(set(ns.values())) != 1:
        raise DimensionError(f"all results must have the same number of joints, got {ns}.")
    n = next(iter(ns.values()))
    split = n <= 4
    fig, axes = _figure(n if split else 1, 1, height=1.9 if split else 3.2)
    for k, (name, r) in enumerate(results.items()):
        t = np.asarray(r.t, dtype=float)
        e = _arr(r, "e", n)
        m = getattr(r, "metrics", {}) or {}
        lab = name + (f" (‖e‖∞ = {m['e_linf']:.2g})" if "e_linf" in m else "")
        if not getattr(r, "success", True):
            lab += " [failed]"
        if split:
            for i in range(n):
                axes[i, 0].plot(t, e[:, i], lw=1.1, color=f"C{k % 10}",
                                label=lab if i == 0 else None)
        else:
            axes[0, 0].semilogy(t, np.max(np.abs(e), axis=1), lw=1.1, color=f"C{k % 10}",
                                label=lab)
    for i in range(axes.shape[0]):
        axes[i, 0].set_ylabel(f"e{i + 1} [rad]" if split else "max_i |e_i| [rad]")
        axes[i, 0].grid(True, alpha=0.3)
    _legend_outside(axes[0, 0], fontsize="small")
    _coincide_note(axes[0, 0], results, "e", "rad")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("Tracking error by controller", fontsize="medium")
    return _save(fig, path, svg, overwrite)


def curve_spread(results: Mapping[str, Any], field: str = "e") -> tuple[float, float]:
    r"""Measure how far apart the runs' curves are.

    How far apart the runs' curves are: ``(max_{t,i} |y_a − y_b|, max_{t,i} |y|)`` over
    every pair of runs, on the first run's time grid (others interpolated), for ``y`` the
    result's ``field`` (``"e"``: e = q − q_d [rad]).  A spread below 1 % of the peak is
    invisible in a plot; the studies then say that the curves coincide and by how much.
    """
    items = list(results.values())
    if len(items) < 2:
        return 0.0, 0.0
    t0 = np.asarray(items[0].t, dtype=float)
    n = _n(items[0])
    ys = []
    for r in items:
        t, y = np.asarray(r.t, dtype=float), _arr(r, field, n)
        ys.append(np.column_stack([np.interp(t0, t, y[:, i]) for i in range(n)]))
    peak = max(float(np.max(np.abs(y))) for y in ys)
    spread = max(float(np.max(np.abs(a - b))) for k, a in enumerate(ys) for b in ys[k + 1:])
    return spread, peak


def _coincide_note(ax: Any, results: Mapping[str, Any], field: str, unit: str) -> None:
    spread, peak = curve_spread(results, field)
    if len(results) > 1 and peak > 0 and spread < 0.01 * peak:
        ax.text(0.99, 0.03, f"curves coincide: max difference {spread:.2g} {unit} "
                f"({100 * spread / peak:.2g} % of the peak)", transform=ax.transAxes, ha="right",
                va="bottom", fontsize="small", color="0.25")


def plot_effort_comparison(results: Mapping[str, Any], path: str | os.PathLike[str], *,
                           svg: bool = False,
                           overwrite: bool = False) -> list[Path]:
    r"""Plot the effort of several runs over time.

    Effort of several runs over time: the total torque |u(t)| and the deviation from the
    feedforward |Δu(t)| = |u − u*| [N·m] (Euclidean norms over the joints), one line per
    run, with ‖u‖₂ and ‖Δu‖₂ [N·m·s^½] in the legend.
    """
    if not results:
        raise ParameterError("`results` is empty; pass a mapping {name: result}.")
    fig, axes = _figure(2, 1, height=2.4)
    for k, (name, r) in enumerate(results.items()):
        t = np.asarray(r.t, dtype=float)
        n = _n(r)
        u, du = _arr(r, "u", n), _arr(r, "du", n)
        m = getattr(r, "metrics", {}) or {}
        c = f"C{k % 10}"
        axes[0, 0].plot(t, np.linalg.norm(u, axis=1), lw=1.0, color=c,
                        label=name + (f" (‖u‖₂ = {m['u_l2']:.3g})" if "u_l2" in m else ""))
        axes[1, 0].semilogy(t, np.maximum(np.linalg.norm(du, axis=1), 1e-12), lw=1.0, color=c,
                            label=name + (f" (‖Δu‖₂ = {m['du_l2']:.3g})" if "du_l2" in m
                                          else ""))
    axes[0, 0].set_ylabel("|u| [N·m]")
    axes[1, 0].set_ylabel("|u − u*| [N·m]")
    for ax in axes[:, 0]:
        ax.grid(True, alpha=0.3)
        _legend_outside(ax, fontsize="x-small")
    _coincide_note(axes[0, 0], results, "u", "N·m")
    _coincide_note(axes[1, 0], results, "du", "N·m")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle("Effort by controller: total torque |u| and feedback part |u − u*|",
                 fontsize="medium")
    return _save(fig, path, svg, overwrite)


def save_all_plots(
    result: Any,
    out_dir: str | os.PathLike[str],
    value_fn: Callable[[float, np.ndarray], float] | None = None,
    *,
    svg: bool = False,
    overwrite: bool = False,
) -> list[Path]:
    """Write the standard plots of a run.

    Write ``tracking_error.png``, ``effort.png``, ``spring_twist.png``, with
    ``value_fn`` ``value.png``, and for an output-feedback run ``estimation_error.png``
    into ``out_dir``; returns the written paths.  A file of these names already in
    ``out_dir`` is refused with :class:`~fjr_pin.exceptions.ParameterError` (nothing is
    written) unless ``overwrite``; :meth:`fjr_pin.SimulationResult.save` writes a result
    folder that replaces only its own earlier files.
    """
    from fjr_pin.exceptions import ParameterError

    d = Path(out_dir)
    names = ["tracking_error", "effort", "spring_twist"]
    names += ["value"] if value_fn is not None else []
    names += ["estimation_error"] if getattr(result, "estimation_error", None) is not None \
        else []
    taken = [f"{n}.{ext}" for n in names for ext in (("png", "svg") if svg else ("png",))
             if os.path.lexists(d / f"{n}.{ext}")]
    if taken and not overwrite:
        raise ParameterError(
            f"`out_dir` '{d}' already holds {', '.join(taken)}; save_all_plots does not "
            f"replace files unless `overwrite=True`: choose a new or empty folder, or use "
            f"result.save(dir), which replaces only the files of its own earlier result.")
    d.mkdir(parents=True, exist_ok=True)
    kw = {"svg": svg, "overwrite": overwrite}
    paths = plot_tracking_error(result, d / "tracking_error.png", **kw)
    paths += plot_effort(result, d / "effort.png", **kw)
    paths += plot_spring_twist(result, d / "spring_twist.png", **kw)
    if value_fn is not None:
        paths += plot_value(result, value_fn, d / "value.png", **kw)
    if getattr(result, "estimation_error", None) is not None:
        paths += plot_estimation_error(result, d / "estimation_error.png", **kw)
    return paths
