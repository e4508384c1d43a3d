"""The size limits of studies and validations, and the bounded reader of their TOML files."""

from __future__ import annotations

import os
from pathlib import Path

from badminton_twin.study.errors import StudyError

#: The largest study (and validation) accepted: 10 million serves, about 14 hours on 100 cores.
MAX_SERVES = 10_000_000
MAX_TOML_BYTES = 4 * 1024 * 1024


def read_toml_text(path: Path, what: str) -> str:
    """The text of a TOML input file: at most MAX_TOML_BYTES of UTF-8 (StudyError otherwise)."""
    if path.is_dir():
        raise StudyError(f"{what} {path} is a folder, not a file")
    try:
        if path.stat().st_size > MAX_TOML_BYTES:
            raise StudyError(f"{what} {path} is larger than {MAX_TOML_BYTES} bytes")
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise StudyError(f"{what} {path} is not a text (UTF-8) file") from None
    except OSError as exc:
        raise StudyError(f"cannot read {what} {path}: {exc.strerror or exc}") from None


def max_workers() -> int:
    """The most worker processes accepted: 4 per core, at least 64."""
    return max(64, 4 * (os.cpu_count() or 1))
