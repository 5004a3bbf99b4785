"""`slidepm validate`: every kind of bad case is refused with a message naming file, key and fix."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest

from orchestrator.case import CaseError, load_case, override_texts, parse_override

GOOD = """
[case]
stages = ["seepage"]

[slope]
mesh_size = 2.0

[[slope.layers]]
name = "base"
polygon = [[0, 0], [40, 0], [40, 10], [0, 10]]
conductivity = 1e-6

[[slope.layers]]
name = "cover"
polygon = [[0, 10], [40, 10], [40, 14], [0, 20]]
conductivity = 1e-5

[seepage]
table_depth = 3.0
"""

# (what is wrong, replace this, with that, key path expected in the message, words expected)
BAD = [
    ("unknown key with suggestion", "table_depth = 3.0", "table_dept = 3.0",
     "seepage.table_dept", "did you mean 'table_depth'"),
    ("unknown section", "[seepage]", "[seepge]", "seepge", "did you mean 'seepage'"),
    ("text instead of number", "mesh_size = 2.0", 'mesh_size = "two"', "slope.mesh_size",
     "must be a number in m"),
    ("value with a unit", "conductivity = 1e-5", 'conductivity = "1 cm/s"',
     "slope.layers[1].conductivity", "0.01"),
    ("out of range", "mesh_size = 2.0", "mesh_size = -1.0", "slope.mesh_size", "must be > 0"),
    ("self-intersecting polygon", "[[0, 0], [40, 0], [40, 10], [0, 10]]",
     "[[0, 0], [40, 10], [40, 0], [0, 10]]", "slope.layers[0].polygon", "crosses itself"),
    ("too few points", "[[0, 0], [40, 0], [40, 10], [0, 10]]", "[[0, 0], [40, 0]]",
     "slope.layers[0].polygon", "fewer than 3"),
    ("overlapping layers", "[[0, 10], [40, 10], [40, 14], [0, 20]]",
     "[[0, 8], [40, 8], [40, 14], [0, 20]]", "slope.layers[1].polygon", "overlaps"),
    ("gap between layers", "[[0, 10], [40, 10], [40, 14], [0, 20]]",
     "[[0, 10], [20, 11], [40, 10], [40, 14], [0, 20]]", "slope.layers", "gap"),
    ("water table below the base", "table_depth = 3.0", "table_depth = 30.0",
     "seepage.table_depth", "below the model base"),
    ("water table above the surface", "table_depth = 3.0",
     "table_depth = 3.0\ntable_left = 25.0", "seepage.table_left", "above the ground surface"),
    ("unknown stage", 'stages = ["seepage"]', 'stages = ["seapage"]', "case.stages",
     "did you mean 'seepage'"),
    ("stages out of order", 'stages = ["seepage"]', 'stages = ["slope", "seepage"]',
     "case.stages", "out of pipeline order"),
    ("bad TOML syntax", "mesh_size = 2.0", "mesh_size = = 2.0", "", "not valid TOML"),
    ("missing polygon", 'name = "base"\npolygon = [[0, 0], [40, 0], [40, 10], [0, 10]]',
     'name = "base"', "slope.layers[0].polygon", "required"),
    ("wrong type for a section", "\n[case]", "\nrun = 5\n[case]", "run", "must be a section"),
    ("integer key given decimals", "table_depth = 3.0", "table_depth = 3.0\nmax_iterations = 2.5",
     "seepage.max_iterations", "whole number"),
    ("layers in separate pieces", "[[0, 10], [40, 10], [40, 14], [0, 20]]",
     "[[0, 12], [40, 12], [40, 14], [0, 20]]", "slope.layers", "separate pieces"),
]


def write(tmp_path, text, name="case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_good_case_is_valid(tmp_path):
    case = load_case(write(tmp_path, GOOD))
    assert case.stages == ["seepage"]
    assert case.section("seepage")["kr_min"] == 1e-4  # defaults filled in


@pytest.mark.parametrize("what, old, new, key, words", BAD, ids=[b[0] for b in BAD])
def test_bad_case_is_refused_with_clear_message(tmp_path, what, old, new, key, words):
    assert old in GOOD, what
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(CaseError) as info:
        load_case(path)
    messages = [str(p) for p in info.value.problems]
    hit = [m for m in messages if key in m and words in m]
    assert hit, f"{what}: no message with {key!r} and {words!r} in {messages}"
    assert all(m.startswith(str(path)) for m in messages)  # each names the file
    assert all("Fix:" in m for m in messages)  # and a fix


def test_missing_file_names_the_fix(tmp_path):
    with pytest.raises(CaseError) as info:
        load_case(tmp_path / "nothing.toml")
    assert "slidepm list" in str(info.value)


def test_override_from_command_line_is_validated(tmp_path):
    path = write(tmp_path, GOOD)
    assert load_case(path, ["seepage.table_depth=2.5"]).section("seepage")["table_depth"] == 2.5
    with pytest.raises(CaseError) as info:
        load_case(path, ["seepage.table_depth=-1"])
    assert "seepage.table_depth" in str(info.value)


@pytest.mark.parametrize("value", [
    3, -2.5e-05, True, "slip", 'a "quoted" \\ path', [[255, 8], [275.5, 5]],
    [{"box": [15, 6, 45, 24], "size": 0.5}], float("inf")])
def test_override_texts_read_back_as_the_same_value(value):
    (text,) = override_texts({"slope.key": value})
    assert parse_override(text) == (["slope", "key"], value)


def test_cli_validate_prints_messages_not_traceback(tmp_path):
    path = write(tmp_path, GOOD.replace("table_depth = 3.0", "table_dept = 3.0"))
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "validate", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "seepage.table_dept" in proc.stderr and "did you mean 'table_depth'" in proc.stderr


def test_a_ground_slip_without_the_slip_condition_names_the_fix():
    from conftest import CASES

    with pytest.raises(CaseError) as info:
        load_case(CASES / "demo-scene" / "case.toml", ['propagation.ground_condition="frictional"'])
    text = str(info.value)
    assert "propagation.ground_slip" in text and 'ground_condition = "slip"' in text
    with pytest.raises(CaseError) as info:
        load_case(CASES / "demo-scene" / "case.toml", ['propagation.ground_condition="ice"'])
    assert "propagation.ground_condition" in str(info.value)


def test_two_calibration_targets_at_once_name_the_fix():
    from conftest import CASES

    with pytest.raises(CaseError) as info:
        load_case(CASES / "flume-45" / "case.toml",
                  ["propagation.calibration.target_arrival=2.2",
                   "propagation.calibration.target_peak_force=100.0"])
    text = str(info.value)
    assert "propagation.calibration.target_peak_force" in text and "remove target_arrival" in text
    with pytest.raises(CaseError) as info:
        load_case(CASES / "flume-45" / "case.toml", ["propagation.calibration.target_peak_force=-1"])
    assert "propagation.calibration.target_peak_force" in str(info.value)


def test_a_yield_stress_law_takes_its_parameters_from_the_bingham_section():
    """[propagation.rheology] bingham: the yield stress c + p tan(phi) and the plastic viscosity
    of [propagation.bingham] when not given; a Newtonian viscosity beside it, a flow index other
    than 1 or a viscosity calibration are refused with the key and the fix."""
    from conftest import CASES
    from orchestrator.stages.propagation import propagation_params, viscosity, yield_stress_law

    case = load_case(CASES / "flume-45" / "case.toml",
                     ['propagation.rheology.model="bingham"'])
    mass = case.section("propagation")["mass"]
    law = yield_stress_law(case, mass)
    b = case.section("propagation")["bingham"]
    from orchestrator.stages.propagation import _mean_pressure

    p = _mean_pressure(case.section("propagation"), mass)
    assert law["yield_stress"] == pytest.approx(b["cohesion"] + p * math.tan(math.radians(b["friction_angle"])))
    assert law["consistency"] == b["viscosity"] and law["flow_index"] == 1.0
    mu, calibration = viscosity(case, mass)
    assert mu == b["viscosity"] and calibration == {}
    params = propagation_params(case, mass, [], mu)
    assert params["propRheology"] == 1 and params["propYieldStress"] == law["yield_stress"]
    granular = load_case(CASES / "flume-45" / "case.toml",
                         ['propagation.rheology.model="bingham"',
                          "propagation.rheology.pressure_dependent=true"])
    law = yield_stress_law(granular, mass)
    assert law["yield_stress"] == b["cohesion"]
    assert law["yield_friction"] == pytest.approx(math.tan(math.radians(b["friction_angle"])))
    assert propagation_params(granular, mass, [], mu)["propYieldFriction"] == law["yield_friction"]
    for sets, key, words in (
            (['propagation.rheology.model="bingham"', "propagation.rheology.flow_index=0.5"],
             "propagation.rheology.flow_index", 'model = "herschel_bulkley"'),
            (['propagation.rheology.model="herschel_bulkley"', "propagation.viscosity=50.0"],
             "propagation.viscosity", 'rheology.model = "newtonian"'),
            (['propagation.rheology.model="bingham"',
              "propagation.calibration.target_arrival=2.0"],
             "propagation.calibration.parameter", 'parameter = "slip"'),
            (["propagation.rheology.yield_stress=300"], "propagation.rheology.yield_stress",
             'rheology.model = "bingham"'),
            (['propagation.rheology.model="bingham"', "propagation.rheology.friction_angle=30"],
             "propagation.rheology.friction_angle", "pressure_dependent = true"),
            (['propagation.rheology.model="bingham"', "propagation.bingham.viscosity=0"],
             "propagation.rheology.consistency", "viscosity > 0"),
            (['propagation.rheology.model="herschel_bulkley"', "propagation.rheology.flow_index=0.5"],
             "propagation.rheology.consistency", "Pa s^n"),
            (["propagation.rheology.flow_index=0.5"], "propagation.rheology.flow_index",
             'rheology.model = "herschel_bulkley"'),
            (["propagation.rheology.max_iterations=60"], "propagation.rheology.max_iterations",
             "only for Coulomb lines"),
            (["propagation.rheology.regularisation_time=50"],
             "propagation.rheology.regularisation_time", 'rheology.model = "bingham"')):
        with pytest.raises(CaseError) as info:
            load_case(CASES / "flume-45" / "case.toml", sets)
        text = str(info.value)
        assert key in text and words in text, text


def test_coulomb_lines_reach_the_solver_and_stray_keys_name_the_fix():
    """condition = "coulomb": tan(friction_angle) and the adhesion in the line arrays; a friction
    angle on another condition, or a coulomb line with neither, is refused."""
    from conftest import CASES
    from orchestrator.coupling import line_params
    from orchestrator.stages.propagation import case_lines

    sets = ['propagation.lines[1].condition="coulomb"', "propagation.lines[1].slip=0",
            "propagation.lines[1].friction_angle=30", "propagation.lines[1].adhesion=50"]
    case = load_case(CASES / "flume-45" / "case.toml", sets)
    params = line_params(case_lines(case))
    assert params["propLineType"][1] == 1 and params["propLineSlip"][1] == 0.0
    assert params["propLineFriction"][1] == pytest.approx(math.tan(math.radians(30.0)))
    assert params["propLineAdhesion"][1] == 50.0 and params["propLineFriction"][2] == 0.0
    for extra, key, words in (
            (["propagation.lines[2].friction_angle=20"], "propagation.lines[2].friction_angle",
             'condition = "coulomb"'),
            (['propagation.lines[1].condition="coulomb"', "propagation.lines[1].slip=0"],
             "propagation.lines[1].friction_angle", 'condition = "frictionless"'),
            (["propagation.ground_friction_angle=20"], "propagation.ground_friction_angle",
             'ground_condition = "coulomb"'),
            (['propagation.ground_condition="coulomb"'], "propagation.ground_friction_angle",
             'ground_condition = "frictionless"')):
        with pytest.raises(CaseError) as info:
            load_case(CASES / "flume-45" / "case.toml", extra)
        text = str(info.value)
        assert key in text and words in text, text


def test_the_exact_bingham_solver_reaches_the_script_and_refuses_what_it_cannot_solve():
    """rheology.solver = "augmented_lagrangian": propAlg with r = 2 K + tau_y x 1 s and the
    Taylor-Hood element by default; with a Newtonian or Herschel-Bulkley law, a pressure-dependent or zero yield stress or a
    Coulomb line the case is refused, naming the key and the fix, and so is a key of the exact
    law (velocity_element, augmentation, alg_max_iterations) under the regularised solver and a
    key of the regularised law (regularisation_time, max_iterations) under the exact one."""
    from conftest import CASES
    from orchestrator.stages.propagation import rheology_params

    exact = ['propagation.rheology.model="bingham"',
             'propagation.rheology.solver="augmented_lagrangian"',
             "propagation.rheology.yield_stress=400", "propagation.rheology.consistency=2"]
    case = load_case(CASES / "flume-45" / "case.toml", exact)
    params = rheology_params(case, case.section("propagation")["mass"])
    assert params["propAlg"] == 1 and params["propAlgR"] == pytest.approx(2 * 2 + 400)
    assert params["propAlgMax"] == 200 and params["propAlgElement"] == 2   # taylor_hood
    mini = load_case(CASES / "flume-45" / "case.toml", exact + ['propagation.rheology.velocity_element="mini"'])
    assert rheology_params(mini, mini.section("propagation")["mass"])["propAlgElement"] == 1
    case = load_case(CASES / "flume-45" / "case.toml", exact + ["propagation.rheology.augmentation=50"])
    assert rheology_params(case, case.section("propagation")["mass"])["propAlgR"] == 50
    regularised = load_case(CASES / "flume-45" / "case.toml", exact[:1])
    assert rheology_params(regularised, regularised.section("propagation")["mass"])["propAlg"] == 0
    refused = (
        (['propagation.rheology.solver="augmented_lagrangian"'],
         "propagation.rheology.solver", "newtonian"),
        (exact + ['propagation.rheology.model="herschel_bulkley"',
                  "propagation.rheology.flow_index=0.5"],
         "propagation.rheology.model", "Bingham law only"),
        (exact + ["propagation.rheology.pressure_dependent=true"],
         "propagation.rheology.pressure_dependent", "constant yield stress"),
        (exact[:2] + ["propagation.rheology.yield_stress=0", "propagation.rheology.consistency=2"],
         "propagation.rheology.yield_stress", "the law is Newtonian"),
        (exact + ['propagation.lines[1].condition="coulomb"', "propagation.lines[1].slip=0",
                  "propagation.lines[1].friction_angle=30"],
         "propagation.lines[1].condition", 'solver = "regularised"'),
        (exact[:1] + ['propagation.rheology.velocity_element="mini"'],
         "propagation.rheology.velocity_element", "read only by the exact law"),
        (exact[:1] + ["propagation.rheology.augmentation=50"],
         "propagation.rheology.augmentation", "read only by the exact law"),
        (["propagation.rheology.alg_max_iterations=50"],
         "propagation.rheology.alg_max_iterations", "read only by the exact law"),
        (exact + ["propagation.rheology.regularisation_time=50"],
         "propagation.rheology.regularisation_time", "read only by the regularised law"),
        (exact + ["propagation.rheology.max_iterations=50"],
         "propagation.rheology.max_iterations", "alg_max_iterations"),
        (exact[:2] + ["propagation.rheology.consistency=2", "propagation.bingham.cohesion=0",
                      "propagation.bingham.mean_pressure=0"],
         "propagation.bingham.mean_pressure", "the law is Newtonian"))
    for sets, key, words in refused:
        with pytest.raises(CaseError) as info:
            load_case(CASES / "flume-45" / "case.toml", sets)
        text = str(info.value)
        assert key in text and words in text, text
