#!/bin/sh
# Discharge of the demo slope's seepage stage against the mesh size.
cd "$(dirname "$0")/.." && exec .venv/bin/slidepm study demo --set 'case.stages=["seepage"]' \
  --vary slope.mesh_size=2.0,1.0,0.5 --target 1% "$@"
