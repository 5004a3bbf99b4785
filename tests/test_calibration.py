"""The arrival-time calibration search (orchestrator/calibration.py) on closed-form responses."""
from __future__ import annotations

import pytest

from orchestrator.calibration import calibrate


def runner(arrival_of):
    calls = []

    def run(factor):
        calls.append(factor)
        arrival = arrival_of(factor)
        return arrival, True, ""
    return run, calls


@pytest.mark.parametrize("power, target", [(1.0, 3.0), (0.4, 3.0), (2.5, 1.2), (1.0, 40.0)])
def test_search_meets_the_target_of_a_power_law(power, target):
    run, calls = runner(lambda f: 2.0 * f**power)
    result = calibrate(run, target, tolerance=0.01, max_trials=12)
    assert result.converged, result.message
    assert result.best.value == pytest.approx(target, rel=0.01)
    assert result.best.factor == pytest.approx((target / 2.0) ** (1 / power), rel=0.011 / power)
    assert len(calls) <= 8


def test_no_arrival_counts_as_too_slow():
    """Above f = 3 the mass never reaches the wall within the run: the search comes back down."""
    run, _ = runner(lambda f: None if f > 3.0 else 1.0 + f)
    result = calibrate(run, 3.5, tolerance=0.01, max_trials=12, start=8.0)
    assert result.converged and result.best.value == pytest.approx(3.5, rel=0.01)


def test_a_response_that_is_not_monotone_stops_with_a_message():
    """The slip-bed flume: a thinner (less viscous) mass spreads and arrives later, not earlier."""
    run, calls = runner(lambda f: 2.0 / f if f < 1.0 else 2.0 * f)
    result = calibrate(run, 6.0, tolerance=0.01, max_trials=12, start=0.5)
    assert not result.converged and "not monotone" in result.message
    assert result.best is not None and len(calls) < 12


def test_a_run_stopping_before_arrival_ends_the_search():
    def run(factor):
        return (None, False, "volume correction limit") if factor > 1.0 else (1.0, True, "")
    result = calibrate(run, 2.0, tolerance=0.01, max_trials=12)
    assert not result.converged and "stopped before" in result.message
    assert result.best.factor == 1.0


def test_the_trial_budget_keeps_the_best_trial():
    run, calls = runner(lambda f: 2.0 * f)
    result = calibrate(run, 20.0, tolerance=1e-6, max_trials=2)
    assert not result.converged and len(calls) == 2 and "max_trials" in result.message
    assert result.best.factor == max(calls)


@pytest.mark.parametrize("power, target", [(1.0, 30e3), (0.5, 80e3), (2.0, 5e3)])
def test_search_meets_a_peak_force_that_falls_with_the_factor(power, target):
    """A stiffer (more viscous, more frictional) mass hits softer: peak = 40 kN/m / f^p."""
    run, calls = runner(lambda f: 40e3 / f**power)
    result = calibrate(run, target, tolerance=0.01, max_trials=12, grows=False,
                       name="peak force", unit="N/m")
    assert result.converged, result.message
    assert result.best.value == pytest.approx(target, rel=0.01)
    assert result.best.factor == pytest.approx((40e3 / target) ** (1 / power), rel=0.011 / power)
    assert len(calls) <= 8 and "peak force" in result.message and "N/m" in result.message


def test_no_arrival_counts_as_no_force():
    """Above f = 3 the mass stops before the wall: the force target sends the search back down."""
    run, _ = runner(lambda f: None if f > 3.0 else 9e3 / f)
    result = calibrate(run, 4e3, tolerance=0.01, max_trials=12, start=8.0, grows=False)
    assert result.converged and result.best.value == pytest.approx(4e3, rel=0.01)


def test_a_force_growing_with_the_factor_is_not_monotone_as_assumed():
    run, calls = runner(lambda f: 1e4 * f)
    result = calibrate(run, 5e4, tolerance=0.01, max_trials=12, grows=False, name="peak force")
    assert not result.converged and "peak force is not monotone" in result.message
    assert len(calls) == 2
