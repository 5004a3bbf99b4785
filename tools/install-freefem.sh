#!/bin/sh
# Installs FreeFEM from the OS packages (Debian/Ubuntu) if it or its plugins/.idp library are
# missing, and MUMPS's header (libmumps-seq-dev: the flow factorises with its analysis kept,
# plugins/slidepm_mumps.cpp) if it can; without that header the flow uses FreeFEM's own MUMPS
# solver, slower. Quick when everything is there.
set -e
PACKAGES="freefem++ libfreefem++ libfreefem++-dev"
OPTIONAL="libmumps-seq-dev"
have() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "ok installed"; }
missing=""
optional=""
if command -v dpkg-query >/dev/null 2>&1; then
  for p in $PACKAGES; do have "$p" || missing="$missing $p"; done
  for p in $OPTIONAL; do have "$p" || optional="$optional $p"; done
else
  command -v FreeFem++ >/dev/null 2>&1 && exit 0
  echo "FreeFem++ is missing and this is not a Debian/Ubuntu system: install FreeFEM 4.x" >&2
  echo "yourself and put FreeFem++ on PATH (or set SLIDEPM_FREEFEM)." >&2
  exit 1
fi
[ -z "$missing$optional" ] && exit 0
if [ "$(id -u)" -eq 0 ]; then SUDO=""; else SUDO="sudo"; fi
if [ -n "$missing" ]; then
  echo "installing$missing"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing
fi
# the optional package: tried once per machine, never with a password prompt, and quickly
tried="${XDG_CACHE_HOME:-$HOME/.cache}/slidepm/optional-packages-tried"
if [ -n "$optional" ] && [ ! -e "$tried" ]; then
  { mkdir -p "$(dirname "$tried")" && touch "$tried"; } 2>/dev/null || true
  [ -n "$SUDO" ] && SUDO="sudo -n"
  echo "installing$optional (optional)"
  APT_QUICK="-o Acquire::Retries=0 -o Acquire::http::Timeout=20"
  if ! { $SUDO apt-get $APT_QUICK update -qq && \
         DEBIAN_FRONTEND=noninteractive $SUDO apt-get $APT_QUICK install -y -qq $optional; } >/dev/null 2>&1; then
    echo "could not install$optional: the flow uses FreeFEM's own MUMPS solver (slower);" \
         "install it with apt and run make setup again" >&2
  fi
fi
