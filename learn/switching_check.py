"""The switching learner's final check: the last C episodes of the budget choose the returned
policy (why, with the figures: :mod:`badminton_twin.learn.switching`).

* ``final_check`` (``final_check="pair"``, the releases before): the last evaluated mean and
  the incumbent, C / 2 perturbed exploring-like episodes each; the one whose worst score wins.
* ``shifted_check`` (``final_check="shifted"``, the default): C / 3 candidates, the incumbent
  and the last mean with its v_c moved by k ``check_shift_rad_s``, k = -1, 0, 1, ...; each
  runs three deterministic episodes: nominal, its velocity read as the backward difference of
  the angle readings, and its command weakened by 1 - ``action_gain_spread``. A candidate's
  miss is its largest |hit velocity error| of the three (a run that does not hit: infinite).
  Among the candidates missing by at most ``check_margin_rad_s`` the one with the best
  nominal return is returned; if none, the one that misses least. Since issue 25's third
  release the last candidates are the last mean moved by each of ``check_steps`` (d ln a_c,
  d v_c, d ln K) (with fewer episodes, in place of the largest v_c shifts).

Both use only the episodes' returns and their reported hit velocity errors: no plant
parameter. Every episode is counted (kind ``CHECK``) and replays on resume.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from badminton_twin.learn.switching_config import CHECK, CHECK_KEY, MEAN
from badminton_twin.learn.switching_state import SwitchingState

CONDITIONS = ("nominal", "difference", "weak")  #: the episodes of a candidate in the shifted check


def _set_policy(state: SwitchingState, chosen: int) -> None:
    state.policy_index = chosen
    h = state.history
    for key in ("total_reward", "motion_time_s", "hit_velocity_rad_s"):
        h[f"policy_{key}"][-1] = h[key][chosen]


def _last_and_incumbent(runner: Any, state: SwitchingState, first: int) -> tuple[int, int] | None:
    """The last evaluated mean before episode ``first`` and the best-scoring other (or itself)."""
    means = [k for k in range(first) if state.kinds[k] == MEAN]
    if not means:
        return None
    last = means[-1]
    others = [k for k in means if state.candidates[k] != state.candidates[last]]
    return last, max(others, key=runner.score) if others else last


def final_check(runner: Any, state: SwitchingState, first: int, C: int, sigma: float) -> None:
    """Episodes ``first`` .. ``first + C - 1``: the last evaluated mean and the incumbent (the
    best-scoring other evaluated mean), C / 2 perturbed episodes each, stratum j of C / 2 under
    the same draws for both; the learned policy is the one whose worst score (its check episodes
    and its own evaluation) is the higher (a tie: the last mean)."""
    pair = _last_and_incumbent(runner, state, first)
    if pair is None:
        return
    worst = []
    i, n = first, C // 2
    for k in pair:
        x = np.array(state.candidates[k])
        scores = [runner.score(k)]
        for j in range(n):
            scores.append(runner.run_kind(i, x, sigma, (CHECK_KEY + j, j, n), CHECK))
            i += 1
        worst.append(min(scores))
    _set_policy(state, pair[int(np.argmax(worst))])


def shifted_candidates(
    state: SwitchingState,
    pair: tuple[int, int],
    n: int,
    shift: float,
    steps: tuple[tuple[float, ...], ...] = (),
) -> list[np.ndarray]:
    """The ``n`` candidates: the incumbent, then the last mean with v_c + k ``shift``, k = -1, 0,
    ..., then the last mean moved by each of ``steps`` (in the search coordinates; those that
    fit beside the incumbent and at least one shifted mean)."""
    last, incumbent = (np.array(state.candidates[k], dtype=np.float64) for k in pair)
    steps = steps[: max(0, n - 2)]
    shifted = [last + np.array([0.0, k * shift, 0.0]) for k in range(-1, n - 2 - len(steps))]
    return [incumbent, *shifted, *(last + np.array(d, dtype=np.float64) for d in steps)]


def shifted_check(runner: Any, state: SwitchingState, first: int, C: int, sigma: float) -> None:
    """Episodes ``first`` .. ``first + C - 1``: C / 3 candidates (:func:`shifted_candidates`), each
    nominal, read by backward difference and weakened; the returned policy is the fastest
    (best nominal return) of those whose largest |hit velocity error| is within
    ``check_margin_rad_s``, else the one whose largest error is the least (a tie: the first)."""
    pair = _last_and_incumbent(runner, state, first)
    if pair is None:
        return
    c = runner.config
    n = C // len(CONDITIONS)
    i = first
    rows: list[tuple[float, float, int]] = []  # (miss, nominal return, its episode)
    steps = tuple(tuple(float(v) for v in d) for d in c.check_steps)
    for x in shifted_candidates(state, pair, n, c.check_shift_rad_s, steps):
        start = i
        for condition in CONDITIONS:
            runner.run_kind(i, x, sigma, None, CHECK, condition)
            i += 1
        errors = [state.hit_errors[k] for k in range(start, i)]
        finite = all(math.isfinite(e) for e in errors) and math.isfinite(state.returns[start])
        miss = max(abs(e) for e in errors) if finite else math.inf
        rows.append((miss, state.returns[start], start))
    ok = [r for r in rows if r[0] <= c.check_margin_rad_s]
    chosen = max(ok, key=lambda r: r[1])[2] if ok else min(rows, key=lambda r: r[0])[2]
    _set_policy(state, chosen)
