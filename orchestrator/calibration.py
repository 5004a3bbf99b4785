"""Calibration of the flow to an observed arrival time or peak force (paper Sect. 2.2 and 4: the
equivalent Newtonian viscosity was tuned until the simulated arrival matched the observed one;
issue 4 names the peak force as the other target).

A multiplier ``f`` of one flow parameter (the solid's viscosity, or the slip coefficients of the
bed lines) is searched so that a measured figure meets a target within a relative tolerance. The
figure is assumed monotone in ``f``: the arrival grows with it (a more viscous or more
frictional mass arrives later), the peak force falls with it (``grows=False``; the search then
works on 1 / force, so that "no arrival" = no force counts as the far end either way). The search
steps until the target is bracketed, then interpolates in log-log inside the bracket. A trial
that contradicts the assumption, a run that stops before any arrival, or the trial budget ends
the search with a message; the best trial found so far is the answer either way. Pure logic: the
runs are made by the ``run_trial`` callable.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

#: run_trial(factor) -> (the measured figure, e.g. arrival time [s] or windowed peak force [N/m],
#: None when the mass never reached the wall; whether the run finished with its checks; a note)
TrialRunner = Callable[[float], tuple[float | None, bool, str]]


@dataclass
class Trial:
    factor: float               # multiplier of the calibrated parameter
    value: float | None         # the measured figure (unit of the target); None: no arrival
    ok: bool                    # the run finished with its checks
    note: str = ""


@dataclass
class CalibrationResult:
    trials: list[Trial] = field(default_factory=list)
    best: Trial | None = None
    converged: bool = False
    message: str = ""


def _best(trials: list[Trial], target: float) -> Trial | None:
    timed = [t for t in trials if t.value is not None]
    return min(timed, key=lambda t: (not t.ok, abs(t.value - target))) if timed else None


def calibrate(run_trial: TrialRunner, target: float, tolerance: float, max_trials: int,
              start: float = 1.0, grows: bool = True, name: str = "arrival",
              unit: str = "s") -> CalibrationResult:
    """Search the factor whose run's figure ``name`` [``unit``] is within ``tolerance``
    (relative) of ``target``; ``grows``: the figure increases with the factor (arrival time),
    else decreases (peak force)."""
    def late(value: float | None) -> float | None:
        """The figure turned into one that grows with the factor (None: never arrives)."""
        if value is None or grows:
            return value
        return 1.0 / value if value > 0 else None

    result = CalibrationResult()
    fast: Trial | None = None   # largest factor found too early (too strong a force)
    slow: Trial | None = None   # smallest factor found too late (too weak, or never)
    factor = start
    goal = late(target)
    for _ in range(max_trials):
        value, ok, note = run_trial(factor)
        trial = Trial(factor, value, ok, note)
        result.trials.append(trial)
        if value is None and not ok:
            result.message = (f"the run with factor {factor:.4g} stopped before the mass reached "
                              f"the wall ({note}); calibration stopped")
            break
        if value is not None and abs(value - target) <= tolerance * target:
            result.converged = ok
            result.message = (f"{name} {value:.4g} {unit} within {100 * tolerance:g} % of the "
                              f"target {target:g} {unit} after {len(result.trials)} trial(s)"
                              + ("" if ok else f", but the run failed its checks ({note})"))
            break
        moved = [(t.factor, late(t.value)) for t in result.trials]
        if _contradicts(moved[-1], moved[:-1], goal):
            result.message = (f"the {name} is not monotone in the factor (trials "
                              + ", ".join(f"{t.factor:.4g}: {_show(t.value, unit)}"
                                          for t in result.trials)
                              + "): calibration stopped; choose the parameter by hand")
            break
        if late(value) is not None and late(value) < goal:
            fast = trial if fast is None or factor > fast.factor else fast
        else:
            slow = trial if slow is None or factor < slow.factor else slow
        factor = _next_factor(fast and (fast.factor, late(fast.value)),
                              slow and (slow.factor, late(slow.value)),
                              (factor, late(value)), goal)
    else:
        result.message = (f"no trial within {100 * tolerance:g} % of the target {target:g} {unit} "
                          f"after {max_trials} trials; the best is kept (raise max_trials)")
    result.best = _best(result.trials, target)
    return result


def _contradicts(trial: tuple, earlier: list[tuple], goal: float) -> bool:
    """Whether ``trial`` (factor, growing figure) breaks "the figure grows with the factor"
    against an earlier trial (beyond 1 % of the goal; None counts as larger than any value)."""
    factor, value = trial
    t_new = math.inf if value is None else value
    for other_factor, other in earlier:
        t_old = math.inf if other is None else other
        if t_new == t_old:
            continue
        if (factor - other_factor) * (t_new - t_old) < 0 and \
                (math.isinf(t_new) or math.isinf(t_old) or abs(t_new - t_old) > 0.01 * goal):
            return True
    return False


def _show(value: float | None, unit: str) -> str:
    return "no arrival" if value is None else f"{value:.4g} {unit}"


def _next_factor(fast: tuple | None, slow: tuple | None, last: tuple, goal: float) -> float:
    """Next multiplier from (factor, growing figure) pairs: a step proportional to the miss until
    the goal is bracketed (the figure taken as proportional to the factor, the step clamped to
    x1.25..x8), then log-log interpolation between the bracket's ends (their geometric mean when
    one never arrives)."""
    if fast is not None and slow is not None:
        if slow[1] is None:
            return math.sqrt(fast[0] * slow[0])
        lf0, lf1 = math.log(fast[0]), math.log(slow[0])
        lt0, lt1 = math.log(fast[1]), math.log(slow[1])
        if lt1 <= lt0:
            return math.sqrt(fast[0] * slow[0])
        w = (math.log(goal) - lt0) / (lt1 - lt0)
        w = min(max(w, 0.1), 0.9)     # stay inside the bracket
        return math.exp(lf0 + w * (lf1 - lf0))
    factor, value = last
    if value is None:
        return factor / 4.0
    ratio = goal / value
    if ratio > 1.0:
        return factor * min(max(ratio, 1.25), 8.0)
    return factor / min(max(1.0 / ratio, 1.25), 8.0)
