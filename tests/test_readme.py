"""README.md runs as written: every ```python block, and every `fjr-pin` command line.

* Each ```python block is run on its own, in a fresh interpreter, in a temporary folder
  that holds links to the repository's ``urdf/``, ``experiments/`` and ``examples/`` (so
  relative paths work as from the repository root, and files a block writes stay out of
  the repository).  A block must therefore be complete: its own imports and variables.
  A failure names the block's line in README.md.
* Every `fjr-pin ...` line of a ```bash block is parsed by the real argument parser and
  run in order in one temporary folder (later lines use the files earlier ones wrote),
  with quick settings: ``--t-final`` at most 0.3 s, ``view`` with ``--no-block`` on a
  free port, optional ``[...]`` parts included, placeholders (DIR, EXPERIMENT.toml)
  replaced.  ``reproduce`` lines are checked to be run with ``--quick`` by
  ``tests/test_studies.py`` (a full study takes minutes).  Inline `fjr-pin ... --option`
  code spans in the prose must at least parse.
"""

from __future__ import annotations

import os
import re
import shlex
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
LINKED = ("urdf", "experiments", "examples", "docs")


@dataclass(frozen=True)
class Block:
    lang: str
    line: int  # 1-based line of the opening fence
    code: str


def blocks(text: str) -> list[Block]:
    """Fenced code blocks of a Markdown text, with the line of their opening fence."""
    out: list[Block] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"^```(\S*)", lines[i])  # ```python, or ```{code-block} python
        if not m:
            i += 1
            continue
        start, body = i, []
        i += 1
        while i < len(lines) and not lines[i].startswith("```"):
            body.append(lines[i])
            i += 1
        out.append(Block(m.group(1), start + 1, "\n".join(body) + "\n"))
        i += 1
    return out


README_BLOCKS = blocks(README.read_text(encoding="utf-8"))
PY_BLOCKS = [b for b in README_BLOCKS if b.lang == "python"]


def _workdir(tmp: Path) -> Path:
    for name in LINKED:
        if (ROOT / name).exists():
            (tmp / name).symlink_to(ROOT / name, target_is_directory=True)
    return tmp


def test_blocks_are_found() -> None:
    """The parser sees the README's blocks (a test over zero blocks would pass vacuously)."""
    assert len(PY_BLOCKS) >= 3
    assert any(b.lang == "bash" and "fjr-pin" in b.code for b in README_BLOCKS)


@pytest.mark.parametrize("block", PY_BLOCKS, ids=[f"line{b.line}" for b in PY_BLOCKS])
def test_python_block_runs_as_written(block: Block, tmp_path: Path) -> None:
    """The block runs in a fresh interpreter with exit status 0."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               MPLBACKEND="Agg")
    proc = subprocess.run(
        # blank lines before the code: traceback line numbers are README.md line numbers
        [sys.executable, "-c", "\n" * block.line + block.code], cwd=_workdir(tmp_path), env=env,
        capture_output=True, text=True, timeout=300, check=False,
    )
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-12:])
        pytest.fail(
            f"README.md line {block.line}: the ```python block fails (exit "
            f"{proc.returncode}); it must run as written, on its own:\n{tail}",
            pytrace=False,
        )


# ------------------------------------------------------------------ command lines
def command_lines(text: str) -> list[tuple[int, str]]:
    """(README line, command) of every `fjr-pin ...` in a ```bash block: continuation
    lines joined, comments dropped, the part after `&&` taken."""
    out: list[tuple[int, str]] = []
    for b in blocks(text):
        if b.lang != "bash":
            continue
        lines = b.code.splitlines()
        k = 0
        while k < len(lines):
            first = k
            line = lines[k]
            while line.rstrip().endswith("\\") and k + 1 < len(lines):
                k += 1
                line = line.rstrip()[:-1] + " " + lines[k].strip()
            k += 1
            line = line.split(" #", 1)[0].strip()
            for part in line.split("&&"):
                part = part.strip()
                if part.startswith("fjr-pin"):
                    out.append((b.line + 1 + first, part))
    return out


def inline_commands(text: str) -> list[tuple[int, str]]:
    """(README line, command) of inline `fjr-pin ...` code spans in the prose."""
    out = []
    in_block = False
    for i, line in enumerate(text.splitlines(), 1):
        if line.startswith("```"):
            in_block = not in_block
            continue
        if not in_block:
            out += [(i, m) for m in re.findall(r"`(fjr-pin [^`]*)`", line)]
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


