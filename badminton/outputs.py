"""The output paths of a command, checked before any work: the one gate every command's
outputs pass.

:func:`check_outputs` refuses, with one line naming the option and the path (exit 2):

* an output that cannot be written: its folder is read-only, or a file stands where a
  folder must be, or a folder (or a device such as ``/dev/full``) where a file goes;
* an output that is one of the command's inputs (the same file, or an input inside an
  output folder that is replaced as a whole);
* an existing file of another kind, judged by its content, not its suffix (a policy where a
  model goes, a JSON file where a Rerun recording goes), unless ``--force``;
* a folder that holds something else than this command's earlier output (a report or an
  export folder is replaced as a whole), unless ``--force``;
* a folder holding a finished training run, unless ``--resume`` or ``--force``.

Re-running a command onto its own earlier output of the same kind is allowed (the README's
commands can be run twice). The files themselves are written through
:mod:`badminton_twin.atomic` (temp + fsync + rename; whole folders built under a temporary
name and renamed at the end), so nothing is half-written.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from badminton_twin.atomic import write_text_atomic

#: What each kind is called in messages.
KIND_NAMES = {
    "rrd": "a Rerun recording",
    "png": "a PNG image",
    "video": "a video (MP4 or GIF)",
    "lti-model": "an LTI model file",
    "plan-json": "a JSON plan file",
    "plan-csv": "a CSV plan file",
    "policy": "a policy file",
    "checkpoint": "a training checkpoint (npz)",
    "controller": "an exported controller file",
    "study-manifest": "a study manifest",
    "calibration": "a calibration file",
    "measurement-log": "a measurement log (a robot's data)",
    "twin-log": "a log of the twin's run (excite --run-on-twin)",
    "excitation": "an excitation file",
    "json": "a JSON file",
    "text": "a text file",
    "binary": "a binary file",
    "train-run": "a training run folder",
    "compare": "a compare report folder",
    "export": "an exported controller folder",
    "study": "a study folder",
}
FORMATS = {
    "badminton-twin/lti-model": "lti-model",
    "badminton-twin/voltage-profile": "plan-json",
    "badminton-twin/gaussian-rbf-policy": "policy",
    "badminton-twin/switching-policy": "policy",
    "badminton-controller/1": "controller",
    "badminton-study/1": "study-manifest",
    "badminton-twin/calibration": "calibration",
}
_FORMAT_RE = re.compile(rb'"format"\s*:\s*"([^"]{1,200})"')


class OutputError(ValueError):
    """An output path that must not be written: the message names the option, the path and why."""


@dataclass(frozen=True)
class Output:
    """One output of a command: ``flag`` (the option, for messages), ``path``, its ``kind``
    (a key of :data:`KIND_NAMES`; a folder kind for a folder)."""

    flag: str
    path: Path
    kind: str


FOLDER_KINDS = ("train-run", "compare", "export", "study")
#: The files a training run writes into its folder, and their kinds.
TRAIN_FILES = (
    ("policy.json", "policy"),
    ("checkpoint.npz", "checkpoint"),
    ("summary.json", "json"),
    ("learning_curve.png", "png"),
    ("hit_motion.png", "png"),
)


def sniff(path: Path) -> str | None:
    """The kind of an existing file, by its first bytes (None: empty, so nothing is lost)."""
    try:
        with path.open("rb") as fh:
            head = fh.read(8192)
    except OSError:
        return "binary"
    if not head.strip():
        return None
    if head[:3] == b"RRF":
        return "rrd"
    if head[:8] == b"\x89PNG\r\n\x1a\n":
        return "png"
    if head[4:8] == b"ftyp" or head[:4] == b"GIF8":
        return "video"
    if head[:4] == b"PK\x03\x04":
        return "checkpoint"
    text = head.lstrip()
    if text[:1] == b"{":
        m = _FORMAT_RE.search(head)
        if m is not None:
            return FORMATS.get(m.group(1).decode("utf-8", "replace"), "json")
        if b'"A"' in head and b'"B"' in head:
            return "lti-model"  # a hand-written model without the optional format key
        return "json"
    if head.split(b"\n", 1)[0].strip().replace(b" ", b"") == b"k,t_s,u_v":
        return "plan-csv"
    if text.startswith((b"# badminton-log:", b"\xef\xbb\xbf# badminton-log:")):
        return _log_kind(text.split(b"\n", 1)[0])
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        return "binary"
    return "text"


#: The ``source`` a log made by ``excite --run-on-twin`` states (control/excite.py).
TWIN_LOG_SOURCE = b'"source": "badminton excite --run-on-twin'


def _log_kind(meta_line: bytes) -> str:
    """A measurement-log CSV's kind by its metadata line: an excitation, a log of the twin's
    run, or a measurement log of the robot (whatever else: a robot's data is never replaced
    unasked)."""
    if re.search(rb'"kind"\s*:\s*"excitation"', meta_line):
        return "excitation"
    return "twin-log" if TWIN_LOG_SOURCE in meta_line else "measurement-log"


def _describe(kind: str | None) -> str:
    return "an empty file" if kind is None else KIND_NAMES.get(kind, kind)


def _probe_writable(folder: Path, flag: str, shown: Path) -> None:
    """OutputError unless a file can be created in ``folder`` (the nearest existing ancestor)."""
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"{flag} {shown}: {probe} is a file, not a folder")
    try:
        fd, name = tempfile.mkstemp(prefix=".badminton-probe.", dir=probe)
    except OSError as exc:
        raise OutputError(f"{flag} {shown}: cannot write in {probe}: {exc.strerror or exc}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        Path(name).unlink()


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return a.samefile(b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _inside(inner: Path, outer: Path) -> bool:
    try:
        inner.resolve().relative_to(outer.resolve())
    except ValueError:
        return False
    return True


def folder_kind(path: Path) -> str | None:
    """Which command's output folder ``path`` is (None: empty or not one of ours)."""
    if (path / "manifest.json").is_file() and sniff(path / "manifest.json") == "study-manifest":
        return "study"
    if (path / "controller.json").is_file() and sniff(path / "controller.json") == "controller":
        return "export"
    if (
        (path / "summary.json").is_file()
        and (path / "plan.json").is_file()
        and (path / "model.json").is_file()
    ):
        return "compare"
    if (path / "checkpoint.npz").is_file() or (path / "policy.json").is_file():
        return "train-run"
    return None


