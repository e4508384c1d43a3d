"""The shuttle's drop: how far it falls to the hit point and how long it takes (T_drop).

The scene's drop mechanism releases the cork centre :func:`scene_drop_height_m` above its
place at the hit (1.0 m, assets/README.md step 10). A serve may release it from another
height (``ServeConfig.drop_height_m``): the shuttle is then raised (or lowered) by
:func:`drop_raise_m` at the release, and the scheduler measures T_drop for that height.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from badminton_twin.twin.errors import TwinError, require_positive
from badminton_twin.twin.model import Twin, tilt_shuttle

#: :func:`measure_drop_time` gives up when the shuttle has not reached the hit point by then.
DROP_TIMEOUT_S = 5.0


def scene_drop_height_m(twin: Twin) -> float:
    """How far the cork centre falls from the drop mechanism to its place at the hit."""
    m, a = twin.model, twin.addresses
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, a.serve_ready_key)
    mujoco.mj_kinematics(m, d)
    return float(d.site_xpos[a.shuttle_cork_site, 2] - twin.cork_hit_position()[2])


def drop_raise_m(twin: Twin, drop_height_m: float | None) -> float:
    """How much higher than the scene's the shuttle is released for a drop of ``drop_height_m``
    (0 for None, the scene's own)."""
    if drop_height_m is None:
        return 0.0
    return require_positive("drop_height_m", drop_height_m) - scene_drop_height_m(twin)


def _check_stable(d: mujoco.MjData, z: float, t_s: float) -> None:
    """A fall MuJoCo could not simulate (non-finite state, or MuJoCo's own warnings) is an
    unstable model, reported as such, never as a drop time or a timeout."""
    warned = {mujoco.mjtWarning(k).name: int(c) for k, c in enumerate(d.warning.number) if c}
    if warned or not (math.isfinite(z) and np.all(np.isfinite(d.qvel))):
        what = ", ".join(f"{k} x{c}" for k, c in warned.items()) or "non-finite state"
        raise TwinError(
            f"the simulation became unstable while the shuttle fell (at {t_s:.3f} s: {what}); "
            "check the model's masses, inertias and damping"
        )


def measure_drop_time(twin: Twin, tilt_deg: float = 0.0, drop_height_m: float | None = None) -> float:
    """T_drop: time from release until the cork centre falls to its place at the hit
    (:meth:`Twin.cork_hit_position`), the shuttle released with ``tilt_deg`` from
    ``drop_height_m`` above it (None: the scene's drop mechanism).

    Simulated on a scratch copy of the twin's data (the racket at rest), with the shuttle's
    aerodynamics, interpolated between physics steps.
    """
    m = twin.model
    a = twin.addresses
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, a.serve_ready_key)
    d.qpos[a.shuttle_qpos + 2] += drop_raise_m(twin, drop_height_m)
    tilt_shuttle(d.qpos[a.shuttle_qpos + 3 : a.shuttle_qpos + 7], tilt_deg)
    d.eq_active[a.hold_eq] = 0
    mujoco.mj_forward(m, d)
    site = a.shuttle_cork_site
    z_hit = float(twin.cork_hit_position()[2])
    z_prev = float(d.site_xpos[site, 2])
    if z_prev <= z_hit:
        raise TwinError("the shuttle is released below the hit point: check the drop mechanism")
    t_prev = float(d.time)
    stepper = twin.stepper.for_data(d)
    for _ in range(int(DROP_TIMEOUT_S / m.opt.timestep)):
        stepper.step()
        mujoco.mj_kinematics(m, d)  # site_xpos of the state after the step (mj_step leaves the one before)
        z = float(d.site_xpos[site, 2])
        _check_stable(d, z, t_prev)
        if z <= z_hit:
            frac = (z_prev - z_hit) / (z_prev - z)
            return t_prev + frac * (float(d.time) - t_prev)
        z_prev, t_prev = z, float(d.time)
    raise TwinError(f"the shuttle did not reach the hit point within {DROP_TIMEOUT_S:g} s of release")
