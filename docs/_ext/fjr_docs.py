"""Pages generated at build time, so they cannot drift from the code and the data.

* ``_generated/toml_schema.rst``: the experiment-file reference, read from
  :data:`fjr_pin.cli.schema.SCHEMA` (tables, keys, kinds, defaults), the table
  dataclasses' docstrings and the controllers' numpydoc ``Parameters`` sections.
* ``_generated/perf_<benchmark>.md``: the latest recorded measurement of every case of
  every benchmark in ``benchmarks/history.jsonl``, with the machine and date on each table.
* ``_generated/cli_help.md``: ``--help`` of ``fjr-pin`` and of every subcommand.
* ``myst_substitutions``: the figures quoted in the pages (``{{ name }}``), read from
  ``docs/figures.json``, which ``benchmarks/quoted_figures.py`` writes and
  ``tests/test_quoted_figures.py`` checks against a fresh run.
* Extra pages: any ``docs/*.md`` page that no toctree names (a topic page added later)
  is listed in the "More topics" toctree of ``index.md`` (the line ``% more-topics``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Any

from sphinx.application import Sphinx

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
GENERATED = DOCS / "_generated"
HISTORY = ROOT / "benchmarks" / "history.jsonl"
FIGURES = DOCS / "figures.json"

#: Pages of docs/ that the main toctrees name; any other docs/*.md goes under "More topics".
LISTED = {"index", "getting-started", "toml-reference", "theory", "performance", "limitations",
          "api"}


# ------------------------------------------------------------------ TOML reference
def _default_text(default: Any) -> str:
    if default is Ellipsis:
        return "required"
    if default is None:
        return "—"
    if isinstance(default, bool):
        return "``true``" if default else "``false``"
    if isinstance(default, str):
        return f'``"{default}"``'
    return f"``{default!r}``"


def _param_docs(cls: type, section: str = "Parameters") -> dict[str, str]:
    """``{name: description}`` from a numpydoc section of a class's docstring."""
    import warnings

    from numpydoc.docscrape import ClassDoc

    out: dict[str, str] = {}
    with warnings.catch_warnings():  # sections other than Parameters are not read here
        warnings.simplefilter("ignore")
        params = ClassDoc(cls, config={"show_class_members": False})[section]
    for p in params:
        text = " ".join(" ".join(p.desc).split())
        for name in p.name.split(","):
            out[name.strip()] = text
    return out


def _summary(obj: Any) -> str:
    doc = (obj.__doc__ or "").strip()
    return " ".join(doc.split("\n\n")[0].split())


def toml_reference() -> str:
    """The RST text of the experiment-file reference."""
    from fjr_pin.cli import schema
    from fjr_pin.robot.parameters import RobotParameters

    tables = {"robot": schema.RobotTable, "reference": schema.ReferenceTable,
              "plant": schema.PlantTable, "simulation": schema.SimulationTable,
              "sensors": schema.SensorsTable, "output": schema.OutputTable}
    robot_params = {f.name: "" for f in dataclasses.fields(RobotParameters)}
    robot_params.update({k: v for k, v in _param_docs(RobotParameters, "Attributes").items()
                         if k in robot_params})
    robot_params.update(_param_docs(schema.RobotTable, "Attributes"))
    lines: list[str] = []
    for table, keys in schema.SCHEMA.items():
        lines += [f"``[{table}]``", "-" * (len(table) + 6), ""]
        if table in tables:
            summary = _summary(tables[table]).split(": ", 1)[-1]
            lines += [summary[:1].upper() + summary[1:], ""]
        if table == "controller":
            lines += [
                "``type`` selects the controller class; every other key is a keyword "
                "parameter of that class, with the class's default (table below: which "
                "keys each type takes).", ""]
        if table == "reference":
            lines += ["Keys by type: " + "; ".join(
                f'``type = "{t}"``: ' + ", ".join(f"``{k}``" for k in ks)
                for t, ks in schema.REFERENCES.items()) + ".", ""]
        docs: dict[str, str] = {}
        if table == "controller":
            docs["type"] = "The controller: " + ", ".join(
                f"``{t}`` (:class:`{c.__module__}.{c.__name__}`)"
                for t, c in schema.CONTROLLER_CLASSES.items()) + "."
            for cls in schema.CONTROLLER_CLASSES.values():
                for k, v in _param_docs(cls).items():
                    docs.setdefault(k, v)
        elif table == "robot":
            docs = robot_params
        elif table in tables:
            docs = _param_docs(tables[table], "Attributes")
        lines += [".. list-table::", "   :header-rows: 1", "   :widths: 18 27 15 40", "",
                  "   * - key", "     - TOML value", "     - default", "     - meaning"]
        for key, (kind, default) in keys.items():
            if table == "controller" and key != "type":
                default_text = "per type"
            else:
                default_text = _default_text(default)
            lines += [f"   * - ``{key}``", f"     - {kind.text}", f"     - {default_text}",
                      f"     - {_escape_pipes(docs.get(key, '')) or ' '}"]
        lines.append("")
        if table == "controller":
            types = list(schema.CONTROLLERS)
            lines += [".. list-table:: Keys and defaults per controller ``type``",
                      "   :header-rows: 1", "", "   * - key"]
            lines += [f"     - ``{t}``" for t in types]
            all_keys = [k for k in keys if k != "type"]
            for key in all_keys:
                lines.append(f"   * - ``{key}``")
                for t in types:
                    per = schema.CONTROLLERS[t]
                    lines.append("     - " + (_default_text(per[key]) if key in per else " "))
            lines.append("")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ performance tables
