"""Every figure the README and the documentation quote, computed afresh and printed.

    python benchmarks/quoted_figures.py            # print them
    python benchmarks/quoted_figures.py --write    # and record them in docs/figures.json

``docs/figures.json`` holds, for each figure, its text as quoted and the files that quote
it.  The documentation pages use the text through a substitution (``{{ name }}``), so
they cannot drift; the README quotes it literally, and ``tests/test_quoted_figures.py``
checks both that the README carries exactly the recorded text and that a fresh run gives
the recorded text.  Long runs are not quoted here: the performance page reads their
recorded output from ``benchmarks/history.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures.json"

#: name -> (files that quote it literally, the phrase around it in those files)
QUOTED: dict[str, tuple[tuple[str, ...], str]] = {
    "quickstart_e_linf": (("README.md",), "‖e‖∞ = {} rad"),
    "quickstart_e_l2": (("README.md",), "‖e‖₂ = {} rad·s^½"),
    "quickstart_paper_e_linf": ((), "‖e‖∞ = {} rad"),
    "quickstart_paper_e_l2": ((), "‖e‖₂ = {} rad·s^½"),
}


def sig3(x: float) -> str:
    """Three significant digits, as the pages quote them."""
    return f"{x:.3g}"


def quickstart(penalty: str = "auto") -> dict[str, float]:
    """The README's ten lines (examples/quickstart_2dof.py), without saving the folder."""
    import fjr_pin as fp

    robot = fp.load_robot("yang_fu_2dof")
    ref = fp.Sinusoid([-0.5, -0.4], 1.0, offset=[1.0, 1.2])
    ctrl = fp.HinfTrackingController(robot, ref, gamma="auto", degree=3, penalty=penalty)
    plant = robot.perturbed(relative=0.1, seed=0)
    result = fp.simulate(plant, ctrl, 10.0, options=fp.SimulationOptions(torque_limit=50.0))
    return {k: float(v) for k, v in result.metrics.items()}


def compute() -> dict[str, str]:
    """``{name: text}`` of every quoted figure, from fresh runs."""
    auto = quickstart("auto")
    paper = quickstart("paper")
    return {
        "quickstart_e_linf": sig3(auto["e_linf"]),
        "quickstart_e_l2": sig3(auto["e_l2"]),
        "quickstart_paper_e_linf": sig3(paper["e_linf"]),
        "quickstart_paper_e_l2": sig3(paper["e_l2"]),
    }


def record(texts: dict[str, str]) -> dict[str, Any]:
    """The content of docs/figures.json for these texts."""
    return {
        name: {"text": texts[name], "quoted_in": list(files), "phrase": phrase,
               "script": "benchmarks/quoted_figures.py"}
        for name, (files, phrase) in QUOTED.items()
    }


def write_atomically(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="record them in docs/figures.json")
    args = ap.parse_args(argv)
    texts = compute()
    for name, text in texts.items():
        print(f"{name:28s} {text}")
    if args.write:
        write_atomically(FIGURES, json.dumps(record(texts), indent=2, ensure_ascii=False)
                         + "\n")
        print(f"wrote {FIGURES.relative_to(ROOT)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
