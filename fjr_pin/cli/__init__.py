"""The ``fjr-pin`` command line (:mod:`~fjr_pin.cli.main`).

Its experiment files are read by :mod:`~fjr_pin.cli.experiment`.
"""

from fjr_pin.cli.main import close_viewers, get_argument_parser, main

__all__ = ["close_viewers", "get_argument_parser", "main"]
