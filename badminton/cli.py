"""``badminton``: serves, identification, planning, learning, comparison, validation, studies.

Each subcommand lives in ``badminton/commands/<name>.py`` with two functions,
``add_parser(subparsers)`` and ``run(args) -> int``; heavy imports happen inside ``run``
so ``badminton --help`` stays fast. Bad input of any layer is printed as one line
``badminton: error: ...`` with exit status 2, never a traceback. Anything else unexpected
is one line naming the exception, exit status 3; ``BADMINTON_DEBUG=1`` or ``--debug``
shows its traceback. Ctrl-C exits 130, SIGTERM 143, both after the command's cleanup
(temporary files removed, a training run checkpointed).

Every subcommand gets ``--force`` (replace an existing output of another kind or a finished
run; see :mod:`badminton_twin.outputs`) and ``--debug``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import signal
import sys
import warnings
from collections.abc import Iterator, Sequence

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ("serve", "identify", "plan", "train", "compare", "validate", "study", "excite", "calibrate")
DEBUG_ENV = "BADMINTON_DEBUG"
#: Exit status of an unexpected internal error (2 is bad input, 1 a failed validation).
INTERNAL_ERROR = 3


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so cleanups run as for Ctrl-C."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as argparse does
        self.exit(2, f"badminton: error: {message}\n")


def _common_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing output of another kind, or a finished run (see docs/files.md)",
    )
    p.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help=f"show the traceback of an unexpected error (or set {DEBUG_ENV}=1)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="badminton",
        description="MuJoCo digital twin of a badminton robot's serve (time-optimal control and mNAC).",
    )
    parser.add_argument(
        "--debug", action="store_true", help=f"tracebacks of unexpected errors ({DEBUG_ENV}=1)"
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
        with contextlib.suppress(argparse.ArgumentError):  # a command that defines them itself
            _common_options(p)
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


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


#: Set once Ctrl-C arrived: an exception it caused (a C extension's import turns it into an
#: ImportError) is then reported as the interruption it is.
_interrupted = [False]


def _on_sigint(signum: int, frame: object) -> None:
    _interrupted[0] = True
    raise KeyboardInterrupt


def _debug(args: argparse.Namespace | None) -> bool:
    return bool(getattr(args, "debug", False)) or os.environ.get(DEBUG_ENV, "") not in ("", "0")


#: MUJOCO_GL's values (mujoco/rendering/classic/gl_context.py): off, on, and the backends.
GL_OFF = ("disable", "disabled", "off", "false", "0")
GL_ON = ("enable", "enabled", "on", "true", "1", "glfw", "")
GL_BACKENDS = {"linux": ("glx", "egl", "osmesa"), "win32": ("wgl",), "darwin": ("cgl",)}


def _check_mujoco_gl(args: argparse.Namespace) -> str | None:
    """MUJOCO_GL read before MuJoCo is imported (``import mujoco`` raises on a bad value): a
    command that renders (``--video``) is refused (the message returned); one that renders
    nothing warns in one line and runs with rendering disabled."""
    raw = os.environ.get("MUJOCO_GL")
    if raw is None or "mujoco" in sys.modules:
        return None
    valid = (*GL_ON, *GL_BACKENDS.get(sys.platform, ()), *GL_OFF)
    if raw.lower().strip() in valid:
        return None
    names = ", ".join(v for v in valid if v)
    if getattr(args, "video", None):
        return f"MUJOCO_GL={raw!r} is not a valid value (one of {names}); --video needs it to render"
    print(
        f"badminton: warning: MUJOCO_GL={raw!r} is not a valid value (one of {names}); ignored, this command renders nothing",
        file=sys.stderr,
    )
    os.environ["MUJOCO_GL"] = "disable"
    return None


def main(argv: Sequence[str] | None = None) -> int:
    in_main = _is_main_thread()
    old_term = signal.signal(signal.SIGTERM, _on_sigterm) if in_main else None
    old_int = None
    if in_main and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        old_int = signal.signal(signal.SIGINT, _on_sigint)
    _interrupted[0] = False
    if in_main and hasattr(signal, "SIGXFSZ"):  # a file-size limit: an error (EFBIG), not a core dump
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    args = None
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help, or a usage error already printed on one line
            return int(exc.code or 0)
        refused = _check_mujoco_gl(args)
        if refused:
            print(f"badminton: error: {refused}", file=sys.stderr)
            return 2
        with _one_line_messages():
            return _run(args)
    except Terminated:
        print("badminton: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("badminton: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # the last resort: one line, never a traceback (unless asked)
        if _interrupted[0]:
            print("badminton: interrupted", file=sys.stderr)
            return 130
        if _debug(args):
            import traceback

            traceback.print_exc()
        print(
            f"badminton: internal error: {type(exc).__name__}: {_one_line(exc)} "
            f"(run with {DEBUG_ENV}=1 or --debug for the traceback)",
            file=sys.stderr,
        )
        return INTERNAL_ERROR
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if old_int is not None:
            signal.signal(signal.SIGINT, old_int)


@contextlib.contextmanager
def _numerical_warnings_counted(args: argparse.Namespace) -> Iterator[None]:
    """numpy's RuntimeWarnings (overflow, invalid values) counted and summarized in one line
    at the end, not a page of them; other warnings shown as they come (unless debugging)."""
    if _debug(args):
        yield
        return
    shown = warnings.showwarning
    numeric: list[str] = []

    def show(message, category, filename, lineno, file=None, line=None) -> None:  # type: ignore[no-untyped-def]
        if issubclass(category, RuntimeWarning) and not issubclass(category, UserWarning):
            numeric.append(" ".join(str(message).split()[:4]))
        else:
            shown(message, category, filename, lineno, file, line)

    with warnings.catch_warnings():
        warnings.simplefilter("always", RuntimeWarning)
        warnings.showwarning = show
        try:
            yield
        finally:
            if numeric:
                kinds = "; ".join(sorted(set(numeric)))[:150]
                print(
                    f"badminton: warning: {len(numeric)} numerical warning(s) during the run ({kinds}); "
                    f"the results may not be meaningful ({DEBUG_ENV}=1 shows them)",
                    file=sys.stderr,
                )


def _is_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:300] + ("..." if len(text) > 300 else "")


def _run(args: argparse.Namespace) -> int:
    from badminton_twin.errors import user_error_types

    errors = user_error_types()
    try:
        with _numerical_warnings_counted(args):
            return int(args.handler(args) or 0)
    except errors as exc:
        print(f"badminton: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"badminton: error: file not found: {exc.filename or exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `badminton serve | head -1`
        sys.stderr.close()
        return 141
    except OSError as exc:  # a full disk, a directory where a file goes, no permission
        where = f": {exc.filename}" if exc.filename else ""
        print(f"badminton: error: {exc.strerror or _one_line(exc)}{where}", file=sys.stderr)
        return 2
    except (RecursionError, MemoryError) as exc:
        what = "input nested too deeply" if isinstance(exc, RecursionError) else "out of memory"
        print(f"badminton: error: {what} ({type(exc).__name__})", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
