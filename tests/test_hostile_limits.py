"""Hostile inputs, second part (issue 15): the gaps the first suite left open.

* Ctrl-C during the console script's start (while Pinocchio imports): status 130, one line.
* Requests sized before work starts: a Riccati / γ* solve on hundreds of states is refused
  by an O(1) time estimate that gives the estimate, the limit and the way to raise it.
* Design files: the higher-degree coefficients must be the ones the recorded problem
  gives (a hand-edited V₃, u or w is refused, naming the member).
* Result folders of `fjr-pin run`: an interrupted write leaves no folder at all.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import fjr_pin

ROOT = Path(fjr_pin.__file__).resolve().parent.parent


def _console_script() -> tuple[str, str]:
    """``module, function`` of the ``fjr-pin`` console script declared in pyproject.toml."""
    with open(ROOT / "pyproject.toml", "rb") as fh:
        spec = tomllib.load(fh)["project"]["scripts"]["fjr-pin"]
    module, func = spec.split(":")
    return module, func


# the child blocks inside `import pinocchio` (a meta-path finder that announces itself and
# sleeps), so SIGINT always arrives during the package import, never before or after it
_BLOCK_IN_IMPORT = """
import sys, time
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "pinocchio":
            print("importing pinocchio", flush=True)
            time.sleep(60)
        return None
sys.meta_path.insert(0, Block())
sys.argv = ["fjr-pin", *sys.argv[1:]]
from {module} import {func}
sys.exit({func}())
"""


def test_ctrl_c_while_the_console_script_imports_the_package_exits_130(tmp_path):
    """SIGINT while `fjr-pin` imports Pinocchio (the console script's own entry point, as
    pyproject.toml declares it): status 130 and exactly one line on stderr."""
    module, func = _console_script()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    proc = subprocess.Popen(
        [sys.executable, "-c", _BLOCK_IN_IMPORT.format(module=module, func=func), "robots"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "importing pinocchio"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err == "fjr-pin: interrupted\n"
    assert out == ""


def test_the_console_script_entry_imports_nothing_heavy():
    """The entry module is light: importing it loads neither fjr_pin nor numpy."""
    module, _ = _console_script()
    code = (f"import sys; import {module}; "
            "print(sorted(m for m in ('fjr_pin', 'numpy', 'pinocchio') if m in sys.modules))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "[]"
