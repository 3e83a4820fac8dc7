"""The held-out table of the README and the benchmark page, generated from a result file.

Reads the JSON result file of ``benchmarks/heldout_arms.py`` (a finished run of the report
half) and writes, between the markers ``<!-- heldout-table:begin -->`` and
``<!-- heldout-table:end -->``, a Markdown table of the default controller against the
best tuned baseline per class of arms (the score ratio, the share of arms at or below
1.0x, the worst arm, the tail error under ±10 % model error) and the checks.  A file
without the markers gets them appended (the README: a section before "## Documentation").

Run::

    python benchmarks/heldout_arms.py --half report --jobs 2 --record
    python benchmarks/heldout_table.py benchmarks/results/heldout_report.json \\
        --write README.md docs/guide/benchmark.md
    python benchmarks/heldout_table.py benchmarks/results/heldout_report.json --check README.md

``--check`` exits with status 1 if a file's table differs from the result file's.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from heldout_arms import read_result  # noqa: E402

BEGIN, END = "<!-- heldout-table:begin -->", "<!-- heldout-table:end -->"
SECTION_BEFORE = "## Documentation"


def _x(v: float) -> str:
    return "—" if not math.isfinite(v) else f"{v:.2f}×"


def _rad(v: float) -> str:
    return "—" if not math.isfinite(v) else f"{v:.2g}"


def table(doc: dict[str, Any], half: str = "report") -> str:
    """The Markdown block (markers included) of one half of a result file."""
    summary = doc["summary"]
    if half not in summary["halves"]:
        raise SystemExit(f"the result file has no {half!r} half; run "
                         f"benchmarks/heldout_arms.py --half {half}")
    h = summary["halves"][half]
    cfg = doc["config"]
    lines = [
        BEGIN,
        f"Held-out arms: {h['arms']} arms the design rules were not chosen on, "
        f"{len(cfg['tasks'])} tasks, {cfg['t_final']:g} s runs, the nominal plant and "
        f"{cfg['plants']} ±10 % plants (`benchmarks/heldout_arms.py`).  Score: the "
        "geometric mean over the tasks of the median ‖e‖₂ over the plants, as a ratio to "
        "the best baseline tuned on that arm; tail: max |e| over the last 20 % of the run, "
        "median over the ±10 % plants [rad].",
        "",
        "| arms | count | default H∞ | tuned H∞ | default ≤ 1.0× | worst arm | "
        "tail, default | tail, best baseline |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for cls, c in h["classes"].items():
        lines.append(f"| {cls} | {c['arms']} | {_x(c['score'])} | {_x(c['tuned'])} | "
                     f"{c['share <= 1']:.0%} | {c['worst arm']} ({_x(c['worst'])}) | "
                     f"{_rad(c['tail'])} | {_rad(c['tail best'])} |")
    lines.append("")
    for name, chk in h["checks"].items():
        lines.append(f"- {'met' if chk['pass'] else '**not met**'}: {name} "
                     f"({chk['value']})")
    lines.append(END)
    return "\n".join(lines) + "\n"


def insert(text: str, block: str) -> str:
    """``text`` with its marked block replaced by ``block`` (or the block added)."""
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        return head + block.rstrip("\n") + rest.split(END, 1)[1]
    if SECTION_BEFORE in text:
        head, rest = text.split(SECTION_BEFORE, 1)
        return head + "## Held-out arms\n\n" + block + "\n" + SECTION_BEFORE + rest
    return text.rstrip("\n") + "\n\n" + block


def main(argv: list[str] | None = None) -> int:
    """Print the table, write it into files (``--write``) or compare (``--check``)."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("result", type=Path, help="result file of benchmarks/heldout_arms.py")
    ap.add_argument("--half", choices=["tune", "report"], default="report")
    ap.add_argument("--write", type=Path, nargs="*", default=[], help="files to update")
    ap.add_argument("--check", type=Path, nargs="*", default=[],
                    help="files whose table must match")
    a = ap.parse_args(argv)
    block = table(read_result(a.result), a.half)
    if not a.write and not a.check:
        print(block, end="")
    from fjr_pin._io import atomic_write_text

    for path in a.write:
        atomic_write_text(path, insert(path.read_text(encoding="utf-8"), block))
        print(f"wrote the table into {path}")
    stale = [p for p in a.check if insert(p.read_text(encoding="utf-8"), block)
             != p.read_text(encoding="utf-8")]
    for p in stale:
        print(f"{p}: the held-out table differs from {a.result}; run "
              f"benchmarks/heldout_table.py {a.result} --write {p}")
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
