#!/bin/sh
# Installs FreeFEM from the OS packages (Debian/Ubuntu) if it or its plugins/.idp library are
# missing. Quick when everything is there.
set -e
PACKAGES="freefem++ libfreefem++ libfreefem++-dev"
have() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "ok installed"; }
missing=""
if command -v dpkg-query >/dev/null 2>&1; then
  for p in $PACKAGES; do have "$p" || missing="$missing $p"; done
else
  command -v FreeFem++ >/dev/null 2>&1 && exit 0
  echo "FreeFem++ is missing and this is not a Debian/Ubuntu system: install FreeFEM 4.x" >&2
  echo "yourself and put FreeFem++ on PATH (or set SLIDEPM_FREEFEM)." >&2
  exit 1
fi
[ -z "$missing" ] && exit 0
echo "installing$missing"
if [ "$(id -u)" -eq 0 ]; then SUDO=""; else SUDO="sudo"; fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing
