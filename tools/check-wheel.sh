#!/bin/sh
# Builds the wheel, installs it in a fresh venv outside the checkout and runs slidepm from there:
# the package must carry its FreeFEM scripts, templates and cases (CI runs this after the tests).
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$root/.venv/bin/python" -m pip wheel "$root" --no-deps -q -w "$work/dist"
python3 -m venv "$work/venv"
"$work/venv/bin/pip" install -q "$work"/dist/slidepm-*.whl
cd "$work"
"$work/venv/bin/slidepm" list > /dev/null
"$work/venv/bin/slidepm" validate demo-scene
"$work/venv/bin/slidepm" init mycase > /dev/null
"$work/venv/bin/slidepm" validate mycase
"$work/venv/bin/slidepm" run fictive-building --out runs --no-figures --set structure.mesh_size=0.3 > run.log
grep -q "verdict: damage class" run.log
"$work/venv/bin/python" -c "import slidepm; print('import slidepm', slidepm.__version__)"
echo "wheel: installed and ran from $work"
