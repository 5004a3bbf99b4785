"""The case file: its schema (every key with type, unit, default, range), loading and validation.

A case is a TOML file in SI units with one section per stage. :func:`load_case` returns a
:class:`Case` whose sections hold typed values with every default filled in, or raises
:class:`CaseError` listing every problem found, each naming the file, the key path, the bad value
and the fix. Nothing here runs a solver.
"""
from __future__ import annotations

import copy
import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import shapely
from shapely.geometry import LineString, Polygon
from shapely.validation import explain_validity

from . import geometry

STAGES = ("seepage", "slope", "propagation", "structure")


# ---------------------------------------------------------------------------------------------
# schema
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Key:
    """One case key. ``kind`` is one of float, int, bool, str, choice, polygon, box, list_str."""

    kind: str
    doc: str
    unit: str = "-"
    default: Any = None  # None: required (unless optional)
    low: float | None = None
    high: float | None = None
    low_open: bool = False  # True: value must be > low rather than >= low
    choices: tuple[str, ...] = ()
    optional: bool = False  # may be absent with no default


@dataclass(frozen=True)
class Section:
    doc: str
    keys: dict[str, Key]
    table_array: bool = False  # [[section]] (a list of tables) rather than [section]
    subsections: dict[str, "Section"] = field(default_factory=dict)


LAYER = Section(
    "One soil layer of the slope model, as a closed polygon; layers tile the model without "
    "overlaps or gaps.",
    {
        "name": Key("str", "Layer name, for messages and figures only.", default=""),
        "polygon": Key("polygon", "Outline as [[x, y], ...] anticlockwise or clockwise; the "
                       "last point may repeat the first.", unit="m"),
        "density": Key("float", "Bulk density of the soil.", unit="kg/m3", default=2000.0,
                       low=500.0, high=5000.0),
        "conductivity": Key("float", "Saturated hydraulic conductivity.", unit="m/s",
                            default=1.0e-5, low=0.0, high=1.0, low_open=True),
    },
    table_array=True,
)

REFINE = Section(
    "A box in which the mesh is finer.",
    {
        "box": Key("box", "Box [x0, y0, x1, y1].", unit="m"),
        "size": Key("float", "Element size inside the box.", unit="m", low=0.0, low_open=True),
    },
    table_array=True,
)

SCHEMA: dict[str, Section] = {
    "case": Section(
        "What the case is and which stages it computes.",
        {
            "title": Key("str", "One-line title for reports.", default=""),
            "description": Key("str", "Where the case's numbers come from.", default=""),
            "stages": Key("list_str", "Stages to compute, in pipeline order.", default=["seepage"],
                          choices=STAGES),
        },
    ),
    "slope": Section(
        "The slope model (first model of the paper): geometry, soil layers and mesh. Used by the "
        "seepage and slope stages.",
        {
            "mesh_size": Key("float", "Global element size.", unit="m", default=2.0, low=0.0,
                             low_open=True),
        },
        subsections={"layers": LAYER, "refine": REFINE},
    ),
    "seepage": Section(
        "Steady seepage: the groundwater table and the Darcy solver.",
        {
            "table_depth": Key("float", "Depth of the groundwater table below the ground surface "
                               "at both model sides (used where table_left/right are not given).",
                               unit="m", default=5.0, low=0.0),
            "table_left": Key("float", "Water table elevation at the left side; overrides "
                              "table_depth there.", unit="m", optional=True),
            "table_right": Key("float", "Water table elevation at the right side; overrides "
                               "table_depth there.", unit="m", optional=True),
            "recharge": Key("float", "Infiltration rate on the ground surface (flux per unit "
                            "length of surface).", unit="m/s", default=0.0, low=0.0, high=1.0e-2),
            "kr_min": Key("float", "Relative conductivity of dry soil (floor of the unsaturated "
                          "law).", default=1.0e-4, low=1.0e-9, high=0.1),
            "transition": Key("float", "Pressure-head range over which the relative conductivity "
                              "falls from 1 to kr_min; 0 means half the mesh size.", unit="m",
                              default=0.0, low=0.0),
            "max_iterations": Key("int", "Cap on Picard iterations.", default=200, low=1,
                                  high=100000),
            "tolerance": Key("float", "Convergence: largest head step relative to the head "
                             "difference across the model.", default=1.0e-7, low=1e-14, high=0.1,
                             low_open=True),
            "water_density": Key("float", "Density of pore water.", unit="kg/m3", default=1000.0,
                                 low=900.0, high=1300.0),
            "gravity": Key("float", "Gravitational acceleration.", unit="m/s2", default=9.81,
                           low=0.0, high=30.0, low_open=True),
        },
    ),
    "run": Section(
        "How the stages are run.",
        {
            "time_limit": Key("float", "Wall-clock limit of each FreeFEM run.", unit="s",
                              default=900.0, low=1.0, high=86400.0),
        },
    ),
}