TITLES = {
    "hji_scaling": "HJI solver on planar chains (``benchmarks/hji_scaling.py``)",
    "hji_scaling_fit": "HJI solver: exponent of time against unknowns "
                       "(``benchmarks/hji_scaling.py --scaling``)",
    "ppr_compare": "HJB solver against PPR in Octave (``benchmarks/ppr_compare.py``)",
    "cold_start": "Cold start per entry point (``benchmarks/cold_start.py``)",
    "batch_speed": "Simulation speed (``benchmarks/batch_speed.py``)",
    "main_job": "The paper's 1-DOF study (``benchmarks/main_job.py``)",
    "cli_memory": "Memory of ``fjr-pin simulate`` (``benchmarks/cli_memory.py``)",
    "heldout_arms": "Held-out arms (``benchmarks/heldout_arms.py``)",
}
LABELS = {
    "case": "case", "n": "states n", "degree": "degree", "unknowns": "unknowns",
    "solve_cpu_s": "first solve, CPU [s]", "solve_s": "first solve, wall [s]",
    "taylor_s": "Taylor [s]",
    "peak_rss_gib": "peak RSS [GiB]", "ratio_cpu": "solve CPU / pin.aba CPU",
    "aba_cpu_us": "pin.aba CPU [µs]", "aba_us": "pin.aba [µs]", "gamma": "γ",
    "target": "target", "met": "met", "feedback_us": "feedback(x) [µs]",
    "ratio": "wall / pin.aba", "t_final": "t_final [s]", "peak_MB": "peak RSS [MB]",
    "cpu_s": "CPU [s]", "wall_s": "wall [s]", "robot": "robot",
    "growth_MB_per_s": "growth [MB per simulated s]",
    "again_cpu_s": "again, CPU [s]", "first_ratio": "first / again", "sizes": "n",
    "exponent": "exponent p", "fjr_cpu_s": "fjr_pin CPU [s]", "ppr_cpu_s": "PPR CPU [s]",
    "speedup": "PPR / fjr_pin", "fjr_aba": "fjr_pin / pin.aba", "ppr_aba": "PPR / pin.aba",
    "V_agreement": "V, relative difference", "cold_cpu_s": "cold, CPU [s]",
    "warm_cpu_s": "warm, CPU [s]", "compile_cpu_s": "difference, CPU [s]",
    "cold_wall_s": "cold, wall [s]", "warm_wall_s": "warm, wall [s]",
    "cached_kernels": "kernels cached",
}
#: Columns of the benchmarks whose cases share one table (others: one table per case).
COLUMNS = {
    "hji_scaling": ["n", "degree", "gamma", "unknowns", "solve_cpu_s", "again_cpu_s",
                    "first_ratio", "taylor_s", "peak_rss_gib", "ratio_cpu", "feedback_us",
                    "ratio", "target", "met"],
    "hji_scaling_fit": ["sizes", "exponent", "target", "met"],
    "cold_start": ["cold_cpu_s", "warm_cpu_s", "compile_cpu_s", "cold_wall_s", "warm_wall_s",
                   "cached_kernels"],
    "ppr_compare": ["n", "fjr_cpu_s", "ppr_cpu_s", "speedup", "fjr_aba", "ppr_aba",
                    "V_agreement", "target", "met"],
    "main_job": ["wall [s]", "cpu [s]", "aba cpu [µs]", "cpu / aba cpu", "target", "met (cpu)"],
    "cli_memory": ["degree", "wall_s", "cpu_s", "peak_MB", "growth_MB_per_s"],
    "heldout_arms": ["ratio default", "ratio tuned H∞", "best baseline", "tail default [rad]",
                     "tail best [rad]", "share <= 1", "worst arm", "worst ratio",
                     "tail no larger", "tuned H∞", "t_final [s]", "plants"],
}
LABELS.update({"feedback_us": "feedback(x) [µs]", "ratio_cpu": "CPU / pin.aba CPU",
               "cpu / aba cpu": "CPU / pin.aba CPU", "aba cpu [µs]": "pin.aba CPU [µs]",
               "met (cpu)": "met"})

