#!/usr/bin/env python
"""Summary figure of a run directory: a thin wrapper of ``zmpwalk plot`` (zmpwalk.figures).

Usage:
    python scripts/plot_run.py RUN_DIR [--out FIGURE.png]
"""

from __future__ import annotations

import sys

from zmpwalk.cli import main

if __name__ == "__main__":
    sys.exit(main(["plot", *sys.argv[1:]]))
