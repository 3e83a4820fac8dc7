"""A library warning is worded once, at the command line's edge, from its own fields.

The sampling warning names ``--control-period`` (``[simulation] control_period`` for
``run``) and the period to use; no warning shows a library file path, a source line or
Python advice.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from fjr_pin.cli import main
from fjr_pin.cli.main import cli_warning
from fjr_pin.control.sampled import SamplingWarning

STIFF = ["--controller", "motor-pd", "--stiffness", "1e7", "--reference", "sin:0.1:1",
         "--t-final", "0.01", "--quiet", "--no-animation"]


def _undersampled() -> SamplingWarning:
    return SamplingWarning("... use control_period < 0.000351 s, or check the design at "
                           "this period (HinfTrackingController(..., control_period=...))",
                           finding="the plant 'arm' has 2 mode(s) above 0.5 × the Nyquist "
                           "frequency", period=1e-3, suggested_period=3.51e-4)


def test_the_sampling_warning_names_the_option_or_the_key() -> None:
    w = _undersampled()
    assert cli_warning(w, "simulate") == (
        "the plant 'arm' has 2 mode(s) above 0.5 × the Nyquist frequency; set "
        "`--control-period` below 0.000351 s")
    assert cli_warning(w, "run").endswith(
        "set `control_period` in [simulation] below 0.000351 s")
    for command in ("simulate", "run"):
        assert "HinfTrackingController" not in cli_warning(w, command)
    margin = SamplingWarning("x", finding="the design keeps only 0.40 of its decay rate",
                             period=1e-3)
    assert cli_warning(margin, "design").endswith(
        "set a shorter `--control-period`, or a slower design")


def test_other_warnings_are_their_message_on_one_line() -> None:
    assert cli_warning(UserWarning("first line\n  second"), "simulate") == "first line; second"


@pytest.mark.slow
def test_simulate_prints_the_worded_warning(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("default")  # pytest may turn warnings into errors
        status = main(["simulate", "spong_1dof", *STIFF, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert status == 0, err
    lines = [line for line in err.splitlines() if line.startswith("fjr-pin: warning:")]
    assert len(lines) == 1, err
    assert "set `--control-period` below " in lines[0]
    assert ".py" not in err and "warnings.warn" not in err and "control_period <" not in err
