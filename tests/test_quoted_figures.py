"""Figures quoted in the README and the docs are the ones a script prints.

``benchmarks/quoted_figures.py`` computes every quoted figure and records its text in
``docs/figures.json``.  The docs pages take the text through a ``{{ name }}``
substitution; the README quotes it literally.  These tests check that

* every figure phrase of the README (``‖e‖∞ = 0.00267 rad`` …) carries a recorded figure,
  so a figure edited by hand fails;
* the docs pages use the substitutions, not copies of the texts, and name only recorded
  figures;
* a fresh run of the script gives the recorded texts (slow: two 10 s simulations).
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIGURES = json.loads((ROOT / "docs" / "figures.json").read_text(encoding="utf-8"))
DOC_PAGES = sorted(p for p in (ROOT / "docs").rglob("*.md")
                   if not {"_build", "_generated", "generated", "auto_examples"}
                   & set(p.relative_to(ROOT / "docs").parts))
#: a metric phrase of the README: a norm of e or Δu, "=", a number
PHRASE = re.compile(r"‖(?:e|Δu|u)‖[∞₂] = ([0-9][0-9.eE+−-]*)")


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "quoted_figures", ROOT / "benchmarks" / "quoted_figures.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def readme_problems(text: str, figures: dict[str, dict[str, object]]) -> list[str]:
    """What is wrong with the README's quoted figures (empty: nothing)."""
    problems = []
    for name, fig in figures.items():
        if "README.md" in fig["quoted_in"]:  # type: ignore[operator]
            phrase = str(fig["phrase"]).format(fig["text"])
            if phrase not in text:
                problems.append(f"README.md must quote {name} as {phrase!r}")
    recorded = {str(fig["text"]) for fig in figures.values()
                if "README.md" in fig["quoted_in"]}  # type: ignore[operator]
    for m in PHRASE.finditer(text):
        if m.group(1).rstrip(".") not in recorded:
            problems.append(f"README.md quotes {m.group(0)!r}, which no script records "
                            "(benchmarks/quoted_figures.py)")
    return problems


def test_every_figure_is_recorded_with_its_script() -> None:
    script = _script()
    assert set(FIGURES) == set(script.QUOTED)
    assert any("README.md" in f["quoted_in"] for f in FIGURES.values())


def test_readme_quotes_the_recorded_figures() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert PHRASE.search(text), "the README quotes no figure: the check would be vacuous"
    assert readme_problems(text, FIGURES) == []


def test_a_figure_edited_by_hand_is_caught() -> None:
    """Changing one digit of a quoted figure (or adding an unrecorded one) fails."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    fig = FIGURES["quickstart_e_linf"]
    old = str(fig["phrase"]).format(fig["text"])
    assert old in text
    edited = text.replace(old, str(fig["phrase"]).format("0.0035"))
    problems = readme_problems(edited, FIGURES)
    assert any("quickstart_e_linf" in p for p in problems)
    assert any("'‖e‖∞ = 0.0035'" in p for p in problems)


def test_docs_pages_use_the_substitutions() -> None:
    used: set[str] = set()
    for page in DOC_PAGES:
        text = page.read_text(encoding="utf-8")
        used |= set(re.findall(r"\{\{\s*(\w+)\s*\}\}", text))
        for name, fig in FIGURES.items():
            phrase = str(fig["phrase"]).format(fig["text"])
            assert phrase not in text, (
                f"{page.relative_to(ROOT)} copies {name} ({phrase!r}); write "
                f"{{{{ {name} }}}} instead, so that it follows docs/figures.json")
    assert used, "no docs page uses a recorded figure"
    assert used - {"version"} <= set(FIGURES), used - set(FIGURES)


@pytest.mark.slow
def test_recorded_figures_match_a_fresh_run() -> None:
    fresh = _script().compute()
    recorded = {name: fig["text"] for name, fig in FIGURES.items()}
    assert fresh == recorded, (
        "a fresh run differs from docs/figures.json: run "
        "`python benchmarks/quoted_figures.py --write` and update README.md")
