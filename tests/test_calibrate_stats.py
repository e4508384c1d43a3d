"""The calibration's sensor bootstrap against closed forms (issue 22)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from badminton_twin.control.calibrate_stats import SENSOR_DRAWS, interval_covariance, sensor_covariance
from badminton_twin.control.measurement_log import MeasurementLog


def _log(q: np.ndarray, **meta: object) -> MeasurementLog:
    n = q.size
    return MeasurementLog(np.arange(n) * 1e-3, np.zeros(n), q, None, None, 1e-3, "steps", None, dict(meta))


def test_an_axis_at_rest_reads_one_count_whose_offset_is_uniform():
    """Fitting an angle offset to a log at rest: the reading is one count, wherever the axis
    sits between two, so the offset's standard deviation is a count over sqrt(12)."""
    q = np.full(2000, -0.3927)
    log = _log(q, counts_per_rev=4096)
    jac = np.ones((q.size, 1))
    cov, _ = sensor_covariance(jac, [q], [log], [1.0], np.random.default_rng(1))
    count = 2 * math.pi / 4096
    se = 1.0 / math.sqrt(2 * (SENSOR_DRAWS - 1))  # relative standard error of a sd
    assert math.sqrt(cov[0, 0]) == pytest.approx(count / math.sqrt(12), rel=4 * se)


def test_white_angle_noise_gives_the_mean_its_standard_error():
    q = np.linspace(-0.5, 0.5, 4000)
    log = _log(q, angle_noise_std_rad=2e-3)
    cov, _ = sensor_covariance(np.ones((q.size, 1)), [q], [log], [1.0], np.random.default_rng(2))
    se = 1.0 / math.sqrt(2 * (SENSOR_DRAWS - 1))
    assert math.sqrt(cov[0, 0]) == pytest.approx(2e-3 / math.sqrt(q.size), rel=4 * se)


def test_a_residual_the_sensor_cannot_explain_adds_its_newey_west_share():
    """An exact sensor and a residual of 1 mrad: all of it is model error (share 1); a
    residual within the encoder's floor adds none."""
    rng = np.random.default_rng(3)
    q = np.linspace(-0.5, 0.5, 3000)
    jac = np.column_stack([np.ones(q.size), q])
    exact = _log(q)
    resid = 1e-3 * rng.standard_normal(q.size)
    cov, share = interval_covariance([exact], [1.0], jac, resid, [q], rng)
    assert share == 1.0
    assert cov[0, 0] > 0.0
    coarse = _log(q, counts_per_rev=4096)
    count = 2 * math.pi / 4096
    small = count / math.sqrt(12) * 0.5 * rng.uniform(-1, 1, q.size)
    _, share = interval_covariance([coarse], [1.0], jac, small, [q], rng)
    assert share == 0.0
