#!/bin/sh
# Critical water depth and factor of safety of the 2:1 slope (cases/slope-2to1) against the mesh:
# uniform meshes, then a 1.6 m mesh with one adaptive pass refined along the failure surface
# (the band size is varied); both analysis modes. Then the demo slope with its 1.5 m first pass
# and the band size varied.
# Tables, CSV/JSON and the error-time plots land in
# runs/{uniform,adaptive,uniform-srf,adaptive-srf}/slope-2to1-study/ and
# runs/demo-adaptive/demo-study/ (docs/performance.md records the figures). About 40 min in all.
set -e
cd "$(dirname "$0")/.."
STUDY=".venv/bin/slidepm study"
ADAPT="--set slope.mesh_size=1.6 --set slope.adapt_passes=1 --set slope.adapt_width=3.2"
SRF="--set slope.analysis=strength_reduction --set slope.srf_tolerance=0.002"
$STUDY slope-2to1 --vary slope.mesh_size=1.6,1.13,0.8,0.566 --workers 1 --out runs/uniform "$@"
$STUDY slope-2to1 --vary slope.adapt_size=0.566,0.4,0.283 $ADAPT --workers 1 --out runs/adaptive "$@"
$STUDY slope-2to1 --vary slope.mesh_size=1.6,1.13,0.8 $SRF --workers 1 --out runs/uniform-srf "$@"
$STUDY slope-2to1 --vary slope.adapt_size=0.566,0.4,0.283 $ADAPT $SRF --workers 1 --out runs/adaptive-srf "$@"
$STUDY demo --vary slope.adapt_size=0.48,0.34,0.24,0.17 --set slope.water_rise_tolerance=0.005 \
  --workers 1 --out runs/demo-adaptive "$@"