#: Unit words a user may type in a value, and the SI factor to convert it.
UNIT_FACTORS = {
    "pa": 1.0, "kpa": 1e3, "mpa": 1e6, "gpa": 1e9, "n": 1.0, "kn": 1e3, "mn": 1e6,
    "m": 1.0, "cm": 1e-2, "mm": 1e-3, "km": 1e3, "s": 1.0, "min": 60.0, "h": 3600.0,
    "kg/m3": 1.0, "t/m3": 1e3, "g/cm3": 1e3, "kn/m3": 1e3, "m/s": 1.0, "cm/s": 1e-2,
    "mm/s": 1e-3, "m/day": 1 / 86400, "deg": 1.0, "kn/m2": 1e3, "kn/m": 1e3,
}


# ---------------------------------------------------------------------------------------------
# errors
# ---------------------------------------------------------------------------------------------
@dataclass
class Problem:
    file: str
    key: str
    value: Any
    message: str
    fix: str

    def __str__(self) -> str:
        shown = _short(self.value)
        where = f"{self.file}: {self.key}" if self.key else self.file
        text = f"{where}: {self.message}"
        if shown is not None:
            text += f" (got {shown})"
        return text + f". Fix: {self.fix}"


def _short(value: Any) -> str | None:
    if value is _MISSING:
        return None
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class CaseError(ValueError):
    """Everything wrong with a case file, one :class:`Problem` each."""

    def __init__(self, problems: Sequence[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


_MISSING = object()


# ---------------------------------------------------------------------------------------------
# the case
# ---------------------------------------------------------------------------------------------
@dataclass
class Case:
    path: Path  # the case file
    name: str  # the case's folder-safe name (file stem)
    data: dict[str, Any]  # validated sections with defaults filled

    @property
    def folder(self) -> Path:
        return self.path.parent

    @property
    def stages(self) -> list[str]:
        return list(self.data["case"]["stages"])

    def section(self, name: str) -> dict[str, Any]:
        return self.data[name]


def parse_override(text: str) -> tuple[list[str], Any]:
    """``section.key=value`` from the command line: the value is read as TOML when it parses
    (numbers, booleans, arrays), as a plain string otherwise."""
    if "=" not in text:
        raise CaseError([Problem("--set", text, _MISSING, "an override must look like "
                                 "section.key=value", "write e.g. --set seepage.table_depth=3.0")])
    path, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return [p for p in path.strip().split(".") if p], value


def load_case(path: str | Path, overrides: Sequence[str] = ()) -> Case:
    """Read, complete and validate a case file; raise :class:`CaseError` with every problem."""
    path = Path(path)
    if path.is_dir():
        path = path / "case.toml"
    fname = str(path)
    if not path.is_file():
        raise CaseError([Problem(fname, "", _MISSING, "no such case file",
                                 "give the path of a case .toml file, or a shipped case name "
                                 "from `slidepm list`")])
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise CaseError([Problem(fname, "", _MISSING, f"is not valid TOML: {exc}",
                                 "correct the TOML syntax at the line given")]) from None
    except UnicodeDecodeError:
        raise CaseError([Problem(fname, "", _MISSING, "is not UTF-8 text",
                                 "save the case file as UTF-8 text")]) from None
    for text in overrides:
        keys, value = parse_override(text)
        target = raw
        for k in keys[:-1]:
            target = target.setdefault(k, {})
            if not isinstance(target, dict):
                raise CaseError([Problem("--set", text, _MISSING, f"{k} is not a section",
                                         "override a key inside a section")])
        target[keys[-1]] = value
    problems: list[Problem] = []
    data = _check_sections(raw, SCHEMA, fname, "", problems)
    if not problems:
        _check_geometry(data, fname, problems)
        _check_cross_keys(data, fname, problems)
    if problems:
        raise CaseError(problems)
    return Case(path, _safe_name(path.stem if path.stem != "case" else path.parent.name), data)


def _safe_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text) or "case"


def _check_sections(raw: dict, schema: dict[str, Section], fname: str, prefix: str,
                    problems: list[Problem]) -> dict:
    out: dict[str, Any] = {}
    for name in raw:
        if name not in schema:
            problems.append(_unknown(fname, prefix + name, raw[name], schema.keys(), "section"))
    for name, section in schema.items():
        value = raw.get(name, _MISSING)
        where = prefix + name
        if section.table_array:
            items = [] if value is _MISSING else value
            if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
                problems.append(Problem(fname, where, value, "must be a list of tables",
                                        f"write each entry as a [[{where}]] block"))
                out[name] = []
                continue
            out[name] = [_check_table(item, section, fname, f"{where}[{i}]", problems)
                         for i, item in enumerate(items)]
        else:
            if value is _MISSING:
                value = {}
            if not isinstance(value, dict):
                problems.append(Problem(fname, where, value, "must be a section (a table)",
                                        f"write it as a [{where}] header followed by keys"))
                value = {}
            out[name] = _check_table(value, section, fname, where, problems)
    return out


def _check_table(raw: dict, section: Section, fname: str, where: str,
                 problems: list[Problem]) -> dict:
    out: dict[str, Any] = {}
    allowed = list(section.keys) + list(section.subsections)
    for key in raw:
        if key not in allowed:
            problems.append(_unknown(fname, f"{where}.{key}", raw[key], allowed, "key"))
    for key, spec in section.keys.items():
        path = f"{where}.{key}"
        if key not in raw:
            if spec.default is None and not spec.optional:
                problems.append(Problem(fname, path, _MISSING, "is required but missing",
                                        f"add {key} = ... ({spec.doc} Unit: {spec.unit})"))
            out[key] = copy.deepcopy(spec.default)
            continue
        out[key] = _check_value(raw[key], spec, fname, path, problems)
    if section.subsections:
        sub_raw = {k: raw[k] for k in section.subsections if k in raw}
        out.update(_check_sections(sub_raw, section.subsections, fname, where + ".", problems))
    return out


def _unknown(fname: str, path: str, value: Any, allowed, what: str) -> Problem:
    name = path.rsplit(".", 1)[-1]
    name = re.sub(r"\[\d+\]$", "", name)
    close = difflib.get_close_matches(name, list(allowed), n=1, cutoff=0.6)
    fix = f"did you mean {close[0]!r}?" if close else ""
    fix = (fix + " " if fix else "") + f"known {what}s here: {', '.join(sorted(allowed))}"
    return Problem(fname, path, _MISSING, f"unknown {what}", fix)


def _unit_hint(text: str, spec: Key) -> str:
    m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*([A-Za-z/0-9]+)\s*", text)
    if m:
        unit = m.group(2).lower()
        if unit in UNIT_FACTORS:
            try:
                si = float(m.group(1)) * UNIT_FACTORS[unit]
                return f"write the number in {spec.unit} without a unit: {si:g}"
            except ValueError:
                pass
    return f"write a plain number in {spec.unit}"


def _check_value(value: Any, spec: Key, fname: str, path: str, problems: list[Problem]) -> Any:
    def bad(message: str, fix: str) -> Any:
        problems.append(Problem(fname, path, value, message, fix))
        return copy.deepcopy(spec.default)

    kind = spec.kind
    if kind in ("float", "int"):
        if isinstance(value, str):
            return bad(f"must be a number in {spec.unit}, not text", _unit_hint(value, spec))
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return bad(f"must be a number in {spec.unit}", f"write a plain number in {spec.unit}")
        if kind == "int" and not (isinstance(value, int) or float(value).is_integer()):
            return bad("must be a whole number", "drop the decimals")
        number = int(value) if kind == "int" else float(value)
        if not math.isfinite(number):
            return bad("must be finite", "write a finite number")
        return _check_range(number, spec, bad)
    if kind == "bool":
        if not isinstance(value, bool):
            return bad("must be true or false", "write true or false (no quotes)")
        return value
    if kind == "str":
        if not isinstance(value, str):
            return bad("must be text", 'write it in double quotes, e.g. "..."')
        return value
    if kind == "choice":
        if value not in spec.choices:
            close = difflib.get_close_matches(str(value), spec.choices, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            return bad("is not one of the allowed values", hint + "use one of " + ", ".join(spec.choices))
        return value
    if kind == "list_str":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            return bad("must be a list of names", 'write e.g. ["seepage"]')
        for v in value:
            if spec.choices and v not in spec.choices:
                close = difflib.get_close_matches(v, spec.choices, n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                return bad(f"names an unknown item {v!r}", hint + "use " + ", ".join(spec.choices))
        return list(value)
    if kind == "polygon":
        return _check_polygon(value, bad)
    if kind == "box":
        if (not isinstance(value, list) or len(value) != 4
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            return bad("must be four numbers [x0, y0, x1, y1]", "write e.g. box = [10.0, 0.0, 30.0, 20.0]")
        x0, y0, x1, y1 = map(float, value)
        if x0 == x1 or y0 == y1:
            return bad("has no area", "give two different x and two different y")
        return [x0, y0, x1, y1]
    raise AssertionError(f"schema kind {kind}")


def _check_range(number: float, spec: Key, bad: Callable[[str, str], Any]) -> Any:
    low, high = spec.low, spec.high
    if low is not None and (number < low or (spec.low_open and number <= low)):
        relation = ">" if spec.low_open else ">="
        hint = ""
        if high is not None:
            hint = f" (range {low:g} to {high:g} {spec.unit})"
        return bad(f"must be {relation} {low:g} {spec.unit}{hint}", f"give a value {relation} {low:g}")
    if high is not None and number > high:
        hint = ""
        if spec.unit in ("Pa",) and number / 1e3 <= high:
            hint = "; if you wrote kPa, divide by 1000"
        return bad(f"must be <= {high:g} {spec.unit}", f"give a value <= {high:g}{hint}")
    return number


def _check_polygon(value: Any, bad: Callable[[str, str], Any]) -> Any:
    if not isinstance(value, list) or not all(
        isinstance(p, list) and len(p) == 2
        and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)
        for p in value
    ):
        return bad("must be a list of [x, y] points in m", "write e.g. [[0, 0], [50, 0], [50, 10], [0, 20]]")
    points = [(float(x), float(y)) for x, y in value]
    if len(points) > 1 and points[0] == points[-1]:
        points = points[:-1]
    if len(points) < 3:
        return bad("has fewer than 3 distinct points", "give at least 3 points")
    for i in range(len(points)):
        if points[i] == points[(i + 1) % len(points)]:
            return bad(f"repeats point {points[i]} (points {i} and {i + 1})", "remove the repeated point")
    poly = Polygon(points)
    if not poly.is_valid:
        ring = LineString(points + [points[0]])
        where = explain_validity(poly)
        return bad(f"crosses itself ({where})" if not ring.is_simple else f"is not a simple polygon ({where})",
                   "reorder the points so that the outline does not cross itself")
    if poly.area <= 1e-12:
        return bad("has zero area", "give points that enclose an area")
    return points


# ---------------------------------------------------------------------------------------------
# geometry and cross-key checks
# ---------------------------------------------------------------------------------------------
def slope_outline(data: dict) -> Polygon:
    return geometry.slope_outline([layer["polygon"] for layer in data["slope"]["layers"]])


def table_levels(data: dict) -> tuple[float, float]:
    """Water table elevation [m] at the left and right sides of the slope model."""
    outline = slope_outline(data)
    xmin, _, xmax, _ = outline.bounds
    seep = data["seepage"]
    left = seep.get("table_left")
    right = seep.get("table_right")
    if left is None:
        left = geometry.surface_elevation_at(outline, xmin) - seep["table_depth"]
    if right is None:
        right = geometry.surface_elevation_at(outline, xmax) - seep["table_depth"]
    return float(left), float(right)


def _check_geometry(data: dict, fname: str, problems: list[Problem]) -> None:
    needs_slope = any(s in data["case"]["stages"] for s in ("seepage", "slope"))
    layers = data["slope"]["layers"]
    if needs_slope and not layers:
        problems.append(Problem(fname, "slope.layers", _MISSING, "the slope model has no layers",
                                "add at least one [[slope.layers]] block with a polygon"))
        return
    polys = [Polygon(layer["polygon"]) for layer in layers]
    for i in range(len(polys)):
        for j in range(i + 1, len(polys)):
            overlap = polys[i].intersection(polys[j]).area
            if overlap > 1e-9 * max(polys[i].area, polys[j].area):
                problems.append(Problem(
                    fname, f"slope.layers[{j}].polygon", _MISSING,
                    f"overlaps slope.layers[{i}] over {overlap:.3g} m2",
                    "make the two layers meet along a shared boundary instead of overlapping"))
    if problems or not polys:
        return
    union = shapely.union_all(polys)
    if union.geom_type != "Polygon":
        problems.append(Problem(fname, "slope.layers", _MISSING,
                                f"the layers form {len(union.geoms)} separate pieces",
                                "layers must touch each other along shared edges (no gaps)"))
        return
    if len(union.interiors) > 0:
        hole = Polygon(union.interiors[0])
        problems.append(Problem(fname, "slope.layers", _MISSING,
                                f"the layers leave a gap of {hole.area:.3g} m2 near "
                                f"({hole.centroid.x:.3g}, {hole.centroid.y:.3g}) m",
                                "move the layer boundaries so that neighbouring layers share their interface"))
        return
    xmin, _, xmax, _ = union.bounds
    for side, x in (("left", xmin), ("right", xmax)):
        edge = union.intersection(LineString([(x, union.bounds[1] - 1), (x, union.bounds[3] + 1)]))
        if edge.length <= 0:
            problems.append(Problem(fname, "slope.layers", _MISSING,
                                    f"the model has no vertical {side} side at x = {x:g} m",
                                    f"close the model with a vertical edge at its {side} end"))


def _check_cross_keys(data: dict, fname: str, problems: list[Problem]) -> None:
    stages = data["case"]["stages"]
    order = [s for s in STAGES if s in stages]
    if order != list(stages):
        problems.append(Problem(fname, "case.stages", stages, "stages are out of pipeline order",
                                f"list them as {order}"))
    if len(set(stages)) != len(stages):
        problems.append(Problem(fname, "case.stages", stages, "lists a stage twice",
                                "list each stage once"))
    if "seepage" in stages or "slope" in stages:
        outline = slope_outline(data)
        xmin, _, xmax, _ = outline.bounds
        left, right = table_levels(data)
        for side, x, level in (("left", xmin, left), ("right", xmax, right)):
            base = geometry.base_elevation_at(outline, x)
            top = geometry.surface_elevation_at(outline, x)
            key = f"seepage.table_{side}" if data["seepage"].get(f"table_{side}") is not None \
                else "seepage.table_depth"
            if level <= base:
                problems.append(Problem(
                    fname, key, data["seepage"].get(f"table_{side}", data["seepage"]["table_depth"]),
                    f"puts the water table at {level:g} m at the {side} side, at or below the model "
                    f"base ({base:g} m)",
                    f"give a table between {base:g} m and {top:g} m there (depth below "
                    f"{top - base:g} m)"))
            elif level > top + 1e-9:
                problems.append(Problem(
                    fname, key, level, f"puts the water table above the ground surface ({top:g} m) "
                    f"at the {side} side", f"give a level at or below {top:g} m"))
