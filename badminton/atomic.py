"""Atomic output files: the one writer every command's result files go through.

A file is written to a temporary file in the same folder, flushed and fsynced, then
renamed over the target, so a reader sees the old file or the complete new one, never half
of one; on any failure the temporary file is removed. The file gets the permissions a plain
``open(path, "w")`` would (``0o666`` less the umask), not ``mkstemp``'s ``0o600``.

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


@contextlib.contextmanager
def _atomic(path: Path, mode: str, newline: str | None) -> Iterator[IO]:  # type: ignore[type-arg]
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
