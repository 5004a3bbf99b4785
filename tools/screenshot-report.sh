#!/usr/bin/env bash
# Check a run's report in a real browser: write RUN_DIR/report.html (slidepm report) and take a
# headless Chromium screenshot of it, RUN_DIR/report-screenshot.png, to look at.
#
#   tools/screenshot-report.sh runs/demo [WIDTH [HEIGHT]]     (default 1280 x 4000 px)
#
# Needs Chromium (not needed by the tests or CI): on Debian `sudo apt-get install -y chromium`,
# on Ubuntu `sudo apt-get install -y chromium-browser` (or set CHROMIUM to its executable).
set -euo pipefail
cd "$(dirname "$0")/.."

if [ $# -lt 1 ]; then
  echo "usage: $0 RUN_DIR [WIDTH [HEIGHT]]   e.g. $0 runs/demo" >&2
  exit 2
fi
run_dir=$1
width=${2:-1280}
height=${3:-4000}

browser=${CHROMIUM:-}
if [ -z "$browser" ]; then
  for name in chromium chromium-browser google-chrome; do
    if command -v "$name" >/dev/null 2>&1; then browser=$name; break; fi
  done
fi
if [ -z "$browser" ]; then
  echo "no Chromium found: install it (Debian: sudo apt-get install -y chromium;" \
       "Ubuntu: sudo apt-get install -y chromium-browser) or set CHROMIUM=/path/to/chrome" >&2
  exit 4
fi

slidepm=.venv/bin/slidepm
[ -x "$slidepm" ] || slidepm=slidepm
"$slidepm" report "$run_dir"
page=$(cd "$run_dir" && pwd)/report.html
shot=$(cd "$run_dir" && pwd)/report-screenshot.png
"$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars \
  --window-size="$width,$height" --screenshot="$shot" "file://$page" 2>/dev/null
echo "screenshot: $shot"
