"""Videos of serves: offscreen MuJoCo frames of a serve's trace, slowed down around the hit.

The serve's :class:`ServeTrace` holds the full ``qpos`` of every physics step, so a video
is rendered after the fact from the trace: no hook in the simulation, and the serve's
physics is the same with or without ``--video``. Each frame sets a scratch ``MjData`` to
the recorded state, renders it from one of the scene's named cameras
(:mod:`badminton_twin.twin.render`) and draws a small overlay of time, q, qdot and u with
Pillow (MuJoCo's renderer draws no text). The MP4 is written by imageio through the
ffmpeg binary of the imageio-ffmpeg wheel (the optional extra ``[video]``).

Playback: real time (``fps`` frames a simulated second) except within ``slow_window_s``
of the hit time t_h, where simulated time runs ``slow_factor`` times slower.
"""

from __future__ import annotations

import gc
import os
import time
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from badminton_twin.twin import ServeTrace, Twin, TwinError
from badminton_twin.twin.errors import require_positive
from badminton_twin.twin.render import CAMERAS, DEFAULT_HEIGHT, DEFAULT_WIDTH, FrameRenderer, check_camera


@dataclass(frozen=True)
class VideoConfig:
    """How a serve is filmed."""

    camera: str = CAMERAS[0]
    fps: int = 30  #: frames per second of playback
    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    slow_factor: float = 10.0  #: playback is this many times slower near the hit
    slow_window_s: float = 0.08  #: +- this much simulated time around t_h is slowed down
    overlay: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.fps, int) or not 1 <= self.fps <= 240:
            raise TwinError(f"video fps must be an integer in [1, 240], got {self.fps!r}")
        require_positive("slow_factor", self.slow_factor)
        if self.slow_factor < 1.0:
            raise TwinError(f"slow_factor must be >= 1 (1 = real time), got {self.slow_factor}")
        require_positive("slow_window_s", self.slow_window_s)


@dataclass(frozen=True)
class VideoResult:
    path: Path
    frames: int
    duration_s: float  #: playback length
    camera: str
    wall_s: float  #: time to render and encode


def frame_times(trace: ServeTrace, config: VideoConfig) -> np.ndarray:
    """The simulated instants shown, one a frame: real time, slowed within the hit window."""
    t0, t_end = float(trace.time_s[0]), float(trace.time_s[-1])
    base = 1.0 / config.fps
    times = []
    t = t0
    while t <= t_end + 1e-12:
        times.append(t)
        near_hit = abs(t - trace.t_hit_s) < config.slow_window_s
        t += base / config.slow_factor if near_hit else base
    return np.array(times)


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: the bitmap font, one size
        return ImageFont.load_default()


