"""Calibration of the flow to an observed arrival time (paper Sect. 2.2 and 4: the equivalent
Newtonian viscosity was tuned until the simulated arrival matched the observed one).

A multiplier ``f`` of one flow parameter (the solid's viscosity, or the slip coefficients of the
bed lines) is searched so that the arrival time at the wall meets a target within a relative
tolerance. The arrival is assumed to grow with ``f`` (a more viscous or more frictional mass
arrives later): the search steps until the target is bracketed, then interpolates in log-log
inside the bracket. A trial that contradicts the assumption (a larger ``f`` arriving earlier
than a smaller one), a run that stops before any arrival, or the trial budget ends the search
with a message; the best trial found so far is the answer either way. Pure logic: the runs are
made by the ``run_trial`` callable.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

#: run_trial(factor) -> (arrival time [s] or None when the mass never reached the wall,
#: whether the run finished with its checks, a note on the run)
TrialRunner = Callable[[float], tuple[float | None, bool, str]]


@dataclass
class Trial:
    factor: float               # multiplier of the calibrated parameter
    arrival: float | None       # s; None: no arrival within the simulated time
    ok: bool                    # the run finished with its checks
    note: str = ""


@dataclass
class CalibrationResult:
    trials: list[Trial] = field(default_factory=list)
    best: Trial | None = None
    converged: bool = False
    message: str = ""


def _best(trials: list[Trial], target: float) -> Trial | None:
    timed = [t for t in trials if t.arrival is not None]
    return min(timed, key=lambda t: (not t.ok, abs(t.arrival - target))) if timed else None


def calibrate(run_trial: TrialRunner, target: float, tolerance: float, max_trials: int,
              start: float = 1.0) -> CalibrationResult:
    """Search the factor whose run arrives within ``tolerance`` (relative) of ``target`` [s]."""
    result = CalibrationResult()
    fast: Trial | None = None   # largest factor found arriving too early
    slow: Trial | None = None   # smallest factor found arriving too late (or never)
    factor = start
    for _ in range(max_trials):
        arrival, ok, note = run_trial(factor)
        trial = Trial(factor, arrival, ok, note)
        result.trials.append(trial)
        if arrival is None and not ok:
            result.message = (f"the run with factor {factor:.4g} stopped before the mass reached "
                              f"the wall ({note}); calibration stopped")
            break
        if arrival is not None and abs(arrival - target) <= tolerance * target:
            result.converged = ok
            result.message = (f"arrival {arrival:.4g} s within {100 * tolerance:g} % of the target "
                              f"{target:g} s after {len(result.trials)} trial(s)"
                              + ("" if ok else f", but the run failed its checks ({note})"))
            break
        early = arrival is not None and arrival < target
        if _contradicts(trial, result.trials[:-1], target):
            result.message = (f"the arrival is not monotone in the factor (trials "
                              + ", ".join(f"{t.factor:.4g}: {_show(t.arrival)}" for t in result.trials)
                              + "): calibration stopped; choose the parameter by hand")
            break
        if early:
            fast = trial if fast is None or factor > fast.factor else fast
        else:
            slow = trial if slow is None or factor < slow.factor else slow
        factor = _next_factor(fast, slow, trial, target)
    else:
        result.message = (f"no trial within {100 * tolerance:g} % of the target {target:g} s after "
                          f"{max_trials} trials; the best is kept (raise max_trials)")
    result.best = _best(result.trials, target)
    return result


def _contradicts(trial: Trial, earlier: list[Trial], target: float) -> bool:
    """Whether ``trial`` breaks "the arrival grows with the factor" against an earlier trial
    (beyond 1 % of the target; no arrival counts as later than any arrival)."""
    late = math.inf
    for other in earlier:
        t_new = late if trial.arrival is None else trial.arrival
        t_old = late if other.arrival is None else other.arrival
        if t_new == t_old:
            continue
        if (trial.factor - other.factor) * (t_new - t_old) < 0 and \
                (math.isinf(t_new) or math.isinf(t_old) or abs(t_new - t_old) > 0.01 * target):
            return True
    return False


def _show(arrival: float | None) -> str:
    return "no arrival" if arrival is None else f"{arrival:.4g} s"


def _next_factor(fast: Trial | None, slow: Trial | None, last: Trial, target: float) -> float:
    """Next multiplier: a step proportional to the arrival's miss until the target is bracketed
    (arrival taken as proportional to the factor, the step clamped to x1.25..x8), then log-log
    interpolation between the bracket's ends (their geometric mean when one has no arrival)."""
    if fast is not None and slow is not None:
        if slow.arrival is None:
            return math.sqrt(fast.factor * slow.factor)
        lf0, lf1 = math.log(fast.factor), math.log(slow.factor)
        lt0, lt1 = math.log(fast.arrival), math.log(slow.arrival)
        if lt1 <= lt0:
            return math.sqrt(fast.factor * slow.factor)
        w = (math.log(target) - lt0) / (lt1 - lt0)
        w = min(max(w, 0.1), 0.9)     # stay inside the bracket
        return math.exp(lf0 + w * (lf1 - lf0))
    if last.arrival is None:
        return last.factor / 4.0
    ratio = target / last.arrival
    if ratio > 1.0:
        return last.factor * min(max(ratio, 1.25), 8.0)
    return last.factor / min(max(1.0 / ratio, 1.25), 8.0)
