"""The design file format: :class:`DesignRecord` and its one validated read/write path.

A design file holds the fields of a :class:`DesignRecord`: the polynomials V, u, w, h and
the plant f, G_u, G_w, the Riccati solution P, R, γ and the design's metadata.
:class:`~fjr_pin.hinf.hji.HinfDesign` is a :class:`DesignRecord` (with the evaluation
methods on top), so the solver hands its designs to :func:`write_record` as they are and
builds them back from :func:`read_record`; this module knows nothing of the solver, and the
dependency points one way (``designfile`` ← ``hji`` ← ``designio``).

One validated path
==================
Every design file is written by :func:`write_record` and read by :func:`read_record`
(:meth:`HinfDesign.save` / :meth:`HinfDesign.load` and :func:`load_design` go through
them).  A design file is data from elsewhere, so before it is used:

* the file is a zip archive with at most :data:`MAX_MEMBERS` members, each named as
  :func:`write_record` names them; every member's *declared* uncompressed size, and
  their sum, is checked against ``max_bytes`` (default :data:`MAX_DESIGN_BYTES`,
  1 GiB) **before** anything is inflated (zip reads stop at the declared size and check
  the CRC, so the declaration bounds the memory);
* every array has the dtype and the shape its role implies (``P`` is ``(n, n)``, the
  degree-``k`` coefficients ``(C(n+k−1, k), *shape)``, V of degree ``d + 1``, u and w
  of degree ``d``, the system of degree ≥ ``d``), and every number is finite;
* the header's degree, state count and names agree with the polynomials;
* γ exceeds γ* of the recorded linearisation, ``P`` solves the game Riccati equation
  ``AᵀP + PA + P(γ⁻²B_wB_wᵀ − B_uR⁻¹B_uᵀ)P + CᵀC = 0`` to a relative residual
  :data:`RICCATI_TOLERANCE`, with a Hurwitz closed loop, and ``V₂ = ½xᵀPx``,
  ``u₁ = −R⁻¹B_uᵀP x`` are the ones ``P`` gives;
* the higher degrees are the recorded problem's: each ``V_k`` (k ≥ 3) solves the
  degree-k HJI equation ``∇V_k A_cl x + [H(V₂ + … + V_{k−1})]_k = 0`` and ``u``, ``w``
  are ``−R⁻¹[G_uᵀ∇Vᵀ]`` and ``γ⁻²[G_wᵀ∇Vᵀ]`` degree by degree, to the relative residual
  :data:`HJI_TOLERANCE` (:meth:`HinfDesign.coefficient_residuals`; about a quarter of the
  solve's time: no Schur form, no triangular solve), so a hand-edited coefficient is
  refused, naming its member.

Anything else is one :class:`~fjr_pin.exceptions.DesignFileError` (a
:class:`~fjr_pin.exceptions.DesignMismatchError` and a ``ValueError``) naming the file
"""

from __future__ import annotations

import json
import math
import os
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjr_pin._io import atomic_path, missing_file
from fjr_pin._validation import FloatArray
from fjr_pin.exceptions import (
    DesignFileError,
    DesignMismatchError,
    FjrPinError,
    NotFoundError,
    ParameterError,
)
from fjr_pin.hinf.hamiltonian import coefficient_residuals
from fjr_pin.hinf.penalty import GAMMA_MARGIN
from fjr_pin.hinf.polynomials import Polynomial, n_monomials
from fjr_pin.hinf.systems import PolynomialSystem

__all__ = [
    "FORMAT_VERSION",
    "HJI_TOLERANCE",
    "MAX_DESIGN_BYTES",
    "DesignRecord",
    "read_record",
    "write_record",
]

#: Largest accepted sum of the declared (uncompressed) member sizes of a design file.
MAX_DESIGN_BYTES = 1 << 30
#: Largest accepted number of members (7 polynomials of degree ≤ 64, plus 5).
MAX_MEMBERS = 7 * 67 + 5
#: Largest accepted JSON header [bytes].
MAX_HEADER_BYTES = 1 << 20
#: Relative residual ‖ARE(P)‖_F / max(1, ‖Q‖_F, ‖P‖_F) a loaded P must reach.
RICCATI_TOLERANCE = 1e-6
#: Relative agreement of V₂ and u₁ with the ones P gives.
CONSISTENCY_TOLERANCE = 1e-8
#: Largest relative residual of the degree-k HJI equations (V₃..) and of the saddle-point
#: formulas (u, w) a loaded design may have (:meth:`HinfDesign.coefficient_residuals`;
#: solved designs: 1e-14 for 1 and 2 joints, 1e-11 for a 6-joint arm).
HJI_TOLERANCE = 1e-7

