"""``python -m zmpwalk``: the same as the ``zmpwalk`` command, whose console script is
:func:`run` too."""

import sys


def run() -> None:
    """Import the CLI and run it; a Ctrl-C while importing it ends quietly (exit 130)."""
    try:
        from zmpwalk.cli import console
    except KeyboardInterrupt:  # nothing has run yet
        sys.stderr.write("zmpwalk: interrupted\n")
        raise SystemExit(130) from None
    console()


if __name__ == "__main__":
    run()
