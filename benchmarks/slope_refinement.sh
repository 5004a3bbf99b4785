#!/bin/sh
# Critical water depth and triggered area of the demo slope against the mesh size (uniform mesh).
cd "$(dirname "$0")/.." && exec .venv/bin/slidepm study demo --set 'slope.refine=[]' \
  --vary slope.mesh_size=3.0,1.5,0.75 --target 5% "$@"