def _draw_overlay(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img, "RGBA")
    size = max(10, frame.shape[0] // 30)
    font = _font(size)
    pad = size // 2
    width = max(draw.textlength(s, font=font) for s in lines)
    box = (pad, pad, pad * 3 + int(width), pad * 3 + len(lines) * (size + 2))
    draw.rectangle(box, fill=(0, 0, 0, 150))
    for i, s in enumerate(lines):
        draw.text((pad * 2, pad * 2 + i * (size + 2)), s, font=font, fill=(255, 255, 255, 255))
    return np.asarray(img)


def _overlay_lines(trace: ServeTrace, i: int, slow: bool, factor: float) -> list[str]:
    t = float(trace.time_s[i])
    speed = f"  (1/{factor:g} speed)" if slow else ""
    return [
        f"t = {t:6.3f} s{speed}",
        f"t - t_h = {1e3 * (t - trace.t_hit_s):+7.1f} ms",
        f"q = {trace.q[i]:+.3f} rad",
        f"qdot = {trace.qdot[i]:+.3f} rad/s",
        f"u = {trace.u_cmd[i]:+.3f} V",
    ]


def _video_extra() -> Any:
    """imageio.v2, with imageio-ffmpeg importable (the [video] extra), or a one-line TwinError."""
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise TwinError(
            "writing a video needs imageio and imageio-ffmpeg: pip install 'badminton-twin[video]'"
        ) from None
    return imageio


def _writer(path: Path, fps: int):
    imageio = _video_extra()
    try:
        return imageio.get_writer(
            str(path), format="FFMPEG", fps=fps, codec="libx264", pixelformat="yuv420p", macro_block_size=8
        )
    except (ImportError, RuntimeError) as exc:  # no ffmpeg binary
        raise TwinError(f"cannot start the ffmpeg writer: {' '.join(str(exc).split())[:200]}") from None


def check_video_possible(twin: Twin) -> None:
    """TwinError (one line) unless a video can be made here: the [video] extra with its ffmpeg
    binary, and an offscreen OpenGL context (one 8 x 8 frame of ``twin`` is rendered). A
    command that films at its end (``compare --video``) calls it before any work."""
    _video_extra()
    import imageio_ffmpeg

    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:  # no ffmpeg binary
        raise TwinError(f"cannot start the ffmpeg writer: {' '.join(str(exc).split())[:200]}") from None
    frames = FrameRenderer(twin.model, width=8, height=8)
    try:
        mujoco.mj_kinematics(twin.model, twin.data)
        frames.render(twin.data)
    finally:
        frames.close()


def _render_state(
    model: mujoco.MjModel, data: mujoco.MjData, frames: FrameRenderer, qpos: np.ndarray
) -> np.ndarray:
    """One frame of the recorded state ``qpos`` (kinematics only: nothing is simulated)."""
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    return frames.render(data)


def _write_mp4(out: Path, fps: int, images: Iterable[np.ndarray]) -> None:
    """Encode ``images`` to ``out`` through a temporary file renamed at the end (no half video).

    The writer's result is checked before the rename: imageio does not read ffmpeg's exit
    status, so a failed encode (a full disk) would leave a broken file. The temporary file is
    decoded and must hold every frame; otherwise TwinError (one line) and nothing is left."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.partial{os.getpid()}.mp4")
    writer = _writer(tmp, fps)
    try:
        n, failure = 0, None
        with warnings.catch_warnings():  # see _close: the library's pipe, not a leak of ours
            warnings.simplefilter("ignore", ResourceWarning)
            try:
                for img in images:
                    writer.append_data(img)
                    n += 1
                writer.close()
            except OSError as exc:  # ffmpeg quit: its pipe broke
                failure = _first_line(exc)
            gc.collect()  # the failed generator's frame (and its pipe) freed here, not later
        if failure is not None:  # raised outside the handler: no context keeps the frames alive
            raise TwinError(f"the video writer failed writing {out}: {failure}")
        _check_encoded(tmp, out, n)
        tmp.replace(out)
    except BaseException:
        _close(writer)
        tmp.unlink(missing_ok=True)
        raise


def _close(writer: Any) -> None:
    """Close the imageio writer. imageio-ffmpeg closes ffmpeg's stdin only while ffmpeg runs:
    after ffmpeg quit (a failed encode) the pipe is closed when it is collected, with a
    ResourceWarning that is the library's, not a leak of ours (the error is reported)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResourceWarning)
        writer.close()
        gc.collect()


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]


def _check_encoded(tmp: Path, out: Path, frames: int) -> None:
    """TwinError unless ``tmp`` holds ``frames`` video frames (ffmpeg wrote the whole video):
    ffmpeg itself reads the file back (its stream copied to nowhere, the frames counted)."""
    import re
    import subprocess

    import imageio_ffmpeg

    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(),
        "-nostdin",
        "-i",
        str(tmp),
        "-map",
        "0:v:0",
        "-c",
        "copy",
        "-f",
        "null",
        "-",
    ]
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    except (OSError, subprocess.SubprocessError) as exc:
        raise TwinError(f"the video writer failed: cannot read back {out}: {_first_line(exc)}") from None
    counted = re.findall(r"frame=\s*(\d+)", run.stderr)
    got = int(counted[-1]) if run.returncode == 0 and counted else 0
    if got != frames:
        raise TwinError(f"the video writer failed: {out} holds {got} of {frames} frames (disk full?)")