#: Keys that say nothing to a user (bookkeeping of the scripts).
HIDDEN = {"seconds", "top_s", "top_aba_per_unknown_n", "top_ns_per_unknown_n", "start",
          "preload_cpu_s", "status", "error", "html", "plots", "aba before/after [µs]",
          "case"}


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}".replace(",", " ")
    if isinstance(v, float):
        if not math.isfinite(v):
            return "—"
        if v != 0 and (abs(v) >= 1e5 or abs(v) < 1e-3):
            return f"{v:.3g}"
        return f"{v:.4g}"
    return str(v).replace("|", "\\|")


def _machine(m: dict[str, Any]) -> str:
    return f"{m.get('cpus', '?')}-CPU Linux x86_64 machine, Python {m.get('python', '?')}"


def _history() -> list[dict[str, Any]]:
    runs = []
    for line in HISTORY.read_text(encoding="utf-8").splitlines():
        if line.strip():
            runs.append(json.loads(line))
    return runs


def _case_name(row: dict[str, Any]) -> str:
    if "case" in row:
        return str(row["case"])
    if "robot" in row and "t_final" in row:
        return f"{row['robot']}, {row['t_final']:g} s simulated"
    return ", ".join(f"{k} = {row[k]}" for k in sorted(row) if isinstance(row[k], str))


def performance_tables() -> dict[str, str]:
    """``{benchmark: markdown}``: the latest run of every case, machine and date above it."""
    latest: dict[str, dict[str, tuple[dict[str, Any], dict[str, Any]]]] = {}
    for run in _history():
        for row in run["rows"]:
            latest.setdefault(run["benchmark"], {})[_case_name(row)] = (run, row)
    out: dict[str, str] = {}
    for bench, cases in latest.items():
        if bench in COLUMNS:
            out[bench] = _wide_table(cases, COLUMNS[bench])
            continue
        # group the cases by the run they come from: one table per run (date, machine)
        by_run: dict[str, list[tuple[str, dict[str, Any], dict[str, Any]]]] = {}
        for name, (run, row) in cases.items():
            by_run.setdefault(run["utc"], []).append((name, run, row))
        parts = []
        for utc, items in sorted(by_run.items()):
            run = items[0][1]
            stamp = (f"*Measured {utc[:10]} {utc[11:16]} UTC on a "
                     f"{_machine(run['machine'])}.*")
            keys: list[str] = []
            for _, _, row in items:
                keys += [k for k in row if k not in keys and k not in HIDDEN
                         and "load" not in k.lower() and row[k] is not None]
            same = all(set(k for k in row if k in keys) == set(keys) for _, _, row in items)
            if same and len(keys) <= 9:
                head = ["case", *[LABELS.get(k, k) for k in keys]]
                rows = [[name, *[_fmt(row[k]) for k in keys]] for name, _, row in items]
                parts.append(stamp + "\n\n" + _md_table(head, rows))
            else:
                for name, _, row in items:
                    rows = [[LABELS.get(k, k), _fmt(row[k])] for k in keys if k in row]
                    parts.append(f"{stamp}\n\n**{name}**\n\n"
                                 + _md_table(["quantity", "value"], rows))
        out[bench] = "\n\n".join(parts) + "\n"
    return out


def _wide_table(cases: dict[str, tuple[dict[str, Any], dict[str, Any]]],
                columns: list[str]) -> str:
    """One table: a row per case, its measurement date in the last column."""
    machines = sorted({_machine(run["machine"]) for run, _ in cases.values()})
    head = ["case", *[LABELS.get(k, k) for k in columns], "measured (UTC)"]
    rows = [[name, *[_fmt(row[k]) if k in row else "" for k in columns],
             f"{run['utc'][:10]} {run['utc'][11:16]}"]
            for name, (run, row) in cases.items()]
    return f"*Machine: {'; '.join(machines)}.*\n\n" + _md_table(head, rows) + "\n"