PLACEHOLDERS = {
    "EXPERIMENT.toml": "experiments/paper_1dof_table1.toml",
    "RESULT_DIR": "out/sim",
    "DIR": "out/readme",
    "ROBOT": "spong_1dof",
    "DESIGN": "d.npz",
    "FILE.npz": "d.npz",
}


def to_argv(command: str, *, quick: bool) -> list[str]:
    """The argv of a README command: optional ``[...]`` kept, ``A | B`` alternatives
    reduced to the first, placeholders replaced; ``quick`` shortens the run."""
    text = re.sub(r"\[([^\]]*)\]", r"\1", command)
    words = shlex.split(text)[1:]
    argv = [PLACEHOLDERS.get(w, w) for w in words]
    if not quick:
        return argv
    for i, w in enumerate(argv[:-1]):
        if w == "--t-final":
            argv[i + 1] = str(min(float(argv[i + 1]), 0.3))
        if w == "--port":
            argv[i + 1] = str(_free_port())
    if argv and argv[0] == "view" and "--no-block" not in argv:
        argv.append("--no-block")
    return argv


CLI_LINES = command_lines(README.read_text(encoding="utf-8"))
# inline spans that are whole commands (with options), not mentions of a subcommand such
# as `fjr-pin simulate` or `fjr-pin reproduce suite`
INLINE = [(n, c) for n, c in inline_commands(README.read_text(encoding="utf-8"))
          if " --" in c and "…" not in c and "..." not in c]


def test_command_lines_are_found() -> None:
    kinds = {to_argv(c, quick=False)[0] for _, c in CLI_LINES}
    assert {"robots", "design", "simulate", "run", "view", "reproduce"} <= kinds


@pytest.mark.parametrize(("line", "command"), CLI_LINES + INLINE,
                         ids=[f"line{n}" for n, _ in CLI_LINES + INLINE])
def test_command_line_parses(line: int, command: str) -> None:
    """Every command shown (blocks and prose) is accepted by the argument parser."""
    from fjr_pin.cli import get_argument_parser
    from fjr_pin.exceptions import CommandLineError

    argv = to_argv(command, quick=False)
    try:
        get_argument_parser().parse_args(argv)
    except (SystemExit, CommandLineError):
        pytest.fail(f"README.md line {line}: `{command}` does not parse", pytrace=False)


def test_command_lines_run_in_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """The ```bash lines run one after the other (exit 0), with quick settings;
    `reproduce` is left to tests/test_studies.py, which must run the same study quick."""
    from fjr_pin.cli import close_viewers, main

    monkeypatch.chdir(_workdir(tmp_path))
    studies_test = (ROOT / "tests" / "test_studies.py").read_text(encoding="utf-8")
    ran = 0
    try:
        for line, command in CLI_LINES:
            argv = to_argv(command, quick=True)
            if argv[0] == "reproduce":
                assert argv[1] in studies_test and '"--quick"' in studies_test, (
                    f"README.md line {line}: `{command}` is not run (quick) by test_studies.py"
                )
                continue
            status = main([*argv, "--quiet"] if argv[0] != "robots" else argv)
            err = capsys.readouterr().err
            assert status == 0, f"README.md line {line}: `{command}` exits {status}: {err}"
            ran += 1
    finally:
        close_viewers()
    assert ran >= 5
