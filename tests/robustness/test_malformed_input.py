"""Malformed input of every ordinary kind (issue 21): each is refused before anything runs, with
a message naming the file or option, the key, the value and the fix, never a traceback."""
from __future__ import annotations

import subprocess
import sys

import pytest

from orchestrator.case import CaseError, load_case

from conftest import CASES, ROOT

BUILDING = (CASES / "fictive-building" / "case.toml").read_text()
FLUME = (CASES / "flume-45" / "case.toml").read_text()
DEMO = (CASES / "demo" / "case.toml").read_text()

#: (name, case text (or None: the building), overrides, words the message must hold)
CASES_BAD = [
    ("not TOML", "[case\nstages = [", [], "not valid TOML"),
    ("empty file", "", [], "is empty"),
    ("comments only", "# nothing yet\n", [], "is empty"),
    ("unknown section", BUILDING + "\n[strcture]\nmesh_size = 1\n", [], "strcture"),
    ("unknown stage", BUILDING.replace('stages = ["structure"]', 'stages = ["structur"]'), [], "structur"),
    ("stages not a list", BUILDING.replace('stages = ["structure"]', 'stages = "structure"'), [], "stages"),
    ("string for a number", BUILDING.replace("mesh_size = 0.1 ", 'mesh_size = "fine" '), [], "mesh_size"),
    ("negative mesh size", BUILDING.replace("mesh_size = 0.1 ", "mesh_size = -0.1 "), [], "mesh_size"),
    ("zero mesh size", BUILDING.replace("mesh_size = 0.1 ", "mesh_size = 0.0 "), [], "mesh_size"),
    ("nan mesh size", BUILDING.replace("mesh_size = 0.1 ", "mesh_size = nan "), [], "mesh_size"),
    ("inf mesh size", BUILDING.replace("mesh_size = 0.1 ", "mesh_size = inf "), [], "mesh_size"),
    ("bool for a number", BUILDING.replace("mesh_size = 0.1 ", "mesh_size = true "), [], "mesh_size"),
    ("huge integer", BUILDING.replace("load_steps = 40", "load_steps = " + "9" * 400), [], "load_steps"),
    ("float for an int", BUILDING.replace("load_steps = 40", "load_steps = 40.5"), [], "load_steps"),
    ("unknown choice", BUILDING.replace('plane_mode = "plane_stress"', 'plane_mode = "plane"'), [], "plane_mode"),
    ("unknown flow direction", BUILDING.replace('flow_direction = "+x"', 'flow_direction = "up"'), [], "flow_direction"),
    ("unknown support", BUILDING.replace('support = "fixed"', 'support = "glued"'), [], "support"),
    ("Poisson ratio 0.5", BUILDING.replace("poisson_ratio = 0.2", "poisson_ratio = 0.5"), [], "poisson_ratio"),
    ("negative Young's modulus", BUILDING.replace("young_modulus = 30.0e9", "young_modulus = -30.0e9"), [], "young_modulus"),
    ("missing yield stress", BUILDING.replace("yield_stress = 3.5e6", ""), [], "yield_stress"),
    ("unknown model", BUILDING.replace('model = "von_mises"', 'model = "steel"'), [], "model"),
    ("polygon of two points", BUILDING.replace("polygon = [[0, 0], [6, 0], [6, 0.3], [0, 0.3]]",
                                                "polygon = [[0, 0], [6, 0]]"), [], "polygon"),
    ("polygon with a string", BUILDING.replace("polygon = [[0, 0], [6, 0], [6, 0.3], [0, 0.3]]",
                                                'polygon = [[0, 0], [6, "a"], [6, 0.3], [0, 0.3]]'), [], "polygon"),
    ("polygon with inf", BUILDING.replace("polygon = [[0, 0], [6, 0], [6, 0.3], [0, 0.3]]",
                                           "polygon = [[0, 0], [inf, 0], [6, 0.3], [0, 0.3]]"), [], "polygon"),
    ("polygon with nan", BUILDING.replace("polygon = [[0, 0], [6, 0], [6, 0.3], [0, 0.3]]",
                                           "polygon = [[0, 0], [nan, 0], [6, 0.3], [0, 0.3]]"), [], "polygon"),
    ("self-crossing polygon", BUILDING.replace("polygon = [[0, 0], [6, 0], [6, 0.3], [0, 0.3]]",
                                                "polygon = [[0, 0], [6, 0.3], [6, 0], [0, 0.3]]"), [], "polygon"),
    ("duplicate member name", BUILDING.replace('name = "downhill wall"', 'name = "uphill wall"'), [], "name"),
    ("member without material", BUILDING.replace('name = "roof slab"\npolygon = [[0, 6.0], [6, 6.0], [6, 6.2], [0, 6.2]]\nmaterial = "reinforced concrete"',
                                                  'name = "roof slab"\npolygon = [[0, 6.0], [6, 6.0], [6, 6.2], [0, 6.2]]'), [], "material"),
    ("unknown member key", BUILDING.replace('name = "footing"', 'name = "footing"\ncolour = "grey"'), [], "colour"),
    ("unknown material key", BUILDING.replace("density = 2500.0 ", "densty = 2500.0 "), [], "densty"),
    ("pressure table unequal", BUILDING.replace("pressure = [80.0e3, 75.0e3, 65.0e3, 50.0e3, 35.0e3, 18.0e3, 0.0]",
                                                 "pressure = [80.0e3, 75.0e3]"), [], "pressure"),
    ("pressure heights not increasing", BUILDING.replace("pressure_height = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]",
                                                          "pressure_height = [0.0, 0.5, 0.5, 1.5, 2.0, 2.5, 3.0]"), [], "pressure_height"),
    ("negative pressure", BUILDING.replace("pressure = [80.0e3, 75.0e3, 65.0e3, 50.0e3, 35.0e3, 18.0e3, 0.0]",
                                            "pressure = [80.0e3, -75.0e3, 65.0e3, 50.0e3, 35.0e3, 18.0e3, 0.0]"), [], "pressure"),
    ("missing pressure file", BUILDING.replace("pressure_height = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]           # m above the wall base\n"
                                                "pressure = [80.0e3, 75.0e3, 65.0e3, 50.0e3, 35.0e3, 18.0e3, 0.0] # Pa",
                                                'pressure_file = "nowhere.csv"'), [], "pressure_file"),
    ("slab load off the building", BUILDING.replace("segment = [[0.25, 3.2], [5.75, 3.2]]",
                                                     "segment = [[10, 3.2], [15, 3.2]]"), [], "segment"),
    ("roof point off the building", BUILDING.replace('support = "fixed"', 'support = "fixed"\nroof_point = [50.0, 50.0]'), [], "roof_point"),
    ("extends a missing file", '[case]\nextends = "../nowhere/case.toml"\n', [], "extends"),
    ("extends not a string", "[case]\nextends = 5\n", [], "extends"),
    ("unknown run key", BUILDING + "\n[run]\ntime_limt = 5\n", [], "time_limt"),
    ("zero time limit", BUILDING + "\n[run]\ntime_limit = 0\n", [], "time_limit"),
    ("flume: no lines", FLUME.split("[[propagation.lines]]")[0] + "\n[run]\ntime_limit = 60.0\n", [], "lines"),
    ("flume: wall twice", FLUME.replace('start = [0.3, 0.3]\nend = [0.4, 0.3]\ncondition = "frictional"',
                                         'start = [0.3, 0.3]\nend = [0.4, 0.3]\ncondition = "frictional"\nwall = true'), [], "second impacted wall"),
    ("flume: slip on a frictional line", FLUME.replace('condition = "frictional"\nwall = true',
                                                        'condition = "frictional"\nwall = true\nslip = 5.0'), [], "slip"),
    ("flume: unknown condition", FLUME.replace('condition = "frictionless"', 'condition = "icy"', 1), [], "condition"),
    ("flume: zero-length line", FLUME.replace("start = [0.3, 0.3]\nend = [0.4, 0.3]", "start = [0.3, 0.3]\nend = [0.3, 0.3]"), [], "line"),
    ("flume: negative density", FLUME.replace("density = 1379.0", "density = -1379.0"), [], "density"),
    ("flume: phases 3", FLUME.replace("density = 1379.0", "density = 1379.0\nphases = 3"), [], "phases"),
    ("flume: move fraction 2", FLUME.replace("move_fraction = 0.15", "move_fraction = 2.0"), [], "move_fraction"),
    ("flume: mass of two points", FLUME.replace("mass = [[-1.272792, 1.272792], [-1.06066, 1.06066], [-0.989949, 1.131371], [-1.202082, 1.343503]]",
                                                 "mass = [[-1.272792, 1.272792], [-1.06066, 1.06066]]"), [], "mass"),
    ("flume: bingham missing arrival", FLUME.replace("arrival_time = 1.0             # s\n", ""), [], "arrival_time"),
    ("flume: unknown remesh", FLUME.replace("move_fraction = 0.15", 'move_fraction = 0.15\nremesh = "always"'), [], "remesh"),
    ("toe at the model's corner", '[case]\nstages = ["slope"]\n[slope]\nanalysis = "strength_reduction"\n'
     '[[slope.layers]]\npolygon = [[0, 0], [20, 0], [40, 10], [0, 10]]\n', [], "extend the ground beyond that corner"),
    ("slope without layers", '[case]\nstages = ["seepage", "slope"]\n[slope]\nmesh_size = 1.0\n', [], "layers"),
    ("demo: unknown slope key", DEMO.replace("[slope]", "[slope]\nmesh_siz = 1.0", 1), [], "mesh_siz"),
    ("cohesionless Drucker-Prager member", BUILDING.replace('model = "von_mises"', 'model = "drucker_prager"\ncohesion = 0.0\nfriction_angle = 30.0'),
     [], "must be > 0 Pa for model 'drucker_prager'"),
    ("demo: negative table depth", DEMO + "\n", ["seepage.table_depth=-1"], "table_depth"),
]
CASES_BAD += [
    ("override without =", None, ["structure.mesh_size"], "section.key=value"),
    ("override without a key", None, ["=5"], "section.key=value"),
    ("override without a section", None, ["mesh_size=0.1"], "section.key=value"),
    ("override of an unknown key", None, ["structure.mesh_sise=0.1"], "mesh_sise"),
    ("override of an unknown section", None, ["strukture.mesh_size=0.1"], "strukture"),
    ("override of a section with a value", None, ["structure=5"], "section.key=value"),
    ("override with a newline", None, ["structure.mesh_size=0.1\nrun.time_limit=1"], "line break"),
    ("override with a string for a number", None, ["structure.mesh_size=abc"], "mesh_size"),
    ("override past a list's end", None, ["structure.materials[3].yield_stress=1e6"], "no [3]"),
    ("override of a list entry of a non-list", None, ["structure.mesh_size[0]=1"], "mesh_size"),
    ("override with a NaN", None, ["structure.mesh_size=nan"], "mesh_size"),
    ("override with a huge number", None, ["structure.load_steps=" + "9" * 400], "load_steps"),
]


