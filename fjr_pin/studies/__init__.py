"""The paper's studies, reproduced, and the tracking benchmark suite.

The studies: ``fjr-pin reproduce paper-1dof | paper-2dof --out DIR``,
and the suite (``fjr-pin reproduce suite``, :mod:`.suite`).

Each study writes ``report.md`` (our numbers beside the paper's, the caveats of the reading
notes, and a verdict with numbers for each of the paper's six claims), CSV tables, PNG
plots and a meshcat ``animation.html``.

Common setup (stated in every report): 1 kHz zero-order-hold control with the
interval-average feedforward, the adaptive Dormand–Prince integrator of
:func:`fjr_pin.sim.simulate` (rtol 1e-8), penalty z = [x; u] unless stated, and
``gamma = 2·γ*`` ("auto") because the paper does not give γ.

The paper's claims (reading notes) and the rule used to judge each:

Any two measurements that differ by less than 1 % are a tie (:mod:`.verdicts`); a claim
that rests on a tie is reported as "tie — not reproduced", never as "holds".

1. NL H∞ tracks as well or better with less effort than linear H∞ — holds if, from the
   same small initial error, ‖e‖₂(NL) is lower or tied and ‖Δu‖₂(NL) is lower beyond the
   tie band; a tied effort is "tie — not reproduced".
2. Larger domain of attraction; from x0 = 0 the linear design goes unstable — holds if
   the NL radius along the x0 = 0 direction exceeds the linear one for most γ on the grid
   and the linear design fails from x0 = 0 for some γ where NL converges.
3. Heavier output weights settle faster at the cost of effort, and need a higher γ —
   holds if the weighted design settles faster, with more effort, and has a larger γ*.
4. Nonlinear weights lower the peak effort — holds if ‖u‖∞ with the polynomial weight
   is below that of the linear weight with the same first-order coefficient.
5. With ±10 % parameter error tracking degrades only slightly — holds if the worst
   ‖e‖₂ over the corners and the Monte Carlo is within 2× that of the nominal run under
   identical conditions (same design, start and reference).  Judged for the paper's
   weighted design (Table II), and reported for the default design too.
6. Much less effort than composite PID and composite H∞ — holds if the total effort
   ‖u‖₂(NL) is at most half of each composite controller's, the composite controllers
   tuned by the fair protocol of :mod:`fjr_pin.control.tuning` on the same actuators.  A
   composite controller that does not track (tail ‖e‖∞ above 10 % of the reference
   amplitude, or a failed run) is reported as such and not counted as a win.
"""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fjr_pin._io import atomic_write_text, result_folder
from fjr_pin.exceptions import ParameterError
from fjr_pin.studies.arm import arm_study
from fjr_pin.studies.common import StudyOptions
from fjr_pin.studies.paper_1dof import paper_1dof
from fjr_pin.studies.paper_2dof import paper_2dof
from fjr_pin.studies.suite import suite_study

__all__ = ["DONE", "STUDIES", "StudyOptions", "arm_study", "paper_1dof", "paper_2dof",
           "run_study", "study_done", "suite_study"]

#: the completion marker of a study folder, written last by :func:`run_study`
DONE = "DONE.json"

STUDIES: dict[str, Callable[..., Path]] = {
    "paper-1dof": paper_1dof,
    "paper-2dof": paper_2dof,
    "ur5": arm_study,
    "suite": suite_study,
}


def run_study(name: str, out_dir: str | Path, *, quick: bool = False,
              progress: bool | None = None) -> Path:
    """Run a study by name (``paper-1dof``, ``paper-2dof``, ``ur5``, ``suite``).

    The study folder ``out_dir`` is written like a result folder
    (:func:`fjr_pin._io.result_folder`): it must be new, empty, or the folder of an
    earlier study; the files are written into a hidden staging folder and moved into
    place at the end, only files of the earlier study are replaced, any other file is
    kept, and an interrupted run leaves the earlier study as it was.  Returns the path
    of the study's report.
    """
    if name not in STUDIES:
        raise ParameterError(f"unknown study {name!r}; choose one of {sorted(STUDIES)}")
    base = StudyOptions.quick() if quick else StudyOptions()
    opt = StudyOptions(**{**base.__dict__, "progress": progress})
    with result_folder(out_dir, "out") as stage:
        t0, c0 = time.perf_counter(), time.process_time()
        path = Path(STUDIES[name](stage, options=opt))
        files = {f.name: f.stat().st_size for f in sorted(stage.iterdir())
                 if f.is_file() and f.name != DONE and not f.name.startswith(".")}
        record = {"study": name, "quick": bool(quick), "version": _version(),
                  "commit": _commit(), "wall_time_s": round(time.perf_counter() - t0, 3),
                  "cpu_time_s": round(time.process_time() - c0, 3), "files": files}
        atomic_write_text(stage / DONE, json.dumps(record, indent=2) + "\n")
    return Path(out_dir) / path.relative_to(stage) if path.is_relative_to(stage) else path


def study_done(out_dir: str | Path) -> dict[str, Any] | None:
    """The completion record of a study folder, or None if its run did not finish.

    :func:`run_study` writes ``DONE.json`` as the last file of the study (study, quick,
    package version and commit, wall and CPU time [s], every file with its size in
    bytes).  None: no marker, an unreadable one, or a listed file
    missing or of another size (the folder was changed after the run).
    """
    try:
        rec = json.loads((Path(out_dir) / DONE).read_text(encoding="utf-8"))
        files = dict(rec["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    for fname, size in files.items():
        f = Path(out_dir) / str(fname)
        if not f.is_file() or f.stat().st_size != size:
            return None
    return dict(rec)


def _version() -> str:
    from fjr_pin import __version__

    return str(__version__)


def _commit() -> str | None:
    """The git commit of the package's checkout (None outside one or without git)."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent,
                             capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    text = out.stdout.strip()
    return text if out.returncode == 0 and len(text) == 40 else None

