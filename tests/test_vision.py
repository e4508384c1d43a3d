"""The stereo camera (twin.camera) and the shuttle filter (control.shuttle_filter) against physics."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.stats import chi2

from badminton_twin.control.shuttle_filter import ShuttleFilter, ShuttleFilterConfig, fall_crossing
from badminton_twin.twin import Twin, TwinError
from badminton_twin.twin.camera import CameraConfig, StereoCamera, pixel_noise_for_depth_noise


def _fall(twin: Twin, offset: tuple[float, float, float], tilt_deg: float, n: int = 520):
    """The twin's own fall (MuJoCo, the shuttle's aerodynamics): times, cork positions, and
    the interpolated crossing (time, point) of the cork-hit plane."""
    m, d = twin.model, twin.data
    twin.reset()
    twin.lock_axes(True)
    twin.release_shuttle(np.asarray(offset, dtype=float), tilt_deg)
    ts, ps = np.empty(n), np.empty((n, 3))
    for i in range(n):
        mujoco.mj_kinematics(m, d)
        ts[i], ps[i] = d.time, twin.shuttle_cork_position()
        twin.step()
    zp = float(twin.cork_hit_position()[2])
    i = int(np.argmax(ps[:, 2] < zp))
    f = (ps[i - 1, 2] - zp) / (ps[i - 1, 2] - ps[i, 2])
    return ts, ps, ts[i - 1] + f * (ts[i] - ts[i - 1]), ps[i - 1] + f * (ps[i] - ps[i - 1]), zp


@pytest.fixture(scope="module")
def falls(twin: Twin):
    return {
        "straight": _fall(twin, (0.03, -0.04, 0.0), 0.0),
        "tilted": _fall(twin, (-0.02, 0.03, 0.0), 30.0),
    }


def _track(fall, camera: CameraConfig, seed: int, filt: ShuttleFilter, ahead_s: float = 0.150):
    """Frames of ``fall`` through ``camera`` into ``filt``; the crossing predicted ``ahead_s``
    before the actual one (with the frames the filter has by then)."""
    ts, ps, tc, _, zp = fall
    cam = StereoCamera(camera, np.random.default_rng(seed))
    for t, p in zip(ts, ps, strict=True):
        if t >= tc - ahead_s and filt.started:
            return filt.crossing(zp)
        if cam.due(t):
            cam.expose(t, p)
        for fr in cam.available(t):
            filt.update(fr.time_s, fr.position_m, fr.covariance_m2)
    raise AssertionError("no prediction")  # pragma: no cover


# ---------------------------------------------------------------------------- the camera
def test_stereo_depth_error_grows_with_depth_squared() -> None:
    """Triangulated points of a fixed point: depth std ~ Z^2 sqrt(2) s / (f b), across ~ Z s / f
    (rows) and Z s / (sqrt(2) f) (columns, the two images' mean),
    and the frame's covariance is the sample covariance (the linearised triangulation)."""
    rng = np.random.default_rng(3)
    stds = {}
    for dist in (1.0, 2.0):
        cfg = CameraConfig(position_m=(0.54 + dist, 0.0, 1.65), look_at_m=(0.54, 0.0, 1.65))
        cam = StereoCamera(cfg, rng)
        pts = np.array([cam.measure(np.array([0.54, 0.0, 1.65]))[0] for _ in range(4000)])
        _, cov = cam.measure(np.array([0.54, 0.0, 1.65]))
        depth = dist * dist * math.sqrt(2) * cfg.pixel_noise_px / (cfg.focal_px * cfg.baseline_m)
        across = dist * cfg.pixel_noise_px / cfg.focal_px  # the image's rows; columns: the pair's mean
        s = pts.std(axis=0)
        assert s[0] == pytest.approx(depth, rel=0.06)  # the camera looks along -x: depth is x
        assert s[1] == pytest.approx(across / math.sqrt(2), rel=0.06)  # image columns: world y
        assert s[2] == pytest.approx(across, rel=0.06)  # image rows: world z
        assert np.sqrt(np.diag(cov)) == pytest.approx(s, rel=0.06)
        assert pts.mean(axis=0) == pytest.approx([0.54, 0.0, 1.65], abs=4 * depth / math.sqrt(4000))
        stds[dist] = s
    assert stds[2.0][0] / stds[1.0][0] == pytest.approx(4.0, rel=0.1)


def test_default_camera_gives_millimetres_at_the_shuttle() -> None:
    cfg = CameraConfig()
    assert 0.003 <= cfg.depth_noise_m <= 0.005
    assert pixel_noise_for_depth_noise(cfg, cfg.depth_noise_m) == pytest.approx(cfg.pixel_noise_px)


def test_frames_rate_latency_dropouts() -> None:
    """150 Hz frames exposed on the physics grid, each handed out 10 ms later, ~2 % lost."""
    cfg = CameraConfig(dropout=0.2)
    cam = StereoCamera(cfg, np.random.default_rng(5))
    got = []
    for i in range(20001):  # 20 s at 1 ms
        t = i * 1e-3
        if cam.due(t):
            cam.expose(t, np.array([0.54, 0.0, 1.65]))
        for fr in cam.available(t):
            assert t >= fr.available_s - 1e-12
            assert fr.available_s == pytest.approx(fr.time_s + 0.010)
            assert t - fr.available_s < 1e-3 + 1e-12
            got.append(fr)
    assert cam.exposed == pytest.approx(20.0 * 150.0, abs=2)
    p = cam.dropped / cam.exposed
    assert abs(p - 0.2) < 4 * math.sqrt(0.2 * 0.8 / cam.exposed)
    in_flight = cam.available(math.inf)
    assert 0 < len(in_flight) <= 2  # the last 10 ms
    assert len(got) + len(in_flight) == cam.exposed - cam.dropped
    gaps = np.diff([f.time_s for f in got])
    assert gaps.min() >= 0.006 - 1e-9


@pytest.mark.parametrize(
    "kw", [{"rate_hz": 0.0}, {"dropout": 1.0}, {"pixel_noise_px": -1.0}, {"position_m": (0.54, 0.0145, 1.65)}]
)
def test_bad_camera_settings(kw) -> None:
    with pytest.raises(TwinError):
        CameraConfig(**kw)


# ---------------------------------------------------------------------------- the filter
@pytest.mark.parametrize(
    "state", [(2.0, -0.05, 0.209), (1.6, -3.0, 0.2), (1.3, -4.0, 0.25), (2.1, 0.01, 0.21)]
)
def test_crossing_jacobian_is_the_closed_forms_derivative(state) -> None:
    """The crossing's Jacobian (closed form) against central differences of the crossing time
    and reach (early in the fall, mid-fall, late, and rising: v_z > 0 clamps phi at 0)."""
    from badminton_twin.control.shuttle_filter import time_and_reach_jacobian

    pz, vz, beta = state
    _, _, dt, df = time_and_reach_jacobian(pz, vz, beta, 1.15)
    for i, d in enumerate((1e-6, 1e-6, 1e-6 * beta)):
        hi, lo = [pz, vz, beta], [pz, vz, beta]
        hi[i] += d
        lo[i] -= d
        x_hi = np.array([0.0, 0.0, hi[0], 1.0, 0.0, hi[1], hi[2]])
        x_lo = np.array([0.0, 0.0, lo[0], 1.0, 0.0, lo[1], lo[2]])
        (t1, f1, _), (t0, f0, _) = fall_crossing(x_hi, 1.15), fall_crossing(x_lo, 1.15)
        if vz > 0 and i == 1:
            continue  # at the clamp: one-sided
        assert dt[i] == pytest.approx((t1 - t0) / (2 * d), rel=1e-5, abs=1e-8)
        assert df[i] == pytest.approx((f1 - f0) / (2 * d), rel=1e-5, abs=1e-8)


def test_prepared_prediction_is_the_same_estimate(falls) -> None:
    """``prepare()`` in the periods between frames (the prediction to the next frame's possible
    times, computed ahead) leaves the estimates as they are without it, to rounding, also
    across dropped frames (20 % here) and the camera's 6 and 7 ms intervals on the 1 ms grid."""
    ts, ps, _, _, zp = falls["tilted"]
    cam_a = StereoCamera(CameraConfig(dropout=0.2), np.random.default_rng(8))
    cam_b = StereoCamera(CameraConfig(dropout=0.2), np.random.default_rng(8))
    a, b = ShuttleFilter(), ShuttleFilter()
    prepared = 0
    for t, p in zip(ts[:480], ps[:480], strict=True):
        for cam, filt in ((cam_a, a), (cam_b, b)):
            if cam.due(t):
                cam.expose(t, p)
            frames = cam.available(t)
            for fr in frames:
                filt.update(fr.time_s, fr.position_m, fr.covariance_m2)
            if filt is b and not frames:
                prepared += b.prepare()
    assert prepared > 40
    assert a.frames == b.frames > 40
    assert b.x == pytest.approx(a.x, rel=1e-9, abs=1e-12)
    assert b.p == pytest.approx(a.p, rel=1e-6, abs=1e-15)
    ca, cb = a.crossing(zp), b.crossing(zp)
    assert ca is not None
    assert cb is not None
    assert cb.time_s == pytest.approx(ca.time_s, abs=1e-12)


def test_closed_form_crossing_matches_integrated_fall() -> None:
    """The closed-form crossing against a fine RK4 integration of the same flight model."""
    beta = 9.81 / 6.85**2
    x = np.array([0.5, 0.02, 1.8, 0.04, -0.03, -2.0, beta])
    t_c, x_c, y_c = fall_crossing(x, 1.15)
    s, h, t = x.copy(), 1e-5, 0.0
    while s[2] > 1.15:
        prev, tp = s.copy(), t
        v = s[3:6]
        a = np.array([0, 0, -9.81]) - beta * np.linalg.norm(v) * v
        s[:3] += h * v + 0.5 * h * h * a
        s[3:6] += h * a
        t += h
    f = (prev[2] - 1.15) / (prev[2] - s[2])
    assert t_c == pytest.approx(tp + f * h, abs=2e-6)
    assert x_c == pytest.approx(prev[0] + f * (s[0] - prev[0]), abs=2e-5)
    assert y_c == pytest.approx(prev[1] + f * (s[1] - prev[1]), abs=2e-5)


@pytest.mark.parametrize("which", ["straight", "tilted"])
def test_noise_free_frames_recover_the_crossing(falls, which) -> None:
    """On exact frames of the twin's fall (release point and time unknown to the filter), the
    crossing predicted 150 ms ahead is the fall's own to 1 mm and 0.5 ms. The tilted fall (the
    shuttle turning cork-down, its drag changing) needs a filter that follows the frames more
    closely than the default's (0.87 ms off with it): acceleration noise 0.3 m/s^2."""
    fall = falls[which]
    cfg = ShuttleFilterConfig() if which == "straight" else ShuttleFilterConfig(accel_noise_m_s2=0.3)
    _, _, tc, pc, _ = fall
    cam = CameraConfig(pixel_noise_px=0.0, dropout=0.0)
    for ahead in (0.150, 0.030):
        pred = _track(fall, cam, 0, ShuttleFilter(cfg), ahead)
        assert pred is not None
        assert abs(pred.time_s - tc) < 0.5e-3
        assert np.linalg.norm(pred.point_m[:2] - pc[:2]) < 1e-3


def test_crossing_covariance_is_consistent(falls) -> None:
    """NEES of the crossing (time, x, y) predicted 150 ms ahead, over 100 noisy camera runs of
    the axis-aligned fall (the filter's process noise set to that fall's, almost none), lies
    in its two-sided 95 % chi-square band. The prior on the horizontal velocity is the loose
    0.02 m/s: repeating one fall repeats its velocity (0, the prior's mean), so a prior that
    dominates the estimate (the default 2 mm/s) would show a covariance larger than the
    errors (x: 0.49 of its chi-square mean) without being wrong across falls."""
    fall = falls["straight"]
    _, _, tc, pc, _ = fall
    cfg = ShuttleFilterConfig(
        accel_noise_m_s2=1e-4,
        horizontal_accel_noise_m_s2=1e-4,
        side_accel_noise_m_s2=0.0,
        drag_walk_rel=1e-4,
        initial_horizontal_velocity_std_m_s=0.02,
    )
    runs = 100
    nees = []
    for seed in range(runs):
        pred = _track(fall, CameraConfig(), 1000 + seed, ShuttleFilter(cfg))
        assert pred is not None
        e = np.array([pred.time_s - tc, *(pred.point_m[:2] - pc[:2])])
        nees.append(float(e @ np.linalg.solve(pred.covariance, e)))
    lo, hi = chi2.ppf([0.025, 0.975], 3 * runs) / runs
    assert lo <= np.mean(nees) <= hi, (np.mean(nees), lo, hi)


# ---------------------------------------------------------------------------- the serve
@pytest.fixture(scope="module")
def vision_mpc(twin: Twin):
    from badminton_twin.control.vision_mpc import vision_mpc_controller
    from badminton_twin.twin import ServeTask

    return vision_mpc_controller(twin, ServeTask())


def test_vision_serve_moves_the_rail_and_hits_the_sweet_spot(twin: Twin, vision_mpc) -> None:
    """A release 4 cm off in both horizontal directions and 5 cm higher than the robot is told:
    the drop-sensor MPC misses the sweet spot by centimetres, the vision MPC moves the rail
    by the x offset (and holds it from the motion's start), turns the hit angle by the y
    offset and hits within 1 cm of the sweet spot."""
    from badminton_twin.control.mpc import mpc_controller
    from badminton_twin.control.vision_mpc import sweep_geometry
    from badminton_twin.twin import ServeConfig, ServeRunner, ServeTask

    cfg = ServeConfig(release_offset_m=(0.04, 0.04, 0.0), drop_height_error_m=0.05)
    runner = ServeRunner(twin, cfg)
    res = runner.run(vision_mpc, np.random.default_rng(7))
    s = res.score
    assert s.intercepted
    assert not s.buffer_entered
    assert s.contact_offset_m is not None
    assert s.contact_offset_m < 0.01
    geo = sweep_geometry(twin)
    cork = np.asarray(geo.cork_hit_m) + np.asarray(cfg.release_offset_m)  # it falls straight
    start = res.trace.time_s.searchsorted(s.start_time_s)
    rail = res.trace.qpos[start:, twin.addresses.rail_qpos]
    assert rail[0] == pytest.approx(geo.rail_for(cork), abs=0.003)  # the sweep through the cork
    assert np.ptp(rail) < 1e-3  # locked from the motion's start
    x = res.trace.qpos[:start, twin.addresses.rail_qpos]
    v = np.diff(x) / twin.timestep_s
    cfg_v = vision_mpc.config
    assert np.abs(v).max() <= 1.05 * cfg_v.rail_speed_m_s  # the profile within its limits
    assert np.abs(np.diff(v)).max() / twin.timestep_s <= 1.05 * cfg_v.rail_accel_m_s2
    q_star = math.atan2(cork[1], cork[0] - rail[0]) - math.atan2(geo.cork_hit_m[1], geo.cork_hit_m[0])
    assert vision_mpc.target_hit_angle_rad() == pytest.approx(q_star, abs=0.005)
    assert s.predicted_hit_time_error_s is not None
    assert s.predicted_hit_time_error_s < 0.002
    assert s.predicted_hit_point_error_m is not None
    assert s.predicted_hit_point_error_m < 0.005
    blind = runner.run(mpc_controller(twin, ServeTask()), np.random.default_rng(7)).score
    assert blind.contact_offset_m is None or blind.contact_offset_m > 0.03
    assert blind.predicted_hit_time_error_s is None
    assert twin.model.eq_data[twin.model.equality("lock_rail").id, 0] == 0.0  # the lock back home


def test_serve_command_sensing(capsys) -> None:
    """``serve --sensing vision`` scores the camera's prediction; the default (drop-sensor)
    prints the keys as null; a wrong choice or kind is one line and exit 2."""
    import json

    from badminton_twin.cli import main

    assert main(["serve", "--controller", "mpc", "--sensing", "vision", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["intercepted"]
    assert 0.0 <= d["predicted_hit_time_error_s"] < 0.002
    assert 0.0 <= d["predicted_hit_point_error_m"] < 0.005
    assert main(["serve", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["predicted_hit_time_error_s"] is None
    assert d["predicted_hit_point_error_m"] is None
    for argv in (["--controller", "mpc", "--sensing", "eyes"], ["--sensing", "vision"]):
        assert main(["serve", *argv]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_vision_serve_recording(tmp_path) -> None:
    """``serve --sensing vision --rrd``: a valid recording with the camera's frames, the estimate
    and the predicted crossing (each with its uncertainty) and the prediction over time."""
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    from badminton_twin.cli import main

    rrd = tmp_path / "vision.rrd"
    assert main(["serve", "--controller", "mpc", "--sensing", "vision", "--rrd", str(rrd)]) == 0
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    run = subprocess.run(
        [exe, "rrd", "verify", str(rrd)], capture_output=True, text=True, env=env, timeout=120
    )
    assert run.returncode == 0, run.stderr
    printed = subprocess.run(
        [exe, "rrd", "print", "-vv", str(rrd)], capture_output=True, text=True, env=env, timeout=120
    ).stdout
    root = "/serves/mpc-vision"
    for entity in ("frames", "frames/sigma", "estimate", "estimate/sigma", "crossing"):
        assert f"{root}/world/vision/{entity}" in printed, entity
    assert f"{root}/plots/vision/hit_time_ms" in printed


def test_bad_scene_for_the_camera() -> None:
    """A shuttle behind the camera, or a non-finite untold drop error: one TwinError."""
    from badminton_twin.twin import ServeConfig

    cam = StereoCamera(CameraConfig(), np.random.default_rng(0))
    with pytest.raises(TwinError, match="behind the camera"):
        cam.measure(np.array([3.0, 0.0, 1.65]))
    with pytest.raises(TwinError, match="drop_height_error_m"):
        ServeConfig(drop_height_error_m=math.nan)