@pytest.mark.parametrize("name, text, overrides, words", CASES_BAD, ids=[c[0] for c in CASES_BAD])
def test_malformed_case_gets_a_message(tmp_path, name, text, overrides, words):
    path = tmp_path / "case.toml"
    path.write_text(BUILDING if text is None else text, encoding="utf-8")
    with pytest.raises(CaseError) as info:
        load_case(path, overrides)
    message = str(info.value)
    assert words in message, (name, message)
    for problem in info.value.problems:       # each names where it is and how to fix it
        assert problem.fix, (name, problem)


def test_there_are_at_least_sixty_malformed_inputs():
    assert len(CASES_BAD) >= 60


def test_a_utf8_bom_is_read():
    """A case saved by an editor with a byte-order mark is read like any other."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "case.toml"
        path.write_bytes(b"\xef\xbb\xbf" + BUILDING.encode())
        assert load_case(path).section("structure")["mesh_size"] == 0.1


@pytest.mark.parametrize("args, words", [
    (["run", "no-such-case"], "no such case file"),
    (["study", "fictive-building", "--vary", "structure.mesh_size=0.2", "--target", "abc"], "--target"),
    (["study", "fictive-building"], "--vary"),
    (["report", "/nonexistent/run"], "run"),
])
def test_command_line_mistakes_are_messages(tmp_path, args, words):
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and words in proc.stderr, proc.stderr