def render_serve_video(
    path: str | os.PathLike[str], twin: Twin, trace: ServeTrace, config: VideoConfig | None = None
) -> VideoResult:
    """Render ``trace`` (a serve on ``twin``) to an MP4 at ``path``, written atomically."""
    cfg = config if config is not None else VideoConfig()
    out = Path(path)
    if out.suffix.lower() != ".mp4":
        raise TwinError(f"the video file must end in .mp4, got {out}")
    check_camera(twin.model, cfg.camera)
    if trace.qpos.shape[1] != twin.model.nq:
        raise TwinError(
            f"the trace's qpos has {trace.qpos.shape[1]} entries, the twin's model {twin.model.nq}"
        )
    start = time.perf_counter()
    times = frame_times(trace, cfg)
    dt = float(trace.time_s[1] - trace.time_s[0]) if trace.time_s.size > 1 else twin.timestep_s
    idx = np.clip(np.round((times - trace.time_s[0]) / dt).astype(int), 0, trace.time_s.size - 1)
    model = twin.model
    data = mujoco.MjData(model)
    frames = FrameRenderer(model, camera=cfg.camera, width=cfg.width, height=cfg.height)

    def images() -> Iterator[np.ndarray]:
        for t, i in zip(times, idx, strict=True):
            img = _render_state(model, data, frames, trace.qpos[i])
            if cfg.overlay:
                slow = abs(t - trace.t_hit_s) < cfg.slow_window_s
                img = _draw_overlay(img, _overlay_lines(trace, int(i), slow, cfg.slow_factor))
            yield img

    try:
        _write_mp4(out, cfg.fps, images())
    finally:
        frames.close()
    return VideoResult(
        path=out,
        frames=int(times.size),
        duration_s=times.size / cfg.fps,
        camera=cfg.camera,
        wall_s=time.perf_counter() - start,
    )


def _label(img: np.ndarray, text: str) -> np.ndarray:
    """``text`` in the top-right corner of ``img`` (the panel's controller)."""
    from PIL import Image, ImageDraw

    pil = Image.fromarray(img)
    draw = ImageDraw.Draw(pil, "RGBA")
    size = max(10, img.shape[0] // 20)
    font = _font(size)
    w = int(draw.textlength(text, font=font))
    x = img.shape[1] - w - size
    draw.rectangle((x - size // 2, size // 2, img.shape[1] - size // 2, 2 * size), fill=(0, 0, 0, 150))
    draw.text((x, size // 2 + 2), text, font=font, fill=(255, 255, 255, 255))
    return np.asarray(pil)


def render_side_by_side_video(
    path: str | os.PathLike[str],
    twin: Twin,
    traces: dict[str, ServeTrace],
    config: VideoConfig | None = None,
) -> VideoResult:
    """One MP4 of several serves side by side, aligned at their hit times t_h (written atomically).

    Each panel is one serve of ``traces`` (label -> trace, all on ``twin``'s model), filmed from
    the same camera, labelled, with its own overlay; the common clock is t - t_h, real time but
    slowed within the hit window as in :func:`render_serve_video`.
    """
    cfg = config if config is not None else VideoConfig(width=DEFAULT_WIDTH // 2, height=DEFAULT_HEIGHT // 2)
    out = Path(path)
    if out.suffix.lower() != ".mp4":
        raise TwinError(f"the video file must end in .mp4, got {out}")
    if not traces:
        raise TwinError("a side-by-side video needs at least one serve")
    check_camera(twin.model, cfg.camera)
    start = time.perf_counter()
    rel_lo = min(float(tr.time_s[0]) - tr.t_hit_s for tr in traces.values())
    rel_hi = max(float(tr.time_s[-1]) - tr.t_hit_s for tr in traces.values())
    times, t, base = [], rel_lo, 1.0 / cfg.fps
    while t <= rel_hi + 1e-12:  # the common clock, t - t_h
        times.append(t)
        t += base / cfg.slow_factor if abs(t) < cfg.slow_window_s else base
    model = twin.model
    data = mujoco.MjData(model)
    frames = FrameRenderer(model, camera=cfg.camera, width=cfg.width, height=cfg.height)

    def images() -> Iterator[np.ndarray]:
        for t_rel in times:
            panels = []
            for label, tr in traces.items():
                dt = float(tr.time_s[1] - tr.time_s[0]) if tr.time_s.size > 1 else twin.timestep_s
                i = int(np.clip(round((t_rel + tr.t_hit_s - tr.time_s[0]) / dt), 0, tr.time_s.size - 1))
                img = _render_state(model, data, frames, tr.qpos[i])
                if cfg.overlay:
                    slow = abs(t_rel) < cfg.slow_window_s
                    img = _draw_overlay(img, _overlay_lines(tr, i, slow, cfg.slow_factor))
                panels.append(_label(img, label))
            yield np.hstack(panels)

    try:
        _write_mp4(out, cfg.fps, images())
    finally:
        frames.close()
    return VideoResult(
        path=out,
        frames=len(times),
        duration_s=len(times) / cfg.fps,
        camera=cfg.camera,
        wall_s=time.perf_counter() - start,
    )