#: Version of the design file format written by :func:`write_design`.
FORMAT_VERSION = 1

_POLYS = ("V", "u", "w", "h", "f", "gu", "gw")
_MEMBER = re.compile(r"^(header|P|R|eig|game_eig|(V|u|w|h|f|gu|gw)_(\d+|shape|deg))\.npy$")


@dataclass(frozen=True, eq=False)
class DesignRecord:
    r"""What a design file holds: a solved design's polynomials, matrices and metadata.

    Attributes
    ----------
    gamma : float
        The attenuation level γ (``inf``: the H2/LQR case).
    degree : int
        Degree d of the feedback u(x); V has degree d + 1.
    P : (n, n) array
        The stabilising solution of the game Riccati equation (V₂ = ½xᵀPx).
    V, u_poly, w_poly : Polynomial
        The value function (scalar, degrees 0..d+1), the feedback (m,) and the worst
        disturbance (p,) (degrees 0..d).
    closed_loop_eigenvalues : (n,) complex array
        Eigenvalues of the linear closed loop A − B_uR⁻¹B_uᵀP.
    system : PolynomialSystem
        The plant ẋ = f(x) + G_u(x)u + G_w(x)w the design was solved for.
    h : Polynomial
        The penalised output z = (h(x), u) (R weights u).
    R : (m, m) array
        The input weight.
    riccati_residual : float
        Relative residual of the Riccati equation at P.
    solve_times, sizes, eigenvalue_sum_min : dict
        Per degree k: solve time [s], number of unknowns, smallest |α·λ|.
    game_eigenvalues : complex array
        Eigenvalues of the game closed loop A_cl (empty when unknown).
    total_time : float
        Wall time of the whole solve [s].
    metadata : dict
        JSON-able record of the problem (model hash, robot record, penalty, options).
    """

    gamma: float
    degree: int
    P: FloatArray
    V: Polynomial  # scalar, degrees 0..degree+1
    u_poly: Polynomial  # (m,), degrees 0..degree
    w_poly: Polynomial  # (p,), degrees 0..degree
    closed_loop_eigenvalues: NDArray[np.complex128]
    system: PolynomialSystem
    h: Polynomial
    R: FloatArray
    riccati_residual: float
    solve_times: dict[int, float] = field(default_factory=dict)
    sizes: dict[int, int] = field(default_factory=dict)
    eigenvalue_sum_min: dict[int, float] = field(default_factory=dict)
    game_eigenvalues: NDArray[np.complex128] = field(
        default_factory=lambda: np.zeros(0, dtype=np.complex128)
    )
    total_time: float = 0.0
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        """Number of states ``n`` (the variables of V)."""
        return self.V.n_vars

    def record_fields(self) -> dict[str, Any]:
        """The fields of :class:`DesignRecord` of this object, by name (to build another)."""
        return {name: getattr(self, name) for name in DesignRecord.__dataclass_fields__}

    def coefficient_residuals(self) -> dict[str, float]:
        """How well V₃.., u and w solve the design's own equations.

        See :func:`~fjr_pin.hinf.hamiltonian.coefficient_residuals`.  About 1e-14 for a
        design :func:`~fjr_pin.hinf.hji.solve_hji` returned (1e-11 for a 6-joint arm); a
        design file whose higher-degree coefficients were edited by hand shows it here.
        """
        return coefficient_residuals(self.system, self.h, self.R, self.gamma, self.P,
                                     self.V, self.u_poly, self.w_poly)


# ------------------------------------------------------------------ the one I/O path


