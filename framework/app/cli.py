"""The ``stiffcast`` command line.

Every command returns an exit code of :data:`framework.core.errors.EXIT_CODES`: 0 success, 1 the
work ran and its outcome is a failure (an episode's fault), 2 invalid input, 3 a crash (an
internal error — a bug: "please report" — or the environment failing mid-run), 130 interrupted.
Errors are printed as one line without a traceback; set ``STIFFCAST_DEBUG=1`` to see one. The commands live in :mod:`framework.app.commands`.
"""

from __future__ import annotations

import argparse
import os
import sys

from framework.app.commands import experiments, learning, perception
from framework.core.errors import StiffcastError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stiffcast",
        description="Learn variable stiffness from videos of people; prove it on two Pandas.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (experiments, perception, learning):
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except StiffcastError as exc:
        if os.environ.get("STIFFCAST_DEBUG"):
            raise
        print(f"stiffcast: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("stiffcast: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `stiffcast … | head`: the reader left, nothing more to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # the environment failed mid-run (a full disk, a vanished folder)
        if os.environ.get("STIFFCAST_DEBUG"):
            raise
        where = f": {exc.filename}" if exc.filename else ""
        print(
            f"stiffcast: error: cannot go on, {exc.strerror or exc}{where} (nothing "
            f"half-written was left)",
            file=sys.stderr,
        )
        return 3
    except Exception as exc:  # a bug: one line, the traceback only on request
        if os.environ.get("STIFFCAST_DEBUG"):
            raise
        print(
            f"stiffcast: internal error, please report it (STIFFCAST_DEBUG=1 shows the "
            f"traceback): {type(exc).__name__}: {exc}",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":
    sys.exit(main())
