"""The ``fjr-pin`` console script: a light wrapper around :func:`fjr_pin.cli.main.main`.

``import fjr_pin`` loads Pinocchio, SciPy and the whole pipeline (about a second).  A
console script that imports ``fjr_pin.cli`` directly turns Ctrl-C during that import into
a Python traceback, because the CLI's own handler is not yet running.  This module lives
outside the package (importing it imports nothing heavy), so the import happens inside
:func:`main`, where Ctrl-C gives the CLI's one line and the shell's status 130
(128 + SIGINT), as everywhere else in ``fjr-pin``.
"""

from __future__ import annotations

import sys

__all__ = ["INTERRUPTED", "main"]

#: The one line ``fjr-pin`` prints on stderr when Ctrl-C stops it (exit status 130).
INTERRUPTED = "fjr-pin: interrupted"


def main() -> int:
    """Import the command line and run it on ``sys.argv[1:]``; returns the exit status.

    0 success, 1 a diverged run or an internal error, 2 a user error, 130 Ctrl-C (also
    during the import of the package; with ``--debug`` as first argument the traceback is
    shown instead).
    """
    try:
        from fjr_pin.cli.main import main as cli_main
    except KeyboardInterrupt:
        if sys.argv[1:2] == ["--debug"]:
            raise
        print(INTERRUPTED, file=sys.stderr)
        return 130
    return cli_main()


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