def write_record(design: DesignRecord, path: str | os.PathLike[str], *,
                 overwrite: bool = False) -> Path:
    """Write ``design`` to an ``.npz`` file atomically and return its path.

    The round trip through :func:`read_record` is exact.  An existing file at ``path``
    is replaced only if it is an fjr_pin design file (its header says so) or with
    ``overwrite=True``; any other file (or a symlink) is refused with
    :class:`~fjr_pin.exceptions.ParameterError` and kept.  A symlink replaced with
    ``overwrite`` is replaced itself, never written through.
    """
    path = Path(path)
    if path.is_dir() and not path.is_symlink():
        raise ParameterError(f"'{path}' is a folder; give a file name to write the design "
                             f"to (e.g. '{path / 'design.npz'}').")
    if os.path.lexists(path) and not overwrite and not _is_design_file(path):
        raise ParameterError(
            f"'{path}' exists and is not an fjr_pin design file; fjr_pin replaces only files "
            f"it wrote: choose another file name, move that file away, or pass "
            f"overwrite=True (`--overwrite` on the command line) to replace it.")
    arrays: dict[str, NDArray[Any]] = {
        "P": np.asarray(design.P),
        "R": np.asarray(design.R),
        "eig": np.asarray(design.closed_loop_eigenvalues),
        "game_eig": np.asarray(design.game_eigenvalues),
    }
    for name, poly in zip(_POLYS, (design.V, design.u_poly, design.w_poly, design.h,
                                   design.system.f, design.system.g_u, design.system.g_w),
                          strict=True):
        for k, c in enumerate(poly.coeffs):
            arrays[f"{name}_{k}"] = np.asarray(c)
        arrays[f"{name}_shape"] = np.asarray(poly.shape, dtype=np.int64)
        arrays[f"{name}_deg"] = np.asarray(poly.degree)
    header = {
        "format": "fjr_pin.HinfDesign",
        "format_version": FORMAT_VERSION,
        "gamma": design.gamma if math.isfinite(design.gamma) else "inf",
        "degree": design.degree,
        "n_states": design.n_states,
        "riccati_residual": design.riccati_residual,
        "total_time": design.total_time,
        "solve_times": {str(k): v for k, v in design.solve_times.items()},
        "sizes": {str(k): v for k, v in design.sizes.items()},
        "eigenvalue_sum_min": {str(k): v for k, v in design.eigenvalue_sum_min.items()},
        "state_names": list(design.system.state_names),
        "metadata": _jsonable(design.metadata),
        "system_metadata": _jsonable(design.system.metadata),
    }
    arrays["header"] = np.asarray(json.dumps(header))
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)  # type: ignore[arg-type]
    return path


def _is_design_file(path: Path) -> bool:
    """Whether ``path`` is a regular file whose ``header`` says it is an fjr_pin design."""
    try:
        if not path.is_file() or path.is_symlink():
            return False
        with zipfile.ZipFile(path) as zf, zf.open("header.npy") as fh:
            header = json.loads(str(np.lib.format.read_array(fh, allow_pickle=False)))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return False
    return isinstance(header, dict) and header.get("format") == "fjr_pin.HinfDesign"


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, (np.floating, np.integer)):
            out[k] = v.item()
        elif isinstance(v, (str, int, float, bool, list, dict)) or v is None:
            out[k] = v
        else:
            out[k] = str(v)
    return out


class _Reader:
    """Reads and checks the members of one design archive (see the module doc)."""

    def __init__(self, path: Path, zf: zipfile.ZipFile) -> None:
        self.path = path
        self.zf = zf
        self.names = {i.filename[:-4]: i for i in zf.infolist()}

    def fail(self, why: str) -> DesignFileError:
        return DesignFileError(
            f"design file '{self.path.name}' cannot be used: {why}; write designs with "
            f"`design.save(path)` or `save_design(design, path, robot)` and do not edit "
            f"them by hand.", path=str(self.path))

    def array(self, name: str, kinds: str, shape: tuple[int, ...] | None = None,
              ndim: int | None = None) -> NDArray[Any]:
        info = self.names.get(name)
        if info is None:
            raise self.fail(f"member '{name}' is missing")
        try:
            with self.zf.open(info) as fh:
                arr = np.lib.format.read_array(fh, allow_pickle=False)
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, RuntimeError) as exc:
            raise self.fail(f"member '{name}' is damaged ({type(exc).__name__}: {exc})") \
                from None
        if arr.dtype.kind not in kinds:
            raise self.fail(f"member '{name}' has dtype {arr.dtype}, expected kind "
                            f"{'/'.join(kinds)}")
        if shape is not None and arr.shape != shape:
            raise self.fail(f"member '{name}' has shape {arr.shape}, expected {shape}")
        if ndim is not None and arr.ndim != ndim:
            raise self.fail(f"member '{name}' has {arr.ndim} dimensions, expected {ndim}")
        if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
            raise self.fail(f"member '{name}' contains NaN or inf")
        return arr

    def integer(self, name: str, lo: int, hi: int) -> int:
        v = self.array(name, "iu", shape=())
        if not lo <= int(v) <= hi:
            raise self.fail(f"'{name}' is {int(v)}, outside [{lo}, {hi}]")
        return int(v)

    def poly(self, name: str, n: int, shape: tuple[int, ...], degree: int | None,
             min_degree: int = 0) -> Polynomial:
        deg = self.integer(f"{name}_deg", 0, 64)
        if degree is not None and deg != degree:
            raise self.fail(f"polynomial '{name}' has degree {deg}, but the header's "
                            f"design degree implies {degree}")
        if deg < min_degree:
            raise self.fail(f"polynomial '{name}' has degree {deg}, below {min_degree}")
        got = tuple(int(s) for s in self.array(f"{name}_shape", "iu", ndim=1))
        if got != shape:
            raise self.fail(f"polynomial '{name}' has output shape {got}, expected {shape}")
        coeffs = tuple(self.array(f"{name}_{k}", "f", shape=(n_monomials(n, k), *shape))
                       for k in range(deg + 1))
        if f"{name}_{deg + 1}" in self.names:
            raise self.fail(f"polynomial '{name}' has coefficients beyond its degree {deg}")
        return Polynomial(n, shape, coeffs)


