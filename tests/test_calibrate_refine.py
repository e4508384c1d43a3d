"""The refinement's Jacobians against what the hit axis's physics says (issue 22)."""

from __future__ import annotations

import math

import numpy as np

from badminton_twin.control.calibrate import FREE_KEYS, Replayer
from badminton_twin.control.calibrate_refine import START_UNIT_RAD, Refinement
from badminton_twin.control.excite import Excitation, run_on_twin
from badminton_twin.control.measurement_log import MeasurementLog
from badminton_twin.twin import EncoderConfig, ModelVariation, Twin
from badminton_twin.twin.experiment import ExperimentLoop

FIXED = {"drive_gain_scale": 1.0, "bearing_friction_scale": 1.0}


def _refinement(truth: ModelVariation) -> tuple[Refinement, np.ndarray]:
    """A 1.5 s log of doublets and a 5-20 Hz sweep (the flex mode) under a weak PD loop,
    played on ``truth`` with an ideal sensor, and the refinement at ``truth``."""
    t = np.arange(1500) * 1e-3
    ref = np.where(t < 0.3, 0.05 * np.sign(np.sin(2 * math.pi * 5 * t)), 0.0)
    ref = ref + np.where(t >= 0.3, 0.03 * np.sin(2 * math.pi * (5 * (t - 0.3) + 6.25 * (t - 0.3) ** 2)), 0.0)
    loop = ExperimentLoop("pd_position", kp=0.015, kd=0.011, centre_rad=-0.4)
    exc = Excitation("steps", ref, loop, 0.001, -0.4, {})
    cols, meta, _ = run_on_twin(exc, Twin(variation=truth), EncoderConfig(), np.random.default_rng(0), 1)
    log = MeasurementLog(
        cols["t_s"], cols["u_V"], cols["q_rad"], None, cols["ref"], 0.001, "steps", loop, meta, "s"
    )
    scale = [1.0 / (float(np.ptp(log.q_rad)) * math.sqrt(log.q_rad.size))]
    x = np.concatenate([np.log([getattr(truth, k) for k in FREE_KEYS]), [0.0]])
    return Refinement(Replayer(), [log], FREE_KEYS, FIXED, scale, 1.0), x


def test_a_start_offset_shifts_the_whole_replay_one_for_one():
    """No force on the hit axis depends on where it is (the flex spring acts between hub and
    racket, friction on the speed): the start angle's column is START_UNIT_RAD times the
    residual's scale in every row, one-sided or central."""
    ref, x = _refinement(ModelVariation(rotor_inertia_scale=1.1, coulomb_friction_scale=0.9))
    r = ref.residual(x)
    expected = START_UNIT_RAD * ref.scale[0]
    for central in (False, True):
        col = ref.jacobian(x, r, central=central)[:, -1]
        assert np.allclose(col, expected, rtol=1e-5, atol=0.0), (central, col.min(), col.max())


def test_central_and_one_sided_slopes_agree_where_the_replay_is_smooth():
    """With (all but) no Coulomb friction there is no stick-slip, and the replay is smooth in
    every factor: the central differences over 1e-4 and the one-sided ones over 1e-5 give the
    same columns to a fraction of a per cent (each a difference quotient of the same slope);
    a sign or a factor of two wrong in either would be 100 % off."""
    ref, x = _refinement(ModelVariation(coulomb_friction_scale=1e-6, racket_inertia_scale=1.1))
    keep = [i for i, k in enumerate(FREE_KEYS) if k != "coulomb_friction_scale"]
    r = ref.residual(x)
    fwd = ref.jacobian(x, r)
    cen = ref.jacobian(x, r, central=True)
    rel = np.linalg.norm(cen - fwd, axis=0) / np.linalg.norm(cen, axis=0)
    assert np.all(rel[keep] < 5e-3), dict(zip(FREE_KEYS, rel, strict=False))