def _check_folder(out: Output, force: bool, resume: bool) -> None:
    path = out.path
    if path.exists() and not path.is_dir():
        raise OutputError(f"{out.flag} {path} is a file; give a folder")
    _probe_writable(path if path.is_dir() else path.parent, out.flag, path)
    if not path.is_dir() or force:
        return
    found = folder_kind(path)
    if out.kind == "train-run":
        if found not in (None, "train-run"):
            raise OutputError(
                f"{out.flag} {path} holds {_describe(found)}, not a training run; refusing to write "
                "into it (use another --out, or --force)"
            )
        if found == "train-run" and not resume:
            raise OutputError(
                f"{out.flag} {path} already holds a training run: pass --resume to continue it, "
                "--force to replace it, or another --out"
            )
        for name, kind in TRAIN_FILES:  # the files it writes beside whatever else is there
            _check_file(Output(out.flag, path / name, kind), force)
        return
    if out.kind == "study":
        if found not in (None, "study"):
            raise OutputError(f"{out.flag} {path} holds {_describe(found)}, not a study (use another --out)")
        if found == "study" and not resume and any((path / "parts").glob("part-*.json")):
            raise OutputError(
                f"{out.flag} {path} already holds study results: pass --resume to continue, --force to "
                "start afresh, or another --out"
            )
        return
    # a folder replaced as a whole: only an empty one or this command's own earlier output
    if found == out.kind:
        return
    if any(path.iterdir()):
        what = _describe(found) if found is not None else "other files"
        raise OutputError(
            f"{out.flag} {path} holds {what}, not {_describe(out.kind)}; it would be replaced as a "
            "whole (use an empty or new folder, or --force)"
        )


