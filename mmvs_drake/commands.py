"""How every ``mmvs`` entry point ends a command: its exit status, or one line on stderr.

``mmvs`` (``experiments/cli.py``) and the bridge's own entry point
(``python -m mmvs_drake.bridge``, which skips the rest of the CLI's imports) both run
their subcommand through :func:`run_command`, so bad input reads the same from either.
"""

from __future__ import annotations

import os
import sys

#: Exit status of bad input (argparse's own) and of a Drake ``RuntimeError``.
EXIT_BAD_INPUT = 2
EXIT_FAILED = 1
#: Exit status of a run stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130


def one_line(err: BaseException) -> str:
    """``err``'s message on one line (its type's name if it has none)."""
    return " ".join(str(err).split()) or type(err).__name__


def run_command(args) -> int:
    """Runs ``args.func(args)`` (an argparse namespace) and returns its exit status; bad
    input (``ValueError``, ``OSError``) is one line on stderr, ``mmvs: error: …``, and
    :data:`EXIT_BAD_INPUT`; a Drake ``RuntimeError`` :data:`EXIT_FAILED`; Ctrl-C one line
    and :data:`EXIT_INTERRUPTED`. ``MMVS_TRACEBACK=1`` in the environment raises instead."""
    try:
        return args.func(args)
    except (ValueError, OSError) as err:
        if os.environ.get("MMVS_TRACEBACK"):
            raise
        print(f"mmvs: error: {one_line(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RuntimeError as err:
        if os.environ.get("MMVS_TRACEBACK"):
            raise
        print(f"mmvs: error: {one_line(err)} (MMVS_TRACEBACK=1 shows where)", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("mmvs: interrupted (Ctrl-C)", file=sys.stderr)
        return EXIT_INTERRUPTED
