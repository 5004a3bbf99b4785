"""Fragility ensembles (issue 24): sampling, class probabilities, lognormal fragility fits and
rank sensitivities against closed forms (../shared/reference/README.md, "Probabilities"), and
one small ensemble of the structure stage through the command line."""
from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from orchestrator import fragility
from orchestrator.case import CaseError

from conftest import CASES, ROOT


def test_distributions_are_parsed_with_clear_messages():
    u = fragility.parse_uncertain("structure.materials[0].yield_stress=lognormal(3.5e6,0.15)")
    assert (u.key, u.kind, u.params) == ("structure.materials[0].yield_stress", "lognormal",
                                         (3.5e6, 0.15))
    assert u.distribution().median() == pytest.approx(3.5e6)
    for text, words in (("slope.mesh_size", "is not KEY=DISTRIBUTION"),
                        ("a.b=gamma(1,2)", "names no distribution"),
                        ("a.b=normal(1)", "takes 2 finite parameters"),
                        ("a.b=normal(1,x)", "not a number"),
                        ("a.b=lognormal(-1,0.2)", "median > 0"),
                        ("a.b=uniform(2,1)", "low < high"),
                        ("a.b=truncnorm(1,1,3,2)", "low < high")):
        with pytest.raises(CaseError) as info:
            fragility.parse_uncertain(text)
        assert words in str(info.value), (text, str(info.value))


@pytest.mark.parametrize("method", ["lhs", "sobol"])
def test_samples_follow_their_distributions(method):
    """1024 points: each marginal's mean and spread match its distribution within 2 %, the
    truncated normal stays in its bounds, and the same seed gives the same samples."""
    keys = [fragility.parse_uncertain(t) for t in (
        "x.a=normal(10,2)", "x.b=lognormal(3.5e6,0.15)", "x.c=uniform(1,3)",
        "x.d=truncnorm(0,1,-0.5,2)")]
    s = fragility.sample(keys, 1024, method, seed=7)
    assert s.shape == (1024, 4)
    for j, u in enumerate(keys):
        d = u.distribution()
        assert s[:, j].mean() == pytest.approx(d.mean(), rel=0.02, abs=0.02)
        assert s[:, j].std() == pytest.approx(d.std(), rel=0.02)
    assert s[:, 3].min() >= -0.5 and s[:, 3].max() <= 2.0
    assert np.array_equal(s, fragility.sample(keys, 1024, method, seed=7))
    if method == "lhs":   # one point per stratum of each marginal
        strata = np.floor(stats.norm(10, 2).cdf(s[:, 0]) * 1024).astype(int)
        assert sorted(strata) == list(range(1024))


def test_wilson_interval_matches_the_textbook_values():
    # 5 of 10 at 95 %: 0.2366 - 0.7634; 0 of 20: 0 - 0.1611
    assert fragility.wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert fragility.wilson(0, 20) == pytest.approx((0.0, 0.1611), abs=1e-4)
    p = fragility.class_probabilities([0, 1, 1, 2, None, 1])
    assert p["failed"] == 1 and p["samples"] == 6
    assert p["classes"]["1"]["probability"] == pytest.approx(0.6)
    assert sum(p["classes"][k]["probability"] for k in "012") == pytest.approx(1.0)


def test_fragility_fit_recovers_the_closed_form():
    """Capacity C = k X with ln X ~ N(ln m, beta^2) under a demand D: P(C < D) =
    Phi(ln(D / (k m)) / beta). 4000 synthetic samples with demands spread over the curve: the
    maximum-likelihood lognormal fit gives median k m and beta within 3 %."""
    rng = np.random.default_rng(3)
    k, m, beta = 2.0, 100.0, 0.3
    capacity = k * m * np.exp(beta * rng.standard_normal(4000))
    demand = k * m * np.exp(0.6 * rng.standard_normal(4000))
    fit = fragility.fit_lognormal_fragility(demand, capacity < demand)
    assert fit["converged"]
    assert fit["median"] == pytest.approx(k * m, rel=0.03)
    assert fit["beta"] == pytest.approx(beta, rel=0.03)
    assert not fit["separated"]
    step = fragility.fit_lognormal_fragility([1, 2, 3, 4], [False, False, True, True])
    assert step["separated"] and step["between"] == [2.0, 3.0] and step["beta"] is None
    assert fragility.fit_lognormal_fragility([1, 2, 3], [True, True, True]) is None
    assert fragility.fit_lognormal_fragility([2, 2, 2], [True, False, True]) is None


def test_rank_sensitivity_sees_the_input_that_sets_the_class():
    rng = np.random.default_rng(1)
    samples = rng.uniform(size=(200, 2))
    classes = [int(2 * a) for a in samples[:, 0]]   # the class follows input 0 only
    rho = fragility.rank_sensitivity(samples, classes, ["a", "b"])
    assert rho["a"] > 0.8 and abs(rho["b"]) < 0.2
    assert fragility.rank_sensitivity(samples, [1] * 200, ["a", "b"]) == {"a": None, "b": None}


def test_an_ensemble_of_the_building_runs_and_resumes(tmp_path):
    """The fictive building with an uncertain yield stress (6 samples, mesh 0.3 m): every sample
    runs, the class probabilities sum to 1, the capacity rises with the yield stress (rank
    correlation 1), the table names its units; rerunning the command reuses every finished
    sample and gives the same results."""
    cmd = [sys.executable, "-m", "orchestrator.cli", "fragility", str(CASES / "fictive-building"),
           "--uncertain", "structure.materials[0].yield_stress=lognormal(3.5e6,0.2)",
           "--samples", "6", "--seed", "2", "--set", "structure.mesh_size=0.3",
           "--out", str(tmp_path), "-q"]
    first = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert first.returncode == 0, first.stderr + first.stdout
    out = tmp_path / "fictive-building-fragility"
    data = json.loads((out / "fragility.json").read_text())
    assert data["probabilities"]["samples"] == 6 and data["probabilities"]["failed"] == 0
    assert sum(c["probability"] for c in data["probabilities"]["classes"].values()) == pytest.approx(1)
    ys = [s["inputs"]["structure.materials[0].yield_stress"] for s in data["samples"]]
    caps = [s["values"]["structure.capacity"] for s in data["samples"]]
    assert stats.spearmanr(ys, caps).statistic == pytest.approx(1.0)
    rows = list(csv.DictReader(open(out / "samples.csv")))
    assert len(rows) == 6 and "structure.materials[0].yield_stress_Pa" in rows[0]
    assert "structure.peak_force_per_width_N_per_m" in rows[0]
    assert "P(class 1, medium damage)" in first.stdout
    again = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert again.returncode == 0, again.stderr
    data2 = json.loads((out / "fragility.json").read_text())
    assert data2["probabilities"] == data["probabilities"]
    summaries = [json.loads((out / f"run-{k:03d}" / "summary.json").read_text()) for k in range(6)]
    assert all(s["stages"]["structure"].get("reused") for s in summaries)
