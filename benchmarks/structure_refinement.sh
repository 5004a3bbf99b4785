#!/bin/sh
# Capacity, structural yield and drift of the fictive building against the mesh size.
cd "$(dirname "$0")/.." && exec .venv/bin/slidepm study fictive-building \
  --vary structure.mesh_size=0.2,0.1,0.05 --target 3% "$@"
