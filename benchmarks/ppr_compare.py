"""fjr_pin's HJB solver side by side with PPR (Corbin & Kramer's MATLAB code) in Octave.

The problem is the one of ``benchmarks/hji_scaling.py``'s HJB cases: the planar chain of
n/4 flexible links expanded at q = 0.2 rad to degree 3, ``Q = I``, ``R = I``, ``V`` through
degree 4 (design degree 3).  Both solvers get the *same* input: the script exports the
Taylor coefficients of the drift and the input matrix in PPR's Kronecker form,

.. math:: f(x) = A x + F_2 (x\\otimes x) + F_3 (x\\otimes x\\otimes x), \\qquad
          g(x)u = B u + G_1 (x\\otimes u) + G_2 (x\\otimes x\\otimes u),

(each monomial's coefficient on its sorted Kronecker index, sparse) to a ``.mat`` file that
a generated Octave driver reads and hands to ``ppr(f, g, Q, R, 4)``.  The runs alternate
(fjr_pin, PPR, fjr_pin, …), one thread each; each side's time is its minimum CPU time
over ``--repeat`` runs, Riccati step included on both sides (fjr_pin: a new
``HinfProblem`` per solve, after one warm-up solve in the same process).  ``V`` is
compared at random states: :math:`V_k(x)` of fjr_pin against PPR's
:math:`\\tfrac12 v_k^T x^{\\otimes k}`, ``k = 2, 3, 4``, relative to the largest value.

PPR is not shipped with fjr_pin: pass a checkout with ``--ppr PATH``.  It needs
KroneckerTools (``--kronecker-tools PATH``, default ``PATH/../KroneckerTools``, as PPR's
own ``setKroneckerToolsPath.m`` expects) and Octave with the ``control`` package
(``icare`` falls back to its ``care``).  Octave 7 lacks ``memoize``: the driver then adds a
small memoizing stand-in (PPR memoizes the products ``G_aᵀ V_b``), and KroneckerTools'
symmetrisation needs the Tensor Toolbox's ``tt_ind2sub``, for which it adds a stand-in on
Octave's ``ind2sub``.  Without PPR,
KroneckerTools or Octave the script says what is missing and exits 0 (a skip).

Run:  python benchmarks/ppr_compare.py --ppr PATH [--n 28 48 64 96] [--repeat 2] [--record]
      python benchmarks/ppr_compare.py --export DIR --n 28     (only write the inputs)
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _util import append_history, isolated, table  # noqa: E402

#: chains of the comparison (n = 4 × links), as in the issue's table
SIZES = [28, 48, 64, 96]
#: target: PPR CPU time ≥ this multiple of fjr_pin's at every size
TARGET = 150.0
#: random states at which the two value functions are compared
POINTS = 6

_SHIMS = {
    "memoize.m": """function h = memoize(f)
% Octave < 8 has no memoize: cache f's results by its first two (integer) arguments,
% per memoize call -- the use PPR makes of it (G_a' * V_b, V_b fixed once computed).
persistent counter
if isempty(counter); counter = 0; end
counter = counter + 1;
id = counter;
h = @(varargin) memo_call(id, f, varargin{:});
end
""",
    "memo_call.m": """function out = memo_call(id, f, varargin)
persistent store
if isempty(store); store = containers.Map(); end
key = sprintf('%d_%d_%d', id, varargin{1}, varargin{2});
if isKey(store, key)
  out = store(key);
else
  out = f(varargin{:});
  store(key) = out;
end
end
""",
    "tt_ind2sub.m": """function subs = tt_ind2sub(siz, idx)
% The Tensor Toolbox's subscripts of linear indices, one row per index (KroneckerTools'
% symmetrisation uses it): Octave's ind2sub, gathered into a matrix.
if isempty(idx); subs = zeros(0, numel(siz)); return; end
c = cell(1, numel(siz));
[c{:}] = ind2sub(siz, idx(:));
subs = [c{:}];
end
""",
    "icare.m": """function X = icare(A, B, Q, R, S, E, varargin)
% Octave's control package has care (same equation, no descriptor E here)
pkg load control
if nargin >= 6 && ~isempty(E); error('icare stand-in: descriptor E not supported'); end
X = care(A, B, Q, R);
end
""",
}

_DRIVER = """
more off
addpath('{ppr}');
addpath(fullfile('{kt}', 'src'));
addpath(fullfile('{kt}', 'util'));
if exist('memoize') == 0 || exist('icare') == 0 || exist('tt_ind2sub') == 0
  addpath('{shims}');
end
try
  pkg load control
catch
end
S = load('{inp}');
f = {{S.f1, S.f2, S.f3}};
g = {{S.g1, S.g2, S.g3}};
c0 = cputime; t0 = tic;
opts = struct();
{solver_line}[v, K] = ppr(f, g, S.Q, S.R, 4, opts);
cpu = cputime - c0; wall = toc(t0);
n = size(S.f1, 1);
X = S.X;
vals = zeros(3, size(X, 2));
for p = 1:size(X, 2)
  x = X(:, p);
  for k = 2:4
    w = full(v{{k}}(:));
    for j = 1:k
      w = reshape(w, [], n) * x;
    end
    vals(k - 1, p) = 0.5 * w;
  end
