"""Every option of every `fjr-pin` subcommand against bad values.

The rule (issue "what a newcomer meets"): whatever the value, the command exits with a
status in {0, 1, 2} and never with an internal error or argparse's usage block; a refused
value (status 2) is one line on stderr that names the option (`--stiffness`), not the
Python parameter (`stiffness`).  :func:`test_the_table_covers_every_option` keeps the
table complete when options are added.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from fjr_pin.cli import close_viewers, get_argument_parser, main

ROOT = Path(__file__).resolve().parents[1]
TOML = str(ROOT / "experiments" / "paper_1dof_table1.toml")

DESIGN = ["design", "spong_1dof", "--quiet"]
SIM = ["simulate", "spong_1dof", "--reference", "sin:0.1:1", "--t-final", "0.05",
       "--quiet", "--no-animation"]
BAD_NUMBERS = ["abc", "nan", "inf", "-inf", ""]

# (command prefix, option, bad value, status, text the message must contain)
# status 2 = refused; "any" = accepted or refused, but never an internal error
CASES: list[tuple[list[str], str, str, object, str]] = []


def case(prefix: list[str], option: str, values: list[str], status: object = 2,
         match: str | None = None) -> None:
    for v in values:
        CASES.append((prefix, option, v, status, match if match is not None else option))


for opt in ("--stiffness", "--motor-inertia", "--input-weight"):
    case(DESIGN, opt, [*BAD_NUMBERS, "0", "-1", "1,,2", "=-1,3"])
case(DESIGN, "--stiffness", ["1e308", "1e-300"], 2, "`--stiffness` of joint 'joint1' is .* outside")
case(DESIGN, "--motor-inertia", ["1e-300"], 2, "overflows")
case(DESIGN, "--input-weight", ["1e-308"], 2, "overflows")
case(DESIGN, "--gamma", ["abc", "nan", "inf", "-1", "0", ""])
case([*DESIGN, "--penalty", "paper"], "--gamma", ["0.5"], 2, r"γ\* = 1\.45.*`--gamma auto`")
case(DESIGN, "--control-period", [*BAD_NUMBERS, "0", "-1e-3"])
case(DESIGN, "--time-limit", ["abc", "nan", "-inf", "", "0", "-5"])
case(DESIGN, "--time-limit", ["inf"], 0)
case(DESIGN, "--time-limit", ["1e-9"], 2,
     r"more than the 1e-09 s allowed; .* raise `--time-limit`$")
case(DESIGN, "--penalty", ["bogus", "", "Auto"])
case(DESIGN, "--gamma", ["1e308"], 0)
case(DESIGN, "--gamma-factor", [*BAD_NUMBERS, "1", "0.5", "-2"])
case(DESIGN, "--gamma-factor", ["1e308"], 0)
case(DESIGN, "--degree", ["abc", "2.5", "0", "-1", "", "nan"])
case(DESIGN, "--degree", ["14"], 0)  # exact Taylor coefficients at every degree
case(DESIGN, "--degree", ["1000000000", str(10**30)], 2, r"`--degree` must be .*<= 64")
case(DESIGN, "--q", [*BAD_NUMBERS, "0,0"])
case(DESIGN, "--weights", [*BAD_NUMBERS, "-1,1,1,1", "1,1", "1e308,1,1,1"])
case(DESIGN, "--out", [""])
case(["design", "--quiet"], "robot", ["no_such_robot", "", "{foreign}"], 2,
     "unknown robot|does not exist|no URDF|not a")
case(["reproduce", "paper-1dof", "--quick"], "--out", [""])
case(["reproduce"], "study", ["paper-3dof", ""], 2, "invalid choice")

case(SIM + ["--out", "{out}"], "--reference",
     ["", "sin", "sin:a:1", "sin:nan:1", "sin:1:inf", "p2p:0:1:0", "p2p:0:1:-1",
      "p2p:0:1:1,2", "cos:1:1", "sin:1,2:1"])
case(SIM[:5] + ["--quiet", "--out", "{out}"], "--t-final", [*BAD_NUMBERS, "0", "-1"])
case(SIM[:5] + ["--quiet", "--no-animation", "--out", "{out}"], "--t-final", ["1e9"], 2,
     "--t-final")
case(SIM + ["--out", "{out}"], "--controller", ["pid", ""], 2, "invalid choice")
case(SIM + ["--out", "{out}"], "--plant-error", [*BAD_NUMBERS, "-0.1", "1", "5"])
case(SIM + ["--out", "{out}"], "--seed", ["abc", "-1", "1.5", ""])
case(SIM + ["--out", "{out}"], "--robot", ["", "ur5"])
for opt in ("--stiffness", "--motor-inertia"):
    case(SIM + ["--out", "{out}"], opt, [*BAD_NUMBERS, "0", "-1"])
case(SIM + ["--out", "{out}"], "--gamma", ["abc", "0", "-1", "nan"])
case(SIM + ["--out", "{out}"], "--gamma", ["0.5"], 2, "--gamma auto")
case(SIM + ["--out", "{out}", "--controller", "motor-pd"], "--gamma", ["3"])
case(SIM + ["--out", "{out}"], "--degree", ["0", "abc", "2.5"])
case(SIM + ["--out", "{out}"], "--degree", ["14"], 0)
case(SIM + ["--out", "{out}", "--controller", "composite-pid"], "--degree", ["3"])
case(SIM + ["--out", "{out}"], "--control-period", [*BAD_NUMBERS, "0", "-1e-3"])
case(SIM + ["--out", "{out}"], "--control-period", ["1e-12"], 2, "--control-period")
case(SIM + ["--out", "{out}"], "--control-period", ["10"], "any")
case(SIM + ["--out", "{out}"], "--torque-limit", ["abc", "nan", "0", "-1", ""])
case(SIM + ["--out", "{out}"], "--torque-limit", ["inf"], 0)
case(SIM + ["--out", "{out}"], "--torque-limit", ["1e-300", "1e300"], 2,
     "`--torque-limit` of joint '.*' is .* outside")
case(SIM + ["--out", "{out}"], "--x0-offset", [*BAD_NUMBERS, "0,0"])
case(SIM + ["--out", "{out}"], "--x0-offset", ["1e308,0,0,0"], "any")
case(SIM, "--out", ["", "{file}", "{foreign}"])
case(SIM + ["--out", "{out}"], "--sensors", ["", "q,bogus", "nothing"])
case(SIM + ["--out", "{out}", "--sensors", "q,theta"], "--noise", [*BAD_NUMBERS, "-1"])
case(SIM + ["--out", "{out}"], "--noise", ["1e-3"], 2, "needs --sensors")
case(SIM + ["--out", "{out}", "--sensors", "q,theta"], "--resolution",
     [*BAD_NUMBERS, "0", "-5"])
case(SIM + ["--out", "{out}", "--sensors", "q,theta"], "--observer", ["kalman", ""], 2,
     "invalid choice")

case(["run", TOML, "--quiet"], "--t-final", [*BAD_NUMBERS, "0", "-1"])
case(["run", TOML, "--quiet"], "--out", ["", "{file}", "{foreign}"])
case(["run"], "EXPERIMENT.toml", ["no_such.toml"], 2, "does not exist")
case(["view", "{foreign}", "--no-block"], "--port", ["abc", "0", "-1", "65536", "1.5"])
case(["view", "{foreign}", "--no-block"], "--t-final", [*BAD_NUMBERS, "0"])
case(["view", "--no-block"], "RESULT_DIR|EXPERIMENT.toml", ["{foreign}"], 2, "marker")
case(["view", "--no-block"], "RESULT_DIR|EXPERIMENT.toml", ["no_such_dir"], 2,
     "does not exist")
case(["view", "{foreign}", "--no-block"], "--host", ["", "no such host!", "example.org"])
case(["view", "{foreign}", "--no-block"], "--ghosts", ["outline", ""])


def _argv(prefix: list[str], option: str, value: str, tmp: Path) -> list[str]:
    sub = {"{out}": str(tmp / "out"), "{file}": str(tmp / "a_file"),
           "{foreign}": str(tmp / "foreign")}
    (tmp / "a_file").write_text("x")
    (tmp / "foreign").mkdir(exist_ok=True)
    (tmp / "foreign" / "notes.txt").write_text("mine")
    words = [sub.get(w, w) for w in prefix]
    value = sub.get(value, value)
    if option.startswith("--"):
        tail = [f"{option}{value}"] if value.startswith("=") else [option, value]
    else:
        tail = [value]
    return words + tail


@pytest.mark.parametrize(("prefix", "option", "value", "status", "match"), CASES,
                         ids=[f"{c[0][0]}{c[1]}={c[2]!r}" for c in CASES])
def test_bad_values_are_one_line_naming_the_option(prefix, option, value, status, match,  # type: ignore[no-untyped-def]
                                                   tmp_path, capsys) -> None:
    argv = _argv(prefix, option, value, tmp_path)
    try:
        code = main(argv)
    finally:
        close_viewers()
    err = capsys.readouterr().err.strip()
    assert "internal error" not in err and "Traceback" not in err, err
    assert "usage:" not in err, err
    if status == "any":
        assert code in (0, 1, 2), err
    else:
        assert code == status, (code, err)
    if code == 2:
        assert len(err.splitlines()) == 1, err
        assert re.search(match, err), err
    assert (tmp_path / "foreign" / "notes.txt").read_text() == "mine"


def _options(parser: argparse.ArgumentParser) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for action in parser._actions:  # noqa: SLF001 - introspection of our own parser
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            for name, sub in action.choices.items():
                out[name] = {
                    a.option_strings[0] if a.option_strings else a.metavar or a.dest
                    for a in sub._actions  # noqa: SLF001
                    if a.nargs != 0 and a.dest != "help"
                }
    return out


def test_the_table_covers_every_option() -> None:
    """Every option that takes a value appears in the table (for its subcommand)."""
    covered: dict[str, set[str]] = {}
    for prefix, option, *_ in CASES:
        covered.setdefault(prefix[0], set()).add(option)
    for command, options in _options(get_argument_parser()).items():
        if command == "simulate":
            options = options - {"DESIGN"}  # every case passes one
        missing = options - covered.get(command, set())
        assert not missing, f"`fjr-pin {command}` options without bad-value cases: {missing}"
