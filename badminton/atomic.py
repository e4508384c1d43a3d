"""Atomic output files and folders: the one writer every command's result files go through.

A file is written to a temporary file in the same folder (created if missing), flushed and
fsynced, then renamed over the target, so a reader sees the old file or the complete new one, never half
of one; on any failure the temporary file is removed. The file gets the permissions a plain
``open(path, "w")`` would (``0o666`` less the umask), not ``mkstemp``'s ``0o600``. A
temporary file a killed writer left behind (SIGKILL) is removed by the next write of the
same target once it is stale.

:func:`atomic_folder` builds a whole folder (a report, an export) under a temporary name and
renames it at the end; :func:`save_figure` saves a matplotlib figure through the writer;
:func:`read_json` is the bounded reader of JSON input files (size, UTF-8, finite numbers,
nesting) that the loaders of every layer share.

It imports only the standard library, so every layer (``twin``, ``control``, ``learn`` and
the edge) may use it; it is the one module of the package root they may import.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Literal, overload


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@overload
def atomic_open(
    path: str | os.PathLike[str], mode: Literal["w"] = "w", *, newline: str | None = None
) -> contextlib.AbstractContextManager[IO[str]]: ...
@overload
def atomic_open(
    path: str | os.PathLike[str], mode: Literal["wb"], *, newline: str | None = None
) -> contextlib.AbstractContextManager[IO[bytes]]: ...
def atomic_open(
    path: str | os.PathLike[str], mode: str = "w", *, newline: str | None = None
) -> contextlib.AbstractContextManager[IO]:  # type: ignore[type-arg]
    """``with atomic_open(path) as fh: ...`` writes ``path`` atomically (text ``"w"``, UTF-8, or ``"wb"``)."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', got {mode!r}")
    return _atomic(Path(path), mode, newline)


#: A temporary file of the same target older than this was left by a killed writer (SIGKILL).
STALE_TMP_S = 30.0


def _remove_stale(path: Path) -> None:
    import glob
    import time

    now = time.time()
    for p in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        with contextlib.suppress(OSError):
            if now - p.stat().st_mtime > STALE_TMP_S:
                p.unlink()


@contextlib.contextmanager
def _atomic(path: Path, mode: str, newline: str | None) -> Iterator[IO]:  # type: ignore[type-arg]
    path.parent.mkdir(parents=True, exist_ok=True)  # a new folder, as every writer makes it
    _remove_stale(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        raw = os.fdopen(fd, "wb")
        fh: IO = raw if mode == "wb" else io.TextIOWrapper(raw, encoding="utf-8", newline=newline)  # type: ignore[type-arg]
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        tmp.chmod(_umask_mode())
        tmp.replace(path)
    except OSError as exc:  # a full disk: say which file could not be written
        with contextlib.suppress(OSError):
            tmp.unlink()
        if exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        raise
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_open(path, "w") as fh:
        fh.write(text)
    return Path(path)


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike[str]) -> Iterator[Path]:
    """``with atomic_folder(dir) as tmp: ...`` builds a folder under a temporary name beside
    ``dir`` and renames it to ``dir`` only when the block ends without an exception.

    A reader sees the old folder or the complete new one; on any failure (a full disk, an
    exception, Ctrl-C) the half-built folder is removed and the old one is left as it was.
    An existing ``dir`` is replaced (the caller checks first that it may be: see
    :mod:`badminton_twin.outputs`).
    """
    import shutil

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".build", dir=target.parent))
    try:
        mask = os.umask(0)
        os.umask(mask)
        tmp.chmod(0o777 & ~mask)
        yield tmp
        old = None
        if target.is_dir() and not target.is_symlink():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=target.parent))
            target.replace(old / "d")
        try:
            tmp.replace(target)
        except BaseException:
            if old is not None:  # put the old folder back
                (old / "d").replace(target)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def save_figure(fig: object, path: str | os.PathLike[str], **savefig_kw: object) -> Path:
    """``fig.savefig`` (matplotlib) through :func:`atomic_open`, the format from the suffix.

    A figure laid out once by ``fig.tight_layout()`` keeps a placeholder layout engine, which
    lays nothing out but makes ``savefig`` draw the whole figure an extra time first (with
    rendering off) only to run it: a quarter to a third of a figure's cost. It is dropped
    here; the image is the same pixel for pixel (docs/speed.md, ``compare --quick``)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fmt = p.suffix.lstrip(".").lower() or "png"
    _drop_placeholder_layout(fig)
    with atomic_open(p, "wb") as fh:
        fig.savefig(fh, format=fmt, **savefig_kw)  # type: ignore[attr-defined]
    return p


def _drop_placeholder_layout(fig: object) -> None:
    engine = getattr(fig, "get_layout_engine", lambda: None)()  # (by name: this leaf imports no matplotlib)
    if type(engine).__name__ == "PlaceHolderLayoutEngine":
        fig.set_layout_engine(None)  # type: ignore[attr-defined]


class JsonFileError(ValueError):
    """A JSON input file that cannot be read: the message names the file and why."""


def read_json(path: str | os.PathLike[str], what: str, *, max_bytes: int = 64 * 1024 * 1024) -> object:
    """The parsed content of a JSON input file, bounded: at most ``max_bytes``, UTF-8, finite
    numbers only (no NaN or Infinity), not nested absurdly deep. JsonFileError otherwise
    (``what`` names the file's role in the message, e.g. "model file")."""
    import json

    p = Path(path)
    if p.is_dir():
        raise JsonFileError(f"{what} {p} is a folder, not a file")
    if not p.is_file():
        raise JsonFileError(f"{what} not found: {p}")
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise JsonFileError(f"{what} {p} is larger than {max_bytes} bytes ({size})")
        data = p.read_bytes()
    except OSError as exc:
        raise JsonFileError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise JsonFileError(f"{what} {p} is not a text (UTF-8) file") from None

    def no_constant(name: str) -> float:
        raise ValueError(f"non-finite number {name}")

    try:
        return json.loads(text, parse_constant=no_constant)
    except json.JSONDecodeError as exc:
        raise JsonFileError(f"{what} {p}: not JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise JsonFileError(f"{what} {p} is nested too deeply") from None
    except ValueError as exc:
        raise JsonFileError(f"{what} {p}: {exc}") from None
