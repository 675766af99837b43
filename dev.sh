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

# Blender as a Python module (PyPI's bpy) in its own virtualenv: the tests import the project's BVH
# and glTF files with Blender's own importers. Each bpy release is built for one Python version, so the
# interpreter picks the release: 3.13 -> bpy 5.3.1, 3.11 -> bpy 5.0.1 (pyenv's interpreters included).
BLENDER_VENV=${BLENDER_VENV:-.venv-blender}
find_blender_python() {
  local c
  for c in python3.13 "$(pyenv root 2>/dev/null || echo /nonexistent)"/versions/3.13*/bin/python3.13 \
           python3.11 "$(pyenv root 2>/dev/null || echo /nonexistent)"/versions/3.11*/bin/python3.11; do
    if "$c" -c 'import sys, venv; assert sys.version_info[:2] in ((3, 13), (3, 11))' >/dev/null 2>&1; then
      echo "$c"; return 0
    fi
  done
  return 1
}

setup_blender() {
  local py spec
  if ! py=$(find_blender_python); then
    echo "[setup] note: no Python 3.13 or 3.11 for Blender's bpy; the Blender tests will be skipped" >&2
    return 0
  fi
  case "$("$py" -c 'import sys; print(sys.version_info[1])')" in
    13) spec="bpy==5.3.1" ;;
    *) spec="bpy==5.0.1" ;;
  esac
  [ "$(cat "$BLENDER_VENV/.installed-bpy" 2>/dev/null)" = "$spec" ] && return 0
  echo "[setup] installing Blender ($spec, ~430 MB download, 1.1 GB installed) into $BLENDER_VENV with $py"
  rm -rf "$BLENDER_VENV"
  if "$py" -m venv "$BLENDER_VENV" && timeout 900 "$BLENDER_VENV/bin/python" -m pip install -q "$spec" && \
     "$BLENDER_VENV/bin/python" -c 'import bpy' >/dev/null 2>&1; then
    echo "$spec" > "$BLENDER_VENV/.installed-bpy"
  else
    echo "[setup] note: could not install $spec; the Blender tests will be skipped" >&2
  fi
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
  if ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    # the browser tests play the previews in Debian's chromium, driven by Playwright's Python package
    # (Playwright's own browser downloads are never used); skipped with a reason without it
    echo "[setup] installing chromium (browser tests)"
    apt-get update -qq && apt-get install -y -qq chromium >/dev/null || \
      echo "[setup] note: could not install chromium; the browser tests will be skipped" >&2
  fi
  if command -v npm >/dev/null 2>&1 && [ ! -d .cache/gltf-validator/node_modules/gltf-validator ]; then
    # the Khronos glTF validator checks exported files in the tests (skipped with a reason if absent)
    timeout 300 npm install --silent --prefix .cache/gltf-validator gltf-validator >/dev/null 2>&1 || \
      echo "[setup] note: could not install gltf-validator from npm; its test will be skipped" >&2
  fi
  setup_blender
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