end
save('-v7', '{out}', 'cpu', 'wall', 'vals');
"""


def kronecker_export(sys_: Any) -> dict[str, Any]:
    """The drift and input coefficients of ``sys_`` in PPR's Kronecker form (sparse).

    ``f{k}`` is ``n × n^k`` with the coefficient of the monomial ``x_{i1}…x_{ik}``
    (``i1 ≤ … ≤ ik``) in column ``((i1·n + i2)·n + …)`` (0-based; the first factor of
    ``x ⊗ … ⊗ x`` most significant, as MATLAB's ``kron``); ``g{k+1}`` is ``n × n^k m`` with
    the column of ``x^{⊗k} ⊗ u`` (``u`` fastest).
    """
    import numpy as np
    import scipy.sparse as sps

    from fjr_pin.hinf.polynomials import basis

    n, m = sys_.n_states, sys_.n_inputs
    bas = basis(n)
    out: dict[str, Any] = {}
    for k in range(1, 4):
        ms = bas.multisets(k)
        col = np.zeros(ms.shape[0], dtype=np.int64)
        for t in range(k):
            col = col * n + ms[:, t]
        fk = np.asarray(sys_.f.coeffs[k])  # (N_k, n)
        r, c = np.nonzero(fk.T)
        out[f"f{k}"] = sps.csc_matrix((fk.T[r, c], (r, col[c])), shape=(n, n**k))
        gk = np.asarray(sys_.g_u.coeffs[k - 1])  # (N_{k-1}, n, m)
        colg = np.zeros(gk.shape[0], dtype=np.int64) if k > 1 else np.zeros(1, np.int64)
        if k > 1:
            msg = bas.multisets(k - 1)
            for t in range(k - 1):
                colg = colg * n + msg[:, t]
        a, i, u = np.nonzero(gk)
        out[f"g{k}"] = sps.csc_matrix((gk[a, i, u], (i, colg[a] * m + u)),
                                      shape=(n, n ** (k - 1) * m))
    out["Q"] = np.eye(n)
    out["R"] = 1.0  # R = I: PPR takes a scalar (it forms r·eye(m)) or a cell, not a matrix
    return out


def _system(links: int) -> Any:
    import numpy as np

    import fjr_pin as fp

    robot = fp.FlexibleJointRobot.planar_chain(links, stiffness=100.0, motor_inertia=0.1)
    x0, u0 = robot.equilibrium(np.full(links, 0.2))
    return robot.taylor(x0, u0, 3)


def fjr_side(links: int, mat_path: str, repeat: int, export: bool) -> dict[str, Any]:
    """Export the input (first call), solve ``repeat`` times, evaluate V at the points."""
    import numpy as np
    import scipy.io

    import fjr_pin as fp
    from fjr_pin.hinf.polynomials import basis

    sys_ = _system(links)
    n = sys_.n_states
    X = 0.1 * np.random.default_rng(links).standard_normal((n, POINTS))
    if export:
        scipy.io.savemat(mat_path, {**kronecker_export(sys_), "X": X}, do_compression=False)
    design = fp.solve_hji(fp.HinfProblem(sys_, math.inf), degree=3)  # warm-up
    cpu = []
    for _ in range(repeat):
        c0 = time.process_time()
        design = fp.solve_hji(fp.HinfProblem(sys_, math.inf), degree=3)
        cpu.append(time.process_time() - c0)
    mono = basis(n).monomials(X.T, 4)
    vals = [(mono[k] @ np.asarray(design.V.coeffs[k])).tolist() for k in range(2, 5)]
    import pinocchio as pin

    robot = fp.FlexibleJointRobot.planar_chain(links, stiffness=100.0, motor_inertia=0.1)
    model, data = robot.model, robot.model.createData()
    q, v, tau = np.random.default_rng(0).standard_normal((3, links))
    aba = []
    for _ in range(3):
        c0 = time.process_time()
        for _ in range(20000):
            pin.aba(model, data, q, v, tau)
        aba.append((time.process_time() - c0) / 20000)
    return {"n": n, "cpu": min(cpu), "vals": vals, "aba_cpu_us": min(aba) * 1e6}


def _solver_line(solver: str | None) -> str:
    """The driver's line choosing PPR's Kronecker-sum solver (none: PPR's default)."""
    return "" if not solver else f"opts.solver = '{solver}';\n"


def ppr_side(octave: str, driver: Path, out: Path) -> dict[str, Any]:
    """Run the Octave driver once; its CPU and wall seconds and V at the points."""
    import scipy.io

    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([octave, "--no-gui", "--norc", "--quiet", str(driver)],
                          env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0 or not out.exists():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
        raise RuntimeError("PPR in Octave failed: " + " / ".join(tail))
    res = scipy.io.loadmat(str(out))
    out.unlink()
    return {"cpu": float(res["cpu"].squeeze()), "wall": float(res["wall"].squeeze()),
            "vals": res["vals"]}


def _missing(ppr: Path | None, kt: Path | None, octave: str | None) -> str:
    if ppr is None:
        return "no PPR checkout given: pass --ppr PATH (a clone of PPR, with ppr.m in it)"
    if not (ppr / "ppr.m").is_file():
        return f"--ppr {ppr}: no ppr.m there; pass the folder of a PPR clone"
    if kt is None or not (kt / "src" / "LyapProduct.m").is_file():
        return (f"KroneckerTools not found at {kt} (needs src/LyapProduct.m): clone it "
                "next to PPR or pass --kronecker-tools PATH")
    if octave is None:
        return "Octave not found on PATH: install it (e.g. apt-get install octave octave-control)"
    return ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ppr", type=Path, help="a PPR checkout (the folder holding ppr.m)")
    ap.add_argument("--kronecker-tools", type=Path,
                    help="a KroneckerTools checkout (default: next to PPR)")
    ap.add_argument("--n", nargs="*", type=int, default=SIZES, help="chain sizes (4 × links)")
    ap.add_argument("--repeat", type=int, default=2, help="alternating runs per size")
    ap.add_argument("--ppr-solver", choices=["chen-kressner", "bartels-stewart"], default=None,
                    help="PPR's Kronecker-sum solver (default: PPR's own default, "
                         "chen-kressner, which needs the tensor_recursive package on "
                         "Octave's path; bartels-stewart is KroneckerTools' own)")
    ap.add_argument("--export", type=Path, help="only write the inputs (.mat) to this folder")
    ap.add_argument("--record", action="store_true", help="append to benchmarks/history.jsonl")
    args = ap.parse_args(argv)
    bad = [v for v in args.n if v % 4 or v < 8]
    if bad:
        ap.error(f"--n must be multiples of 4, at least 8 (4 states per link): {bad}")
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"
    if args.export:
        args.export.mkdir(parents=True, exist_ok=True)
        for n in args.n:
            path = args.export / f"chain{n}_kronecker.mat"
            isolated(fjr_side, n // 4, str(path), 0, True)
            print(f"wrote {path}")
        return 0
    kt = args.kronecker_tools or (args.ppr.resolve().parent / "KroneckerTools"
                                  if args.ppr else None)
    octave = shutil.which("octave-cli") or shutil.which("octave")
    why = _missing(args.ppr, kt, octave)
    if why:
        print(f"skipped: {why}")
        return 0
    assert args.ppr is not None and kt is not None and octave is not None
    rows = []
    with tempfile.TemporaryDirectory() as tmp_:
        tmp = Path(tmp_)
        shims = tmp / "shims"
        shims.mkdir()
        for name, text in _SHIMS.items():
            (shims / name).write_text(text, encoding="utf-8")
        for n in args.n:
            inp, out, driver = tmp / f"in{n}.mat", tmp / f"out{n}.mat", tmp / f"run{n}.m"
            driver.write_text(_DRIVER.format(ppr=args.ppr.resolve(), kt=kt.resolve(),
                                             shims=shims, inp=inp, out=out,
                                             solver_line=_solver_line(args.ppr_solver)),
                              encoding="utf-8")
            ours, theirs = [], []
            for rep in range(max(1, args.repeat)):
                r = isolated(fjr_side, n // 4, str(inp), 1, rep == 0)
                if "error" in r:
                    raise RuntimeError(f"n = {n}: fjr_pin failed: {r['error']}")
                ours.append(r)
                theirs.append(ppr_side(octave, driver, out))
                print(f"  n = {n}, run {rep + 1}: fjr_pin {r['cpu']:.3g} s CPU, "
                      f"PPR {theirs[-1]['cpu']:.3g} s CPU", flush=True)
            import numpy as np

            a = np.asarray(ours[0]["vals"])
            b = np.asarray(theirs[0]["vals"])
            agree = float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(a))), 1e-300))
            fj = min(o["cpu"] for o in ours)
            pp = min(t["cpu"] for t in theirs)
            aba = min(o["aba_cpu_us"] for o in ours)
            rows.append({"case": f"chain n = {n}", "n": n, "fjr_cpu_s": fj, "ppr_cpu_s": pp,
                         "speedup": pp / fj, "fjr_aba": fj / (aba * 1e-6),
                         "ppr_aba": pp / (aba * 1e-6), "aba_cpu_us": aba,
                         "V_agreement": agree, "target": f"≥ {TARGET:g}×",
                         "met": "yes" if pp / fj >= TARGET else "NO"})
    print(table(rows, [("n", "n"), ("fjr_cpu_s", "fjr_pin CPU [s]"),
                       ("ppr_cpu_s", "PPR CPU [s]"), ("speedup", "PPR / fjr_pin"),
                       ("fjr_aba", "fjr_pin / aba"), ("ppr_aba", "PPR / aba"),
                       ("V_agreement", "V rel. difference"), ("target", "target"),
                       ("met", "met")]))
    if args.record:
        append_history("ppr_compare", rows,
                       calibration={r["case"]: r["aba_cpu_us"] for r in rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
