"""Option values of the ``fjr-pin`` command line: argparse ``type`` functions.

Every option value is checked when the command line is parsed, so a bad value is one
line naming the option (never a Python parameter name, never a traceback).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

__all__ = [
    "gamma_value",
    "host_value",
    "integer",
    "number",
    "numbers",
    "path_value",
    "reference_value",
]


def _bad(option: str, rule: str, text: str) -> argparse.ArgumentTypeError:
    # argparse prefixes "argument OPTION: "; ArgumentParser.error turns that into `OPTION`
    return argparse.ArgumentTypeError(f"must be {rule}, got {text!r}")


def _parse_float(text: str, option: str, rule: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise _bad(option, rule, text) from None


def number(option: str, *, lo: float | None = None, lo_open: bool = True,
           allow_inf: bool = False) -> Callable[[str], float]:
    """Argparse ``type``: a float > ``lo`` (>= if not ``lo_open``), finite unless ``allow_inf``."""
    rule = _rule_of(lo, lo_open, allow_inf)

    def parse(text: str) -> float:
        v = _parse_float(text, option, rule)
        if math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0)):
            raise _bad(option, rule, text)
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise _bad(option, rule, text)
        return v

    return parse


def numbers(option: str, *, lo: float | None = None, lo_open: bool = True,
            allow_inf: bool = False) -> Callable[[str], list[float]]:
    """An argparse ``type``: one value or comma-separated values, each as :func:`number`."""
    one = number(option, lo=lo, lo_open=lo_open, allow_inf=allow_inf)

    def parse(text: str) -> list[float]:
        parts = [p.strip() for p in text.split(",")]
        if not parts or any(not p for p in parts):
            raise _bad(option, "a number or comma-separated numbers (a,b,c)", text)
        try:
            return [one(p) for p in parts]
        except Exception:
            raise _bad(option, "one value or comma-separated values, each "
                       + _rule_of(lo, lo_open, allow_inf), text) from None

    return parse


def _rule_of(lo: float | None, lo_open: bool, allow_inf: bool) -> str:
    rule = "a finite number" if not allow_inf else "a number"
    if lo is not None:
        rule += f" {'>' if lo_open else '>='} {lo:g}"
    return rule


def integer(option: str, lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: an integer in [lo, hi]."""
    rule = f"an integer >= {lo}" if hi is None else f"an integer in {lo}..{hi}"

    def parse(text: str) -> int:
        try:
            v = int(text.strip())
        except ValueError:
            raise _bad(option, rule, text) from None
        if v < lo or (hi is not None and v > hi):
            raise _bad(option, rule, text)
        return v

    return parse


def gamma_value(option: str = "--gamma") -> Callable[[str], str | float]:
    """An argparse ``type``: ``auto`` or a finite γ > 0."""
    one = number(option, lo=0.0)

    def parse(text: str) -> str | float:
        if text.strip().lower() == "auto":
            return "auto"
        try:
            return one(text)
        except Exception:
            raise _bad(option, "'auto' or a finite number > 0 (above γ*)", text) from None

    return parse


def path_value(option: str) -> Callable[[str], str]:
    """An argparse ``type``: a non-empty path."""

    def parse(text: str) -> str:
        if not text.strip():
            raise _bad(option, "a non-empty path", text)
        return text

    return parse


def host_value(text: str) -> str:
    """An argparse ``type`` for ``--host``: an IP address (or localhost)."""
    from fjr_pin.viz.server import parse_host

    try:
        return parse_host(text)
    except ValueError:
        raise _bad("--host", "an IP address (127.0.0.1, the default; 0.0.0.0 for every "
                   "interface)", text) from None


def reference_value(text: str) -> dict[str, Any]:
    """``--reference`` as a [reference] table: values finite, frequencies >= 0, a duration > 0."""
    from fjr_pin.cli.experiment import parse_reference_spec

    try:
        table = parse_reference_spec(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    names = {"amplitude": "AMP", "omega": "OMEGA", "offset": "OFFSET", "start": "Q0",
             "goal": "Q1", "duration": "DURATION"}
    for key, value in table.items():
        if key == "type":
            continue
        vals = value if isinstance(value, list) else [value]
        rule = {"omega": "finite and >= 0 [rad/s]", "duration": "finite and > 0 [s]"}.get(
            key, "finite")
        if not all(math.isfinite(v) for v in vals) or (
                key in ("omega", "duration") and any(v < 0 or (key == "duration" and v == 0)
                                                     for v in vals)):
            raise argparse.ArgumentTypeError(f"`--reference {text}`: {names[key]} must be {rule}")
    return table