def _open_archive(path: Path, max_bytes: int) -> zipfile.ZipFile:
    def fail(why: str) -> DesignFileError:
        return DesignFileError(
            f"'{path.name}' is not an fjr_pin design file ({why}); pass a file written by "
            f"`design.save(path)` or `save_design(design, path, robot)`.", path=str(path))

    if not path.is_file():
        raise fail("not a regular file")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise fail(f"it cannot be read as the .npz archive designs are saved as: "
                   f"{type(exc).__name__}") from None
    infos = zf.infolist()
    bad = [i.filename for i in infos if not _MEMBER.match(i.filename)]
    declared = sum(i.file_size for i in infos)
    why = None
    if len(infos) > MAX_MEMBERS:
        why = f"{len(infos)} members, more than the {MAX_MEMBERS} a design has"
    elif bad:
        why = f"unexpected member '{bad[0]}'"
    elif declared > max_bytes:
        why = (f"its members declare {declared} bytes uncompressed, more than the limit "
               f"{max_bytes} (`max_bytes`); refused before inflating")
    elif "header.npy" not in zf.namelist():
        why = "no header"
    if why is not None:
        zf.close()
        raise fail(why)
    return zf


def read_record(
    path: str | os.PathLike[str],
    *,
    expect: dict[str, Any] | None = None,
    max_bytes: int = MAX_DESIGN_BYTES,
) -> DesignRecord:
    """Read and validate a design file (the one load path; see the module doc).

    ``expect`` (optional) maps metadata keys (e.g. ``"model_hash"``) to the values they
    must have; differences raise :class:`DesignMismatchError` listing them.

    Raises
    ------
    NotFoundError
        No such file (a ``FileNotFoundError``).
    DesignFileError
        The file is not a valid design (the message names the rule).
    DesignMismatchError
        ``expect`` is not met.
    """
    path = Path(path)
    if not path.is_file():
        raise NotFoundError(missing_file(path, "design file") + "; check the path.")
    with _open_archive(path, int(max_bytes)) as zf:
        r = _Reader(path, zf)
        if r.names["header"].file_size > MAX_HEADER_BYTES:
            raise r.fail(f"the header declares {r.names['header'].file_size} bytes, more "
                         f"than {MAX_HEADER_BYTES}")
        try:
            header = json.loads(str(r.array("header", "U", shape=())))
        except json.JSONDecodeError as exc:
            raise r.fail(f"the header is not JSON ({exc.msg})") from None
        design = _build(r, header)
    if expect:
        diffs = [
            f"{k}: file has {design.metadata.get(k)!r}, expected {v!r}"
            for k, v in expect.items()
            if design.metadata.get(k) != v
        ]
        if diffs:
            raise DesignMismatchError(f"design {path} does not match: " + "; ".join(diffs))
    return design


