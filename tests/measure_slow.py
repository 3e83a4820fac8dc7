"""Measure the suite and write ``tests/slow_tests.txt``: the tests of the slow tier.

Run from the repository root::

    python tests/measure_slow.py            # measure (about two minutes on two cores)
    python tests/measure_slow.py --from LOG # or read a saved `pytest --durations=0` log
    python tests/measure_slow.py --from LOG --keep   # and keep the tests listed already

A test is slow when its setup, call and teardown take 1 s or more together
(``pytest --durations=0``).  Module fixtures are paid by the first test that uses them, so
after the whole suite the fast tier (``-m "not slow"``) is measured again and any test
that became slow there joins the list; this repeats until the fast tier has none.
``tests/conftest.py`` marks every listed test ``slow``; tests may also carry
``@pytest.mark.slow`` themselves.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
LIST = HERE / "slow_tests.txt"
THRESHOLD = 1.0  # seconds of setup + call + teardown
LINE = re.compile(r"^([0-9.]+)s (setup|call|teardown)\s+(\S+)")
HEADER = """\
# The slow tier: tests whose setup + call + teardown take >= 1 s, measured by
# `python tests/measure_slow.py` (pytest --durations=0 on two cores).
# tests/conftest.py marks each one `slow`; `pytest -m "not slow"` is the fast tier.
# A node id without [parameters] marks every parametrisation of the test.
"""


def durations(log: str) -> dict[str, float]:
    """Total seconds per test node id in a ``pytest --durations=0`` log."""
    total: dict[str, float] = collections.defaultdict(float)
    for line in log.splitlines():
        m = LINE.match(line.strip())
        if m:
            total[m.group(3)] += float(m.group(1))
    return dict(total)


def run(marker: str | None) -> str:
    """The durations log of one pytest run (the whole suite, or ``-m marker``)."""
    cmd = [sys.executable, "-m", "pytest", "-q", "-n", "2", "-p", "no:cacheprovider",
           "--durations=0", "--durations-min=0.05", str(HERE)]
    if marker:
        cmd += ["-m", marker]
    with tempfile.TemporaryFile("w+") as out:
        subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, check=False,
                       env={**os.environ, "PYTHONHASHSEED": "0"})
        out.seek(0)
        return out.read()


def read_list() -> set[str]:
    """The node ids now listed in ``tests/slow_tests.txt``."""
    if not LIST.exists():
        return set()
    return {s for s in (ln.strip() for ln in LIST.read_text().splitlines())
            if s and not s.startswith("#")}


def write_list(ids: set[str]) -> None:
    """Write the list atomically (a temporary file renamed over it)."""
    tmp = LIST.with_suffix(".tmp")
    tmp.write_text(HEADER + "".join(f"{i}\n" for i in sorted(ids)))
    os.replace(tmp, LIST)


def main() -> None:
    """Measure (or read a log), then write the list."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="log", type=Path, help="a saved --durations=0 log")
    ap.add_argument("--keep", action="store_true",
                    help="keep the tests listed already (a union of measurements)")
    args = ap.parse_args()
    if args.log:
        slow = {k for k, v in durations(args.log.read_text()).items() if v >= THRESHOLD}
        if args.keep:
            slow |= read_list()
        write_list(slow)
    else:
        slow = {k for k, v in durations(run(None)).items() if v >= THRESHOLD}
        write_list(slow)
        for _ in range(3):  # the fast tier again: fixtures moved to its first test
            more = {k for k, v in durations(run("not slow")).items() if v >= THRESHOLD}
            if not more - slow:
                break
            slow |= more
            write_list(slow)
    print(f"{len(slow)} slow tests written to tests/{LIST.name}")


if __name__ == "__main__":
    main()
