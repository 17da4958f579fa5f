#!/usr/bin/env bash
# Set up vsreplay on this machine: Debian's headless GL packages (Mesa EGL +
# llvmpipe), then a virtual environment in .venv with the project installed.
# Idempotent: a second run checks and returns in about a second.
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf 'setup: %s\n' "$*" >&2; }

# 1. Debian packages for headless rendering (see README, "Rendering").
GL_PACKAGES=(libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri)
if command -v dpkg-query >/dev/null 2>&1; then
  missing=()
  for p in "${GL_PACKAGES[@]}"; do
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
say "ready: .venv/bin/vsreplay"