def _header_number(r: _Reader, header: dict[str, Any], key: str, default: Any = ...) -> float:
    v = header.get(key, default)
    if v is ... or isinstance(v, bool) or not isinstance(v, (int, float)) \
            or not math.isfinite(v):
        raise r.fail(f"header field '{key}' must be a finite number, is {v!r}")
    return float(v)


def _int_dict(r: _Reader, header: dict[str, Any], key: str) -> dict[int, float]:
    d = header.get(key, {})
    if not isinstance(d, dict):
        raise r.fail(f"header field '{key}' must be a mapping")
    try:
        return {int(k): float(v) for k, v in d.items()}
    except (TypeError, ValueError):
        raise r.fail(f"header field '{key}' must map degrees to numbers") from None


def _build(r: _Reader, header: Any) -> DesignRecord:
    if not isinstance(header, dict) or header.get("format") != "fjr_pin.HinfDesign":
        raise r.fail("the header does not say format 'fjr_pin.HinfDesign'")
    version = header.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise r.fail(f"invalid format version {version!r}")
    if version > FORMAT_VERSION:
        raise DesignFileError(
            f"'{r.path.name}' has format version {version}, newer than this fjr_pin "
            f"({FORMAT_VERSION}); upgrade fjr_pin", path=str(r.path))
    n, d = header.get("n_states"), header.get("degree")
    for key, v, hi in (("n_states", n, 100_000), ("degree", d, 63)):
        if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= hi:
            raise r.fail(f"header field '{key}' must be an integer in [1, {hi}], is {v!r}")
    assert isinstance(n, int) and isinstance(d, int)
    names = header.get("state_names")
    if not (isinstance(names, list) and len(names) == n
            and all(isinstance(s, str) for s in names)):
        raise r.fail(f"header field 'state_names' must be a list of {n} names")
    g = header.get("gamma")
    gamma = math.inf if g == "inf" else _header_number(r, header, "gamma")
    if not gamma > 0:
        raise r.fail(f"γ = {gamma} is not positive")
    P = r.array("P", "f", shape=(n, n))
    R = r.array("R", "f", ndim=2)
    m = R.shape[0]
    if R.shape != (m, m) or m < 1:
        raise r.fail(f"R has shape {R.shape}, expected square")
    f = r.poly("f", n, (n,), None, min_degree=d)
    gu = r.poly("gu", n, (n, m), None)
    gw_shape = tuple(int(s) for s in r.array("gw_shape", "iu", ndim=1))
    if len(gw_shape) != 2 or gw_shape[0] != n or not 1 <= gw_shape[1] <= 100_000:
        raise r.fail(f"polynomial 'gw' has output shape {gw_shape}, expected ({n}, p)")
    p = gw_shape[1]
    gw = r.poly("gw", n, (n, p), None)
    V = r.poly("V", n, (), d + 1)
    u = r.poly("u", n, (m,), d)
    w = r.poly("w", n, (p,), d)
    h_shape = tuple(int(s) for s in r.array("h_shape", "iu", ndim=1))
    if len(h_shape) != 1 or not 1 <= h_shape[0] <= 100_000:
        raise r.fail(f"polynomial 'h' has output shape {h_shape}, expected (r,)")
    h = r.poly("h", n, h_shape, None, min_degree=1)
    eig = r.array("eig", "fc", shape=(n,))
    game_eig = r.array("game_eig", "fc", ndim=1) if "game_eig" in r.names else np.zeros(0)
    meta, sys_meta = header.get("metadata", {}), header.get("system_metadata", {})
    if not isinstance(meta, dict) or not isinstance(sys_meta, dict):
        raise r.fail("header fields 'metadata' and 'system_metadata' must be mappings")
    try:
        system = PolynomialSystem(f, gu, gw, tuple(names), dict(sys_meta))
    except FjrPinError as exc:
        raise r.fail(f"the recorded system is invalid ({exc})") from None
    if system.g_u.degree != gu.degree or system.g_w.degree != gw.degree:
        raise r.fail("the input matrices are stored beyond degree d − 1 of the drift")
    _check_riccati(r, system, h, R, P, gamma, V, u)
    for k, name in ((0, "V"), (1, "V"), (0, "u"), (0, "w")):
        if np.any(r.array(f"{name}_{k}", "f") != 0.0):
            raise r.fail(f"member '{name}_{k}' is not zero (V starts at degree 2, u and w "
                         "at degree 1)")
    design = DesignRecord(
        gamma=gamma,
        degree=d,
        P=P,
        V=V,
        u_poly=u,
        w_poly=w,
        closed_loop_eigenvalues=eig.astype(np.complex128),
        system=system,
        h=h,
        R=R,
        riccati_residual=_header_number(r, header, "riccati_residual"),
        solve_times=_int_dict(r, header, "solve_times"),
        sizes={k: int(v) for k, v in _int_dict(r, header, "sizes").items()},
        eigenvalue_sum_min=_int_dict(r, header, "eigenvalue_sum_min"),
        game_eigenvalues=game_eig.astype(np.complex128),
        total_time=_header_number(r, header, "total_time", 0.0),
        metadata=dict(meta),
    )
    # the higher degrees: V₃.. solve the HJI degree by degree, u and w follow from V
    for member, rel in design.coefficient_residuals().items():
        if not rel <= HJI_TOLERANCE:
            raise r.fail(
                f"member '{member}' is not the one the recorded problem gives (relative "
                f"residual {rel:.3g} of its "
                f"{'HJI equation' if member.startswith('V') else 'saddle-point formula'} > "
                f"{HJI_TOLERANCE:g}); solve the design again (`solve_hji`, `fjr-pin design`)")
    return design


