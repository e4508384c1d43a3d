"""``badminton``: serves, identification, planning, learning, comparison, validation, studies.

Each subcommand lives in ``badminton/commands/<name>.py`` with two functions,
``add_parser(subparsers)`` and ``run(args) -> int``; heavy imports happen inside ``run``
so ``badminton --help`` stays fast. Bad input of any layer is printed as one line
``badminton: error: ...`` with exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import sys
import warnings
from collections.abc import Iterator, Sequence

from badminton_twin.errors import user_error_types

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ("serve", "identify", "plan", "train", "compare", "validate", "study")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as argparse does
        self.exit(2, f"badminton: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="badminton",
        description="MuJoCo digital twin of a badminton robot's serve (time-optimal control and mNAC).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"badminton_twin.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"badminton_twin.commands.{name}":
                continue  # not built yet
            raise
        p = module.add_parser(sub)
        p.set_defaults(handler=module.run)
    return parser


class _OneLineHandler(logging.Handler):
    """The library's log records as ``badminton: note: ...`` / ``badminton: warning: ...``."""

    def emit(self, record: logging.LogRecord) -> None:
        kind = "note" if record.levelno < logging.WARNING else "warning"
        print(f"badminton: {kind}: {record.getMessage()}", file=sys.stderr)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """:class:`TwinWarning` (and any other warning) as one line, not file:line: Category: ..."""
    print(f"badminton: warning: {message}", file=sys.stderr)


@contextlib.contextmanager
def _one_line_messages() -> Iterator[None]:
    """Library notes (``logging``) and warnings (``warnings``) printed as one line each."""
    from badminton_twin.twin.errors import TwinWarning

    log = logging.getLogger("badminton_twin")
    handler = _OneLineHandler()
    old_level, old_propagate = log.level, log.propagate
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    log.propagate = False
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", TwinWarning)  # the twin already warns once per file
            warnings.showwarning = _show_warning
            yield
    finally:
        log.removeHandler(handler)
        log.setLevel(old_level)
        log.propagate = old_propagate


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already printed on one line
        return int(exc.code or 0)
    with _one_line_messages():
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    errors = user_error_types()
    try:
        return int(args.handler(args) or 0)
    except errors as exc:
        print(f"badminton: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"badminton: error: file not found: {exc.filename or exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `badminton serve | head -1`
        sys.stderr.close()
        return 141
    except OSError as exc:  # a directory where a file goes, a file where a folder goes, no permission
        where = f": {exc.filename}" if exc.filename else ""
        print(f"badminton: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("badminton: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
