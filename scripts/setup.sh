#!/usr/bin/env bash
# Set up vsreplay on this machine: the Debian packages its wheels need (Mesa EGL +
# llvmpipe, OpenMP), then a virtual environment in .venv with the project installed,
# then a check that every compiled dependency loads (scripts/check_install.py).
# Idempotent: a second run checks and returns in about a second.
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf 'setup: %s\n' "$*" >&2; }

# 1. Debian packages that the dependencies' wheels load from the system, found by
#    setting up in a fresh Debian 12 root (scripts/fresh-machine.sh):
#    - headless rendering (see docs/rendering.md): Mesa's EGL and llvmpipe;
#    - libgomp1: OpenMP, which the Pinocchio wheel (`pin`) links against.
DEB_PACKAGES=(libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libgomp1)
if command -v dpkg-query >/dev/null 2>&1; then
  missing=()
  for p in "${DEB_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if ((${#missing[@]})); then
    if [ "$(id -u)" -ne 0 ]; then
      say "missing Debian packages: ${missing[*]}"
      say "installing them needs root: run this script as root, or 'sudo apt-get install ${missing[*]}'"
      exit 1
    fi
    say "installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
else
  say "not a Debian system: make sure Mesa's EGL and GL libraries (llvmpipe) are installed"
fi

# 2. A Python >= 3.11 that can make a venv.
PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
  say "need Python >= 3.11 as '$PY' (set PYTHON=/path/to/python3.11)"
  exit 1
fi
if ! "$PY" -c 'import ensurepip, venv' 2>/dev/null; then
  ver=$("$PY" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
  if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null 2>&1; then
    say "installing python${ver}-venv"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "python${ver}-venv" >/dev/null
  else
    say "'$PY' cannot create virtual environments: install python${ver}-venv (as root)"
    exit 1
  fi
fi

# 3. The virtual environment, reinstalled only when pyproject.toml changes.
if [ ! -x .venv/bin/python ]; then
  say "creating .venv"
  "$PY" -m venv .venv
fi
stamp=".venv/.vsreplay-installed"
want=$( (sha256sum pyproject.toml; .venv/bin/python --version) | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! .venv/bin/python -c 'import vsreplay' 2>/dev/null; then
  say "installing vsreplay and its dependencies into .venv (a few minutes the first time)"
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null
  .venv/bin/python -m pip install -q -e '.[test]'
  echo "$want" > "$stamp"
fi

# 4. Every compiled dependency loads and computes one small thing, so that a missing
#    system library is a one-line set-up error (module, library, Debian package), not a
#    failing test. The check costs about 5 s (4.9 s measured in a fresh Debian 12 root,
#    1.5 s of it one EGL context and frame, most of the rest imports): too much for every
#    `scripts/test.sh`, whose stamped second run takes 0.2-0.3 s. So it is stamped, and
#    runs again whenever the Debian package database changes (/var/lib/dpkg/status: a
#    library removed, upgraded or installed), the venv's packages change (pip's install
#    stamp and the names and versions of the installed distributions), or the check or
#    the renderer module it goes through changes. Without a dpkg database there is
#    nothing to watch: it runs every time.
check_stamp=".venv/.vsreplay-checked"
check_want=
if [ -f /var/lib/dpkg/status ]; then
  check_want=$( (cat "$stamp"; sha256sum /var/lib/dpkg/status scripts/check_install.py \
                 vsreplay/synth/render.py; ls -d .venv/lib/python3*/site-packages/*.dist-info) \
               2>/dev/null | sha256sum | cut -d' ' -f1) || check_want=  # unreadable: check
fi
if [ -z "$check_want" ] || [ ! -f "$check_stamp" ] || [ "$(cat "$check_stamp")" != "$check_want" ]; then
  rm -f "$check_stamp"
  if ! .venv/bin/python scripts/check_install.py; then
    say "a compiled dependency does not load (above); install what is named and run again"
    exit 1
  fi
  [ -z "$check_want" ] || echo "$check_want" > "$check_stamp"
fi
say "ready: .venv/bin/vsreplay"
