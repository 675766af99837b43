#!/usr/bin/env bash
# Set-up and everyday commands. On a fresh clone:
#   ./dev.sh demo    installs everything (virtualenv in .venv, system GL libraries if missing) and runs the demo
#   ./dev.sh test    installs everything and runs the whole test suite (what CI runs)
# Other verbs: ./dev.sh setup | ./dev.sh bench
set -euo pipefail
cd "$(dirname "$0")"
VENV=${VENV:-.venv}
PY="$VENV/bin/python"

need_system_gl() {
  # moderngl's headless context needs EGL and Mesa's software rasteriser (llvmpipe).
  ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1' && ldconfig -p 2>/dev/null | grep -q 'libGL.so.1' && \
    ls /usr/lib/*/dri/swrast_dri.so /usr/lib/*/dri/kms_swrast_dri.so >/dev/null 2>&1 && return 1
  return 0
}

setup() {
  if need_system_gl; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
      echo "[setup] installing EGL/Mesa system libraries (libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri)"
      apt-get update -qq && apt-get install -y -qq libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri >/dev/null
    else
      echo "[setup] warning: EGL/Mesa libraries not found; install libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri" >&2
    fi
  fi
  if ! command -v gcc >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    # gcc compiles the CasADi-generated IK kernels (a slower pure-CasADi path is used without it)
    apt-get update -qq && apt-get install -y -qq gcc >/dev/null || true
  fi
  if command -v npm >/dev/null 2>&1 && [ ! -d .cache/gltf-validator/node_modules/gltf-validator ]; then
    # the Khronos glTF validator checks exported files in the tests (skipped with a reason if absent)
    timeout 300 npm install --silent --prefix .cache/gltf-validator gltf-validator >/dev/null 2>&1 || \
      echo "[setup] note: could not install gltf-validator from npm; its test will be skipped" >&2
  fi
  if ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    # the viewer's browser tests drive Debian's chromium through playwright (skipped with a reason without it)
    apt-get update -qq && apt-get install -y -qq chromium >/dev/null || true
  fi
  if command -v npm >/dev/null 2>&1 && [ ! -f .cache/three/node_modules/three/build/three.module.js ]; then
    # three.js for the viewer page (retarget view), served from this folder: no CDN, works offline
    timeout 300 npm install --silent --prefix .cache/three three >/dev/null 2>&1 || \
      echo "[setup] note: could not install three from npm; retarget view and its tests need it" >&2
  fi
  local stamp="$VENV/.installed-$(sha256sum pyproject.toml | cut -c1-12)"
  if [ ! -f "$stamp" ]; then
    echo "[setup] creating $VENV and installing the project (pip install -e '.[dev]')"
    [ -x "$PY" ] || python3 -m venv "$VENV"
    "$PY" -m pip install -q --upgrade pip >/dev/null
    "$PY" -m pip install -q -e '.[dev]'
    rm -f "$VENV"/.installed-*
    touch "$stamp"
  fi
}

case "${1:-demo}" in
  setup) setup ;;
  demo) setup; shift || true; "$VENV/bin/retarget" demo -o "${DEMO_OUT:-demo_out}" "$@" ;;
  test) setup; shift || true; "$PY" -m pytest "$@" ;;
  bench) setup; for b in bench/*.py; do echo "== $b"; "$PY" "$b"; done ;;
  *) echo "usage: ./dev.sh [setup|demo|test|bench]" >&2; exit 2 ;;
esac