def _md_table(head: list[str], rows: list[list[str]]) -> str:
    esc = [h.replace("|", "\\|") for h in head]
    lines = ["| " + " | ".join(esc) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------ command-line help
def cli_help() -> str:
    """Markdown: ``fjr-pin --help`` and the ``--help`` of every subcommand."""
    import argparse
    import os

    from fjr_pin.cli import get_argument_parser

    os.environ["COLUMNS"] = "88"  # argparse wraps to the terminal width: fix it
    parser = get_argument_parser()
    parts = ["### `fjr-pin`", "", "```text", parser.format_help().rstrip(), "```", ""]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                parts += [f"### `fjr-pin {name}`", "", "```text", sub.format_help().rstrip(),
                          "```", ""]
    return "\n".join(parts) + "\n"


# ------------------------------------------------------------------ docstrings
#: Section titles numpydoc knows; any other "Title / -----" section is moved into Notes
#: (numpydoc would otherwise drop it with a warning).
_KNOWN = {"Parameters", "Returns", "Yields", "Receives", "Raises", "Warns", "Other Parameters",
          "Attributes", "Methods", "See Also", "Notes", "Warnings", "References",
          "Examples", "Summary", "Extended Summary"}
_CODE = re.compile(r"(``.*?``|`[^`]*`)")


def _escape_pipes(line: str) -> str:
    """``|x|`` is an absolute value in these docstrings, not an RST substitution."""
    stripped = line.lstrip()
    table_row = stripped.startswith("+") or (stripped.startswith("|")
                                             and stripped.rstrip().endswith("|"))
    if table_row or "|" not in line:  # tables keep their bars
        return line
    parts = _CODE.split(line)
    return "".join(p if i % 2 else p.replace("|", "\\|") for i, p in enumerate(parts))


def _sections_to_notes(lines: list[str]) -> list[str]:
    heads = [i for i in range(len(lines) - 1)
             if lines[i].strip() and set(lines[i + 1].strip()) == {"-"}
             and len(lines[i + 1].strip()) >= 3]
    unknown = [i for i in heads if lines[i].strip().title() not in {k.title() for k in _KNOWN}]
    if not unknown:
        return lines
    bounds = heads + [len(lines)]
    moved: list[str] = []
    drop: set[int] = set()
    for i in unknown:
        end = bounds[bounds.index(i) + 1]
        moved += ["", f".. rubric:: {lines[i].strip()}", "", *lines[i + 2:end]]
        drop.update(range(i, end))
    kept = [line for k, line in enumerate(lines) if k not in drop]
    notes = next((k for k in range(len(kept) - 1) if kept[k].strip() == "Notes"
                  and set(kept[k + 1].strip()) == {"-"}), None)
    if notes is None:
        return [*kept, "", "Notes", "-----", *moved]
    later = [k for k in range(notes + 2, len(kept) - 1)
             if kept[k].strip() and set(kept[k + 1].strip()) == {"-"}]
    at = later[0] if later else len(kept)
    return kept[:at] + moved + [""] + kept[at:]


def _process_docstring(app: Sphinx, what: str, name: str, obj: Any, options: Any,
                       lines: list[str]) -> None:
    lines[:] = [_escape_pipes(line) for line in _sections_to_notes(lines)]


def _skip_member(app: Sphinx, what: str, name: str, obj: Any, skip: bool,
                 options: Any) -> bool | None:
    import types
    import typing

    import fjr_pin

    if isinstance(obj, types.GenericAlias) or typing.get_origin(obj) is not None:
        return True  # type aliases: no page of their own
    if what == "module" and name in fjr_pin.__all__ and getattr(fjr_pin, name, None) is obj:
        return True  # documented once, at the top level (api.rst)
    return None


# ------------------------------------------------------------------ hooks
def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")  # unchanged files keep their mtime


def _generate(app: Sphinx) -> None:
    _write(GENERATED / "toml_schema.rst", toml_reference())
    _write(GENERATED / "cli_help.md", cli_help())
    tables = performance_tables()
    for bench in TITLES:  # a page may include a benchmark that has no recorded run
        tables.setdefault(bench, f"*No recorded run: `python benchmarks/{bench}.py "
                                 "--record` records one.*\n")
    for bench, text in tables.items():
        _write(GENERATED / f"perf_{bench}.md", text)


def _substitutions(app: Sphinx, config: Any) -> None:
    figures = json.loads(FIGURES.read_text(encoding="utf-8"))
    import fjr_pin

    config.myst_substitutions = {k: v["text"] for k, v in figures.items()}
    config.myst_substitutions["version"] = fjr_pin.__version__


def _more_topics(app: Sphinx, docname: str, source: list[str]) -> None:
    if docname != "index":
        return
    extra = sorted(p.stem for p in DOCS.glob("*.md") if p.stem not in LISTED)
    if extra:
        block = "```{toctree}\n:caption: More topics\n:maxdepth: 1\n\n" + "\n".join(extra)
        block += "\n```"
    else:
        block = ""
    source[0] = re.sub(r"^% more-topics$", block, source[0], flags=re.M)


def setup(app: Sphinx) -> dict[str, Any]:
    """Register the hooks."""
    app.connect("config-inited", _substitutions)
    app.connect("builder-inited", _generate)
    app.connect("source-read", _more_topics)
    app.connect("autodoc-process-docstring", _process_docstring, priority=400)
    app.connect("autodoc-skip-member", _skip_member)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