def _check_riccati(r: _Reader, system: PolynomialSystem, h: Polynomial, R: NDArray[Any],
                   P: NDArray[Any], gamma: float, V: Polynomial, u: Polynomial) -> None:
    """γ > γ*, P solves the game Riccati equation, V₂ and u₁ follow from P."""
    from fjr_pin.hinf.riccati import gamma_star, try_riccati

    A, B_u, B_w = system.A, system.B_u, system.B_w
    C = np.asarray(h.homogeneous(1).T, dtype=float)
    Q = C.T @ C
    if not np.allclose(R, R.T, rtol=1e-12, atol=0.0) or np.min(np.linalg.eigvalsh(R)) <= 0:
        raise r.fail("R is not symmetric positive definite")
    if not np.allclose(P, P.T, rtol=1e-10, atol=1e-12 * max(1.0, float(np.max(np.abs(P))))):
        raise r.fail("P is not symmetric")
    if math.isfinite(gamma):  # γ > γ*(1 + margin) ⇔ solvable at γ/(1 + margin): one Schur
        below = gamma / (1.0 + GAMMA_MARGIN)
        if try_riccati(A, B_u, B_w, Q, R, below, refine=1, quick=True)[0] is None:
            try:
                gs = f"{gamma_star(A, B_u, B_w, Q, R):.8g}"
            except FjrPinError:
                gs = "(not computable)"
            raise r.fail(f"γ = {gamma:.8g} is not above γ* = {gs} of the recorded "
                         f"linearisation")
    W = -B_u @ np.linalg.solve(R, B_u.T)
    if math.isfinite(gamma):
        W = W + B_w @ B_w.T / gamma**2
    res = A.T @ P + P @ A + P @ W @ P + Q
    rel = float(np.linalg.norm(res)) / max(1.0, float(np.linalg.norm(Q)),
                                           float(np.linalg.norm(P)))
    if not rel <= RICCATI_TOLERANCE:
        raise r.fail(f"P does not solve the game Riccati equation (relative residual "
                     f"{rel:.3g} > {RICCATI_TOLERANCE:g})")
    if np.max(np.linalg.eigvals(A + W @ P).real) >= 0:
        raise r.fail("P is not the stabilising solution (A + WP is not Hurwitz)")
    n = P.shape[0]
    from fjr_pin.hinf.polynomials import basis

    ms = basis(n).multisets(2)
    i, j = ms[:, 0], ms[:, 1]
    v2 = np.where(i == j, 0.5 * P[i, j], P[i, j])
    scale = max(1.0, float(np.max(np.abs(P))))
    if np.max(np.abs(V.coeffs[2] - v2)) > CONSISTENCY_TOLERANCE * scale:
        raise r.fail("V's quadratic part is not ½xᵀPx")
    u1 = -(np.linalg.solve(R, B_u.T) @ P).T  # (n, m): coefficient of x_i in u
    if np.max(np.abs(u.coeffs[1] - u1)) > CONSISTENCY_TOLERANCE * max(
            scale, float(np.max(np.abs(u1)))):
        raise r.fail("u's linear part is not −R⁻¹B_uᵀPx")
