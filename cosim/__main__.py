"""``python -m cosim``: runs the command line of :mod:`cosim.cli` (``python -m cosim --help``).

May import: :mod:`cosim.cli`.
"""
from __future__ import annotations

import signal
import sys

if __name__ == "__main__":          # Ctrl-C while the libraries load: one line and exit 130, no traceback
    def _interrupted_while_loading(signum, frame):
        sys.stderr.write("interrupted (SIGINT) while loading\n")
        raise SystemExit(130)

    signal.signal(signal.SIGINT, _interrupted_while_loading)

from .cli import COMMANDS, build_parser, main

__all__ = ["COMMANDS", "build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
