"""The documentation's code runs as written.

* Every ```python block of the Markdown pages in docs/ runs on its own in a fresh
  interpreter (excerpts are written as ```{code-block} python and are not run), from a
  temporary folder that links the repository's ``urdf/``, ``experiments/`` and
  ``examples/``; a failure names the page and the line.
* The experiment file shown in the TOML reference is accepted by the experiment loader.
* Every ``fjr-pin`` line of the command-line page parses.

The Sphinx build itself (warnings as errors, the gallery executed) is run by CI:
``python -m sphinx -W --keep-going -b html docs docs/_build/html``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from test_readme import blocks, command_lines, to_argv

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
SKIP = {"_build", "_generated", "generated", "auto_examples"}
PAGES = sorted(p for p in DOCS.rglob("*.md") if not SKIP & set(p.relative_to(DOCS).parts))
CASES = [(p, b) for p in PAGES for b in blocks(p.read_text(encoding="utf-8"))
         if b.lang == "python"]


def _workdir(tmp: Path) -> Path:
    for name in ("urdf", "experiments", "examples"):
        (tmp / name).symlink_to(ROOT / name, target_is_directory=True)
    return tmp


def test_pages_have_blocks() -> None:
    assert len(PAGES) >= 8
    assert len(CASES) >= 8


@pytest.mark.slow
@pytest.mark.parametrize(("page", "block"), CASES,
                         ids=[f"{p.relative_to(DOCS)}:{b.line}" for p, b in CASES])
def test_python_block_runs(page: Path, block: object, tmp_path: Path) -> None:
    line, code = block.line, block.code  # type: ignore[attr-defined]
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", "\n" * line + code],
                          cwd=_workdir(tmp_path), env=env, capture_output=True, text=True,
                          timeout=300, check=False)
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-12:])
        pytest.fail(f"docs/{page.relative_to(DOCS)} line {line}: the ```python block fails "
                    f"(exit {proc.returncode}):\n{tail}", pytrace=False)


def test_toml_reference_example_is_accepted(tmp_path: Path) -> None:
    from fjr_pin.cli.experiment import load_experiment

    text = (DOCS / "toml-reference.rst").read_text(encoding="utf-8")
    m = re.search(r"\.\. code-block:: toml\n\n((?:   .*\n|\n)+)", text)
    assert m, "the TOML reference shows no example file"
    body = "\n".join(line[3:] for line in m.group(1).splitlines())
    path = tmp_path / "minimal.toml"
    path.write_text(body, encoding="utf-8")
    exp = load_experiment(path)
    assert exp.config["robot"]["name"] == "spong_1dof"
    assert exp.config["simulation"]["x0_offset"] == [0.1, 0.0, 0.0, 0.0]


def test_cli_page_commands_parse() -> None:
    from fjr_pin.cli import get_argument_parser

    lines = command_lines((DOCS / "guide" / "cli.md").read_text(encoding="utf-8"))
    assert len(lines) >= 6
    for line, command in lines:
        try:
            get_argument_parser().parse_args(to_argv(command, quick=False))
        except SystemExit:
            pytest.fail(f"docs/guide/cli.md line {line}: `{command}` does not parse",
                        pytrace=False)
