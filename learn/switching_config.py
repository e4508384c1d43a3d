"""The switching learner's settings (:class:`SwitchingConfig`); why each is what it is: the
module docstring of :mod:`badminton_twin.learn.switching`."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from badminton_twin.learn.errors import LearnError

#: The fields added after the first release, with the values its runs had (no perturbation
#: but the action noise): a checkpoint without them resumes as the run it was.
LEGACY_VALUES: dict[str, Any] = {
    "action_gain_spread": 0.0,
    "velocity_lag_steps": 0.0,
    "velocity_noise_rad_s": 0.0,
    "episodes_per_candidate": 1,
    "worst_stratum": False,
    "draw_scope": "episode",
    "mean_learning_rate": 1.0,
    "hit_margin_weight": 0.0,
    "check_episodes": 0,
    "strata_layout": "crossed",
    "final_check": "pair",
    "switch_within_period": False,
    "check_steps": (),
}
STRATA_LAYOUTS = ("crossed", "split")
DRAW_SCOPES = ("episode", "generation")
FINAL_CHECKS = ("pair", "shifted")
EXPLORE, MEAN, CHECK = 0.0, 1.0, 2.0  #: the kinds of episode (``SwitchingState.kinds``)
CHECK_KEY = 2**30  #: the final check's draws are keyed CHECK_KEY + j (apart from the search's)


#: The largest popsize (candidates per generation).
MAX_POPSIZE = 10_000
#: The largest check step of ln a_c or ln K: a factor of 100.
MAX_LOG_STEP = math.log(100.0)


@dataclass(frozen=True)
class SwitchingConfig:
    """Settings of the switching learner. The initial values are orders of magnitude; the
    exploring episodes' perturbations are :mod:`badminton_twin.learn.switching_explore`'s."""

    initial_accel_rad_s2: float = 20.0  #: a_c at the start
    #: v_c at the start: the task's hit velocity (3 rad/s), a figure of the task, not of the plant
    initial_velocity_rad_s: float = 3.0
    initial_gain_per_rad_s: float = 2.0  #: K at the start (saturates at 0.5 rad/s of error)
    initial_step: float = 0.5  #: CMA-ES sigma_0 in the coordinates (ln a_c, v_c, ln K)
    popsize: int = 4  #: candidates per generation
    target_angle: float = 0.0  #: q_c, where the braking curve ends (the hit angle)
    angle_index: int = 0
    velocity_index: int = 1
    #: Gaussian noise on the exploring episodes' actions, a fraction of the half range (0.1:
    #: 0.02 V on the twin, mNAC's sigma_min); off by default: the perturbations below do its job
    action_noise: float = 0.0
    #: d: stratum j of m scales the exploring command by g = 1 - d (j + u) / m, u ~ U[0, 1]: a
    #: weaker drive, as a drive-gain or inertia mismatch looks to the policy (a fraction)
    action_gain_spread: float = 0.1
    #: L: stratum j's velocity reading lags by L (m - 1 - j + u) / m control steps (0.5: about
    #: what a backward difference lags)
    velocity_lag_steps: float = 0.5
    #: std of the noise on the velocity the exploring policy reads, per step (velocity's unit)
    velocity_noise_rad_s: float = 0.1
    #: m, the exploring episodes (strata) of each candidate
    episodes_per_candidate: int = 2
    #: a candidate's return: its worst stratum's (True: the policy is centred between the
    #: weak-drive and the lagging-reading errors) or the strata's mean (False)
    worst_stratum: bool = True
    #: "generation": the candidates of a generation share the draws of each stratum (common
    #: random numbers: ranked under the same conditions); "episode": every episode its own
    draw_scope: str = "generation"
    #: CMA-ES's c_m (pycma's CMA_cmean): below 1 the mean averages over generations' draws
    mean_learning_rate: float = 0.5
    #: "split": even strata read the velocity L steps late at full drive (L = 0.5: as a
    #: backward difference of the angle does), odd strata are weakened by U[1 - d, 1 - d/2]
    #: with an undelayed reading; "crossed" (the first releases): each stratum both at once
    strata_layout: str = "split"
    #: m_v, in [0, inf): an exploring or check episode whose hit velocity misses the task's by
    #: more than this (``info["hit_velocity_error_rad_s"]``) is scored w_v (|e| - m_v)^2 lower
    hit_margin_rad_s: float = 0.15
    #: w_v, in [0, inf), per (velocity unit)^2: the weight of that margin (0, the default: off;
    #: 2000: 0.1 rad/s beyond the margin costs as much as 2 ms of motion)
    hit_margin_weight: float = 0.0
    #: C: the last C episodes of the budget choose the learned policy (0: the last mean).
    #: "shifted": C a multiple of 3 in [6, 60], C / 3 candidates (the incumbent and the last mean
    #: with v_c shifted), each nominal, read by backward difference and weakened; "pair": C even
    #: in [2, 40], the last mean and the incumbent under the strata's perturbations, C / 2 each
    check_episodes: int = 21
    #: how the final check chooses: "shifted" (issue 25's second release) or "pair" (its first)
    final_check: str = "shifted"
    #: the shifted check's step of v_c (the velocity's unit): the last mean's v_c - 1, 0, +1, ...
    #: steps (0.1 rad/s: a third of validate's hit-velocity tolerance, a figure of the task)
    check_shift_rad_s: float = 0.1
    #: the shifted check's margin: the candidates whose largest |hit velocity error| over
    #: their three episodes is within it compete on nominal return (2/3 of validate's 0.3 rad/s)
    check_margin_rad_s: float = 0.2
    #: the shifted check's further candidates: the last mean moved by each (d ln a_c, d v_c, d ln
    #: K) (on the command line: ``0.18,0,0.4;0.18,0.1,0.4``)
    check_steps: tuple[tuple[float, ...], ...] = ((0.18, 0.0, 0.4), (0.18, 0.1, 0.4))
    #: the policy switches within the control period (``SwitchingPolicy.period_s``, the env's dt)
    switch_within_period: bool = True
    max_episode_steps: int = 1000  #: used only if the environment has no TimeLimit

    def __post_init__(self) -> None:
        # finite ranges, each a decision: a_c and K up to 1e6 (the search runs in their logarithms),
        # sigma_0 up to 10 in those coordinates (a spread of e^10), v_c within the registry's
        # 20 rad/s velocity bound; beyond, the first candidates overflow
        for name, top in (
            ("initial_accel_rad_s2", 1e6),
            ("initial_gain_per_rad_s", 1e6),
            ("initial_step", 10.0),
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 < v <= top):
                raise LearnError(f"{name} must be in (0, {top:g}], got {v}")
        for name in ("initial_velocity_rad_s", "target_angle"):
            if not math.isfinite(getattr(self, name)):
                raise LearnError(f"{name} must be finite")
        if not abs(self.initial_velocity_rad_s) <= 20.0:
            raise LearnError(
                f"initial_velocity_rad_s must be in [-20, 20], got {self.initial_velocity_rad_s}"
            )
        if not abs(self.target_angle) <= math.pi:  # beyond a half turn: not an angle of a joint
            raise LearnError(f"target_angle must be in [-pi, pi] rad, got {self.target_angle}")
        if not (isinstance(self.popsize, int) and 2 <= self.popsize <= MAX_POPSIZE):
            # a generation beyond this is more episodes than any budget (--episodes <= 1e6) holds
            raise LearnError(f"popsize must be an integer in [2, {MAX_POPSIZE}], got {self.popsize}")
        if self.angle_index == self.velocity_index or min(self.angle_index, self.velocity_index) < 0:
            raise LearnError("angle_index and velocity_index must be two different entries")
        if self.max_episode_steps < 1:
            raise LearnError("max_episode_steps must be >= 1")
        _check_exploration(self)

    def x0(self) -> np.ndarray:
        return np.array(
            [
                math.log(self.initial_accel_rad_s2),
                self.initial_velocity_rad_s,
                math.log(self.initial_gain_per_rad_s),
            ]
        )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SwitchingConfig:
        try:  # a field a checkpoint of an earlier release lacks: the value it was trained with
            return cls(**{**LEGACY_VALUES, **d})
        except TypeError as exc:
            raise LearnError(f"bad switching configuration: {exc}") from None


#: The longest velocity lag of an exploring stratum, control steps (a motion is about 30).
MAX_LAG_STEPS = 100.0
#: The most strata a candidate is scored on (each is one episode).
MAX_EPISODES_PER_CANDIDATE = 100


def _check_exploration(c: SwitchingConfig) -> None:
    """The exploration settings of ``c`` in range, else a one-line LearnError naming the field."""
    bounded = {  # name: (low, high, high included)
        "action_noise": (0.0, 1.0, True),
        "action_gain_spread": (0.0, 1.0, False),
        # finite ranges, each a decision: a lag of 100 steps is a whole motion (about 30 steps of
        # 10 ms) over; 10 rad/s of noise and a 20 rad/s margin are the registry's velocity bounds
        "velocity_lag_steps": (0.0, MAX_LAG_STEPS, True),
        "velocity_noise_rad_s": (0.0, 10.0, True),
        "hit_margin_rad_s": (0.0, 20.0, True),
        "hit_margin_weight": (0.0, 1e6, True),
        "check_shift_rad_s": (0.0, 20.0, True),
        "check_margin_rad_s": (0.0, 20.0, True),
    }
    for name, (lo, hi, closed) in bounded.items():
        v = getattr(c, name)
        ok = isinstance(v, int | float) and math.isfinite(v) and lo <= v and (v <= hi if closed else v < hi)
        if not ok:
            raise LearnError(f"{name} must be in [{lo:g}, {hi:g}{']' if closed else ')'}, got {v}")
    m = c.episodes_per_candidate
    if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= MAX_EPISODES_PER_CANDIDATE:
        raise LearnError(
            f"episodes_per_candidate must be an integer in [1, {MAX_EPISODES_PER_CANDIDATE}], got {m}"
        )
    if c.strata_layout not in STRATA_LAYOUTS:
        raise LearnError(f"strata_layout must be one of {', '.join(STRATA_LAYOUTS)}, got {c.strata_layout!r}")
    if c.draw_scope not in DRAW_SCOPES:
        raise LearnError(f"draw_scope must be one of {', '.join(DRAW_SCOPES)}, got {c.draw_scope!r}")
    if not isinstance(c.switch_within_period, bool):
        raise LearnError(f"switch_within_period must be true or false, got {c.switch_within_period!r}")
    if not isinstance(c.worst_stratum, bool):
        raise LearnError(f"worst_stratum must be true or false, got {c.worst_stratum!r}")
    if c.final_check not in FINAL_CHECKS:
        raise LearnError(f"final_check must be one of {', '.join(FINAL_CHECKS)}, got {c.final_check!r}")
    C = c.check_episodes
    lo, hi, k = (6, 60, 3) if c.final_check == "shifted" else (2, 40, 2)
    if isinstance(C, bool) or not isinstance(C, int) or not (C == 0 or (lo <= C <= hi and C % k == 0)):
        what = "a multiple of 3" if k == 3 else "an even integer"
        raise LearnError(
            f"check_episodes must be 0 or {what} in [{lo}, {hi}] ({c.final_check} check), got {C}"
        )
    steps = c.check_steps
    ok = isinstance(steps, list | tuple) and all(
        isinstance(d, list | tuple)
        and len(d) == 3
        and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in d)
        for d in steps
    )
    if not ok:
        raise LearnError(f"check_steps must be a list of [d ln a_c, d v_c, d ln K] triples, got {steps!r}")
    # a step moves a_c and K by at most x100 and v_c by the registry's 20 rad/s: beyond, the
    # candidate overflows (exp) only in the final check, after the whole search
    if any(abs(d[0]) > MAX_LOG_STEP or abs(d[1]) > 20.0 or abs(d[2]) > MAX_LOG_STEP for d in steps):
        raise LearnError(
            f"check_steps: each |d ln a_c| and |d ln K| must be <= {MAX_LOG_STEP:.3g} (x100) and |d v_c| <= 20, got {steps!r}"
        )
    # as tuples (a checkpoint's JSON gives lists): a resumed run's configuration equals its own
    object.__setattr__(c, "check_steps", tuple(tuple(float(v) for v in d) for d in steps))
    r = c.mean_learning_rate
    if not (isinstance(r, int | float) and 0.0 < r <= 1.0):
        raise LearnError(f"mean_learning_rate must be in (0, 1], got {r}")
