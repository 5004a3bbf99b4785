"""`slidepm study --preset NAME`: the extremes suite's axes that are plain case keys, as studies
of a shipped case (issue 7). Each run of such a study records its outcome (the run's checks, or
the message it stopped with) next to its figures and time.

The axes that change a geometry (flume angles, acute corners, tiny and very large masses, a
near-vertical cut, slender walls) or one entry of a list of tables (a layer's c or phi, a
building material) are not keys: they stay in tests/extremes, which builds those cases.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .case import CaseError, Problem

#: the 45 deg flume as the extremes suite coarsens it (no snapshots, 0.05 m), full travel
FLUME = ["propagation.mesh_size=0.05", "propagation.snapshots=0", "run.time_limit=240"]
TWO_PHASE = ["propagation.phases=2", "propagation.solid_fraction=0.5"]


@dataclass(frozen=True)
class Preset:
    case: str                     # a shipped case
    description: str
    vary: dict[str, list] = field(default_factory=dict)
    fixed: tuple[str, ...] = ()   # --set texts for every run


PRESETS = {
    "flume-viscosity": Preset(
        "flume-45", "viscosity from 1e-3 to 1e7 Pa s (Eq. 11 gives about 70)",
        {"propagation.viscosity": [1.0e-3, 1.0, 70.0, 1.0e4, 1.0e7]}, tuple(FLUME)),
    "flume-density-ratio": Preset(
        "flume-45", "two phases, solid / fluid density ratio 1, 2, 3 (no drag)",
        {"propagation.fluid_density": [1379.0, 689.5, 459.7]},
        tuple(FLUME + TWO_PHASE + ["propagation.drag=0.0"])),
    "flume-drag": Preset(
        "flume-45", "two phases (density ratio 3), drag K' from 0 to 1e9",
        {"propagation.drag": [0.0, 1.0e3, 1.0e6, 1.0e9]},
        tuple(FLUME + TWO_PHASE + ["propagation.fluid_density=459.7"])),
    "flume-time-step": Preset(
        "flume-45", "largest time step from the default to 100 times it, and the move limit "
        "from 0.15 to 1 element per step",
        {"propagation.time_step": [0.005, 0.5], "propagation.move_fraction": [0.15, 1.0]},
        tuple(FLUME)),
    "flume-mesh": Preset(
        "flume-45", "element size from 0.15 m (2 elements across the block) to 0.02 m",
        {"propagation.mesh_size": [0.15, 0.1, 0.05, 0.03, 0.02]},
        ("propagation.snapshots=0", "run.time_limit=600")),
    "slope-water-table": Preset(
        "demo", "water table from the surface to 5.9 m below it (0.1 m above the model base at "
        "the right side)", {"seepage.table_depth": [0.0, 1.5, 3.0, 4.5, 5.9]},
        ("slope.adapt_passes=0", "slope.mesh_size=1.0", "run.time_limit=240")),
    "building-demand": Preset(
        "fictive-building", "impact force from 1/10 to 40 times the capacity (25 kN/m to 10 MN/m)",
        {"structure.load.peak_force": [2.5e4, 1.5e5, 1.0e6, 1.0e7]},
        ("structure.mesh_size=0.15", "run.time_limit=120")),
    "building-load-steps": Preset(
        "fictive-building", "load steps from 5 to 160",
        {"structure.load_steps": [5, 20, 40, 160]}, ("structure.mesh_size=0.15",)),
}


def get(name: str) -> Preset:
    """The preset called ``name``; an unknown name is a CaseError that lists them all."""
    if name not in PRESETS:
        listing = "; ".join(f"{n} ({p.case}: {p.description})" for n, p in PRESETS.items())
        raise CaseError([Problem("--preset", "", name, "is not a study preset",
                                 f"use one of: {listing}")])
    return PRESETS[name]


def vary_texts(preset: Preset) -> list[str]:
    """The preset's grid as --vary texts (KEY=V1,V2,...)."""
    return [f"{key}={','.join(repr(v) if isinstance(v, str) else str(v) for v in values)}"
            for key, values in preset.vary.items()]
