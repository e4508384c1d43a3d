"""Normalized radial basis features over a state box, and the Gaussian RBF policy.

Features (Section IV-B: "the basis functions of the policy psi(x) and the value function
phi(x) are both radial basis functions"): Gaussian bumps on a regular grid over the box
``[low, high]`` (coordinates scaled to [0, 1] first, so q in rad and qdot in rad/s weigh
alike), normalized to sum to one:

    g_i(x)   = exp(-1/2 sum_d ((s_d(x) - c_id) / w_d)^2),   s_d(x) = (x_d - low_d) / (high_d - low_d)
    psi_i(x) = g_i(x) / sum_j g_j(x)

Centres c_i include the box edges; the width w_d is ``width_factor`` grid spacings. A
Gaussian on a grid is a product of one-dimensional Gaussians, so g is computed as a
Kronecker product of small vectors, each divided by its maximum first (the normalization
cancels that scale), which keeps psi finite far outside the box (it tends to the nearest
centre's indicator).

Policy: pi(u | x) = N(u; psi(x)^T theta, sigma^2), with the exploration sigma itself a
parameter, ``sigma = sigma_min + (sigma_max - sigma_min) * logistic(eta)`` (see
:mod:`learn.mnac` for why). The compatible features of Algorithm 1 are the
log-likelihood gradient:

    d log pi / d theta = psi(x) (u - mu) / sigma^2
    d log pi / d eta   = ((u - mu)^2 / sigma^2 - 1) / sigma * d sigma / d eta
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from badminton_twin.learn.errors import LearnError


def _as_float_vector(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise LearnError(f"{name} must be a list of numbers: {exc}") from None
    if not np.all(np.isfinite(arr)):
        raise LearnError(f"{name} must be finite, got {arr.tolist()}")
    return arr


class NormalizedRBF:
    """Normalized Gaussian radial basis features on a grid over ``[low, high]``."""

    def __init__(
        self,
        low: Sequence[float] | np.ndarray,
        high: Sequence[float] | np.ndarray,
        n_centres: Sequence[int],
        width_factor: float = 1.0,
    ) -> None:
        self.low = _as_float_vector("low", low)
        self.high = _as_float_vector("high", high)
        self.n_centres = tuple(int(n) for n in n_centres)
        if not (self.low.size == self.high.size == len(self.n_centres)) or self.low.size == 0:
            raise LearnError(
                f"low, high and n_centres must have the same positive length, got "
                f"{self.low.size}, {self.high.size}, {len(self.n_centres)}"
            )
        if not np.all(self.high > self.low):
            raise LearnError(
                f"the box needs high > low, got low={self.low.tolist()} high={self.high.tolist()}"
            )
        if any(n < 2 for n in self.n_centres):
            raise LearnError(f"every dimension needs at least 2 RBF centres, got {self.n_centres}")
        if not (math.isfinite(width_factor) and width_factor > 0.0):
            raise LearnError(f"width_factor must be positive, got {width_factor}")
        self.width_factor = float(width_factor)
        self.dim = self.low.size
        self.n_features = int(np.prod(self.n_centres))
        self._span = self.high - self.low
        self._centres_1d = [np.linspace(0.0, 1.0, n) for n in self.n_centres]
        self._width_1d = [self.width_factor / (n - 1) for n in self.n_centres]

    # ------------------------------------------------------------------ values
    def _factors(self, x: np.ndarray) -> list[np.ndarray]:
        s = (x - self.low) / self._span
        out = []
        for d in range(self.dim):
            e = (s[d] - self._centres_1d[d]) / self._width_1d[d]
            logg = -0.5 * e * e
            out.append(np.exp(logg - logg.max()))
        return out

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """psi(x), shape (n_features,), non-negative, summing to one."""
        f = self._factors(np.asarray(x, dtype=np.float64))
        g = f[0]
        for fd in f[1:]:
            g = np.multiply.outer(g, fd).ravel()
        return g / g.sum()

    def batch(self, xs: np.ndarray) -> np.ndarray:
        """psi of every row of ``xs`` (shape (N, dim)) -> (N, n_features)."""
        xs = np.asarray(xs, dtype=np.float64).reshape(-1, self.dim)
        s = (xs - self.low) / self._span
        g = np.ones((xs.shape[0], 1))
        for d in range(self.dim):
            e = (s[:, d : d + 1] - self._centres_1d[d][None, :]) / self._width_1d[d]
            logg = -0.5 * e * e
            fd = np.exp(logg - logg.max(axis=1, keepdims=True))
            g = (g[:, :, None] * fd[:, None, :]).reshape(xs.shape[0], -1)
        return g / g.sum(axis=1, keepdims=True)

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """d psi / d x, shape (n_features, dim)."""
        x = np.asarray(x, dtype=np.float64)
        psi = self(x)
        s = (x - self.low) / self._span
        grids = np.meshgrid(*self._centres_1d, indexing="ij")
        jac = np.empty((self.n_features, self.dim))
        for d in range(self.dim):
            c = grids[d].ravel()
            dlogg = -(s[d] - c) / self._width_1d[d] ** 2 / self._span[d]
            jac[:, d] = psi * (dlogg - psi @ dlogg)
        return jac

    def centres(self) -> np.ndarray:
        """The centres in state units, shape (n_features, dim), in feature order."""
        grids = np.meshgrid(*self._centres_1d, indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1) * self._span + self.low

    # ------------------------------------------------------------------ (de)serialization
    def to_dict(self) -> dict[str, Any]:
        return {
            "low": self.low.tolist(),
            "high": self.high.tolist(),
            "n_centres": list(self.n_centres),
            "width_factor": self.width_factor,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> NormalizedRBF:
        try:
            return cls(d["low"], d["high"], d["n_centres"], float(d.get("width_factor", 1.0)))
        except (KeyError, TypeError) as exc:
            raise LearnError(f"bad RBF feature description: {exc!r}") from None


def _logistic(eta: float) -> float:
    if eta >= 0.0:
        return 1.0 / (1.0 + math.exp(-eta))
    e = math.exp(eta)
    return e / (1.0 + e)


@dataclass
class GaussianPolicy:
    """pi(u | x) = N(u; psi(x)^T theta, sigma^2), sigma = sigma_min + (sigma_max - sigma_min) logistic(eta).

    ``learn_sigma`` says whether eta is a learned parameter (its compatible feature is
    appended to the theta ones) or fixed.
    """

    features: NormalizedRBF
    theta: np.ndarray
    eta: float
    sigma_min: float
    sigma_max: float
    learn_sigma: bool = True

    def __post_init__(self) -> None:
        self.theta = np.asarray(self.theta, dtype=np.float64).ravel().copy()
        if self.theta.shape != (self.features.n_features,):
            raise LearnError(
                f"theta has {self.theta.size} entries, the features need {self.features.n_features}"
            )
        if not (0.0 < self.sigma_min <= self.sigma_max) or not math.isfinite(self.sigma_max):
            raise LearnError(f"need 0 < sigma_min <= sigma_max, got {self.sigma_min}, {self.sigma_max}")
        self.eta = float(self.eta)
        if not math.isfinite(self.eta) or not np.all(np.isfinite(self.theta)):
            raise LearnError("policy parameters must be finite")

    # ------------------------------------------------------------------ sigma(eta)
    @staticmethod
    def eta_for_sigma(sigma: float, sigma_min: float, sigma_max: float) -> float:
        """The eta giving ``sigma`` (clipped just inside the open interval)."""
        if sigma_max == sigma_min:
            return 0.0
        p = (sigma - sigma_min) / (sigma_max - sigma_min)
        p = min(max(p, 1e-6), 1.0 - 1e-6)
        return math.log(p / (1.0 - p))

    @property
    def sigma(self) -> float:
        return self.sigma_min + (self.sigma_max - self.sigma_min) * _logistic(self.eta)

    @property
    def dsigma_deta(self) -> float:
        p = _logistic(self.eta)
        return (self.sigma_max - self.sigma_min) * p * (1.0 - p)

    @property
    def n_params(self) -> int:
        """Length of the compatible-feature vector (theta, and eta when learned)."""
        return self.features.n_features + (1 if self.learn_sigma else 0)

    def params(self) -> np.ndarray:
        return np.append(self.theta, self.eta) if self.learn_sigma else self.theta.copy()

    def set_params(self, p: np.ndarray) -> None:
        p = np.asarray(p, dtype=np.float64)
        n = self.features.n_features
        self.theta = p[:n].copy()
        if self.learn_sigma:
            self.eta = float(p[n])

    def copy(self) -> GaussianPolicy:
        return GaussianPolicy(
            self.features, self.theta.copy(), self.eta, self.sigma_min, self.sigma_max, self.learn_sigma
        )

    # ------------------------------------------------------------------ the distribution
    def mean(self, x: np.ndarray) -> float:
        """The deterministic action psi(x)^T theta."""
        return float(self.features(x) @ self.theta)

    def log_prob(self, x: np.ndarray, u: float) -> float:
        s = self.sigma
        e = (u - self.mean(x)) / s
        return -0.5 * e * e - math.log(s) - 0.5 * math.log(2.0 * math.pi)

    def compatible_features(self, psi: np.ndarray, u: np.ndarray) -> np.ndarray:
        """grad log pi for rows psi (N, n) and actions u (N,) -> (N, n_params)."""
        psi = np.atleast_2d(psi)
        u = np.asarray(u, dtype=np.float64).reshape(-1)
        s = self.sigma
        d = u - psi @ self.theta
        g = psi * (d / (s * s))[:, None]
        if self.learn_sigma:
            g_eta = ((d * d) / (s * s) - 1.0) / s * self.dsigma_deta
            g = np.concatenate([g, g_eta[:, None]], axis=1)
        return g

    def grad_log_prob(self, x: np.ndarray, u: float) -> np.ndarray:
        """grad log pi(u | x) with respect to (theta[, eta]), shape (n_params,)."""
        return self.compatible_features(self.features(x)[None, :], np.array([u]))[0]