def _check_file(out: Output, force: bool) -> None:
    path = out.path
    if path.is_dir():
        raise OutputError(f"{out.flag} {path} is a folder; give the file to write")
    if path.exists() and not path.is_file():
        raise OutputError(f"{out.flag} {path} is not a regular file (a device or a pipe); give a file")
    _probe_writable(path.parent, out.flag, path)
    if not path.exists() or force:
        return
    found = sniff(path)
    if found is None or found == out.kind:
        return
    raise OutputError(
        f"{out.flag} {path} holds {_describe(found)}, not {_describe(out.kind)}; refusing to replace it "
        "(remove it, give another path, or pass --force)"
    )


def check_outputs(
    outputs: Iterable[Output],
    inputs: Sequence[tuple[str, Path | None]] = (),
    *,
    force: bool = False,
    resume: bool = False,
) -> None:
    """OutputError for the first output that must not be written (see the module docstring).

    ``inputs``: (flag, path) of every file the command reads (None entries are skipped).
    """
    outs = list(outputs)
    ins = [(flag, Path(p)) for flag, p in inputs if p is not None]
    seen: dict[Path, str] = {}
    for out in outs:
        key = out.path.resolve()
        if key in seen:
            raise OutputError(f"{out.flag} {out.path} is also the output of {seen[key]}; give two paths")
        seen[key] = out.flag
        for in_flag, in_path in ins:
            if _same(out.path, in_path):
                raise OutputError(
                    f"{out.flag} {out.path} is also the input {in_flag}; writing it would destroy the input"
                )
            if out.kind in ("compare", "export", "train-run") and _inside(in_path, out.path):
                raise OutputError(
                    f"the input {in_flag} {in_path} is inside {out.flag} {out.path}, which is replaced "
                    "as a whole; copy it elsewhere first"
                )
        if out.kind in FOLDER_KINDS:
            _check_folder(out, force, resume)
        else:
            _check_file(out, force)


def plan_kind(path: Path) -> str:
    """The kind of a plan file by its suffix (``.csv``: CSV, anything else: JSON)."""
    return "plan-csv" if Path(path).suffix.lower() == ".csv" else "plan-json"


def relocate_text_paths(folder: Path, built_as: Path, final: Path, suffixes: Sequence[str]) -> None:
    """In the text files of ``folder`` (by suffix), the temporary build path ``built_as`` is
    replaced by the ``final`` one (a report built under a temporary name, then renamed)."""
    old, new = str(built_as), str(final)
    for p in folder.rglob("*"):
        if p.is_file() and p.suffix in suffixes:
            text = p.read_text(encoding="utf-8")
            if old in text:
                write_text_atomic(p, text.replace(old, new))


def gate(
    args: object,
    outputs: Iterable[Output | None],
    inputs: Sequence[tuple[str, Path | None]] = (),
    *,
    resume: bool = False,
) -> None:
    """:func:`check_outputs` for a command's parsed ``args`` (its ``--force``); None outputs skipped."""
    check_outputs(
        [o for o in outputs if o is not None],
        inputs,
        force=bool(getattr(args, "force", False)),
        resume=resume,
    )


def output(flag: str, path: Path | None, kind: str) -> Output | None:
    """An :class:`Output`, or None when the option was not given."""
    return None if path is None else Output(flag, Path(path), kind)


@contextlib.contextmanager
def exclusive(folder: Path, flag: str) -> Iterator[None]:
    """Hold an exclusive lock on ``folder`` (a training run or a study writing into it): a
    second command writing into the same folder at the same time is refused (OutputError)
    instead of both interleaving their files. Where ``fcntl`` is missing this is a no-op."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / ".badminton.lock"
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            other = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            raise OutputError(
                f"{flag} {folder}: another badminton command (pid {other}) is writing into it; "
                "wait for it or use another folder"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                lock.unlink()
                if created:  # refused before anything was written: leave no empty folder
                    folder.rmdir()
    finally:
        os.close(fd)
