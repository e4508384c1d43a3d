"""RBF features and the Gaussian policy's compatible features against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from badminton_twin.learn import GaussianPolicy, LearnError, NormalizedRBF

LOW = np.array([-math.pi / 2, -5 * math.pi])
HIGH = np.array([math.pi / 4, 5 * math.pi])


def _policy(rng: np.random.Generator, learn_sigma: bool = True) -> GaussianPolicy:
    feats = NormalizedRBF(LOW, HIGH, (5, 7))
    return GaussianPolicy(feats, rng.normal(0, 0.1, feats.n_features), 0.3, 0.02, 0.0667, learn_sigma)


def test_features_are_normalized_and_batch_matches_single() -> None:
    f = NormalizedRBF(LOW, HIGH, (9, 17))
    assert f.n_features == 153
    xs = np.random.default_rng(0).uniform(LOW - 1, HIGH + 1, size=(50, 2))
    batch = f.batch(xs)
    for x, row in zip(xs, batch, strict=True):
        psi = f(x)
        assert psi.shape == (153,)
        assert np.all(psi >= 0)
        assert psi.sum() == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(row, psi, rtol=1e-12, atol=1e-15)


def test_features_stay_finite_far_outside_the_box() -> None:
    f = NormalizedRBF(LOW, HIGH, (5, 5))
    psi = f(np.array([100.0, -1e4]))
    assert np.all(np.isfinite(psi))
    assert psi.sum() == pytest.approx(1.0)
    # the nearest centre (q high corner, qdot low corner) takes everything
    assert np.argmax(psi) == int(np.argmin(np.linalg.norm(f.centres() - [math.pi / 4, -5 * math.pi], axis=1)))


def test_centre_of_a_feature_is_its_peak() -> None:
    f = NormalizedRBF(LOW, HIGH, (5, 7))
    c = f.centres()
    for i in (0, 8, 17, 34):
        assert np.argmax(f(c[i])) == i


def test_feature_jacobian_matches_finite_differences() -> None:
    f = NormalizedRBF(LOW, HIGH, (6, 9), width_factor=1.3)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.uniform(LOW, HIGH)
        jac = f.jacobian(x)
        for d in range(2):
            hstep = 1e-6 * (HIGH[d] - LOW[d])
            e = np.zeros(2)
            e[d] = hstep
            fd = (f(x + e) - f(x - e)) / (2 * hstep)
            np.testing.assert_allclose(jac[:, d], fd, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("learn_sigma", [True, False])
def test_compatible_features_are_the_log_likelihood_gradient(learn_sigma: bool) -> None:
    rng = np.random.default_rng(2)
    pol = _policy(rng, learn_sigma)
    for _ in range(5):
        x = rng.uniform(LOW, HIGH)
        u = pol.mean(x) + pol.sigma * rng.normal()
        g = pol.grad_log_prob(x, u)
        assert g.shape == (pol.n_params,)
        p0 = pol.params()
        fd = np.empty_like(p0)
        for i in range(p0.size):
            for sgn, store in ((1, "plus"), (-1, "minus")):
                p = p0.copy()
                p[i] += sgn * 1e-6
                pol.set_params(p)
                if store == "plus":
                    lp = pol.log_prob(x, u)
                else:
                    lm = pol.log_prob(x, u)
            fd[i] = (lp - lm) / 2e-6
        pol.set_params(p0)
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)


def test_sigma_stays_in_the_band_and_inverts() -> None:
    for eta in (-50.0, -3.0, 0.0, 2.0, 50.0):
        s = GaussianPolicy(NormalizedRBF([0], [1], [2]), np.zeros(2), eta, 0.02, 0.0667).sigma
        assert 0.02 <= s <= 0.0667
    eta = GaussianPolicy.eta_for_sigma(0.05, 0.02, 0.0667)
    assert GaussianPolicy(
        NormalizedRBF([0], [1], [2]), np.zeros(2), eta, 0.02, 0.0667
    ).sigma == pytest.approx(0.05)


def test_log_prob_is_the_gaussian_density() -> None:
    rng = np.random.default_rng(3)
    pol = _policy(rng)
    x = np.array([-0.5, 1.0])
    mu, s = pol.mean(x), pol.sigma
    u = mu + 0.7 * s
    assert math.exp(pol.log_prob(x, u)) == pytest.approx(math.exp(-0.5 * 0.49) / (s * math.sqrt(2 * math.pi)))


@pytest.mark.parametrize(
    "args",
    [
        ([0.0], [1.0, 2.0], [3]),  # length mismatch
        ([1.0], [0.0], [3]),  # high < low
        ([0.0], [1.0], [1]),  # too few centres
        ([0.0], [math.inf], [3]),  # unbounded
    ],
)
def test_bad_feature_boxes_are_refused(args) -> None:
    with pytest.raises(LearnError):
        NormalizedRBF(*args)
