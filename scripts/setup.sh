#!/usr/bin/env bash
# Installs everything AILP Teach needs into ./.venv. Idempotent: a second run only checks.
#   scripts/setup.sh          runtime (the teaching service)
#   scripts/setup.sh grid     runtime + the reproduction grid (Ray, matplotlib)
#   scripts/setup.sh dev      runtime + grid + test/benchmark tools
set -euo pipefail
cd "$(dirname "$0")/.."
extra="${1:-}"
case "$extra" in
  ""|grid|dev) ;;
  *) echo "setup: unknown extra '$extra' (none, grid or dev)" >&2; exit 2 ;;
esac

# System libraries for MuJoCo off-screen rendering (EGL, falling back to OSMesa) and clip encoding;
# Node.js builds the browser UI; the browser tests drive Debian's Chromium.
apt_pkgs=(libegl1 libosmesa6 libgl1 ffmpeg)
command -v npm >/dev/null 2>&1 || apt_pkgs+=(nodejs npm)
[ "$extra" = "dev" ] && apt_pkgs+=(chromium chromium-driver)
missing=()
for p in "${apt_pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ "${#missing[@]}" -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  echo "setup: installing system packages: ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

PY="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PY" -m venv .venv
VPY=.venv/bin/python
# The CPU build of torch 2.13.0 lies on this machine's disk; a plain `torch` would fetch a multi-GB CUDA build.
# pip's own failure stops the set-up (its messages shown); only its location warnings are hidden.
pip_install() {
  local log
  log=$(mktemp)
  if ! "$VPY" -m pip install -q --disable-pip-version-check "$@" >"$log" 2>&1; then
    cat "$log" >&2
    rm -f "$log"
    echo "setup: pip install $* failed" >&2
    exit 1
  fi
  grep -v "^WARNING: Location" "$log" || true
  rm -f "$log"
}
"$VPY" -c "import torch" 2>/dev/null || pip_install "torch==2.13.0"

spec="."
[ -n "$extra" ] && spec=".[$extra]"
stamp=".venv/.installed-${extra:-runtime}"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  pip_install -e "$spec"
  "$VPY" -c "import backend, metaworld, torch" && touch "$stamp"
fi
[ -f "$stamp" ] || { echo "setup: installation failed" >&2; exit 1; }

# The browser UI: npm ci from the lock file, the API client generated from the service's OpenAPI
# schema, then a production build served by the API at /.
if [ ! -d frontend/node_modules ] || [ frontend/package-lock.json -nt frontend/node_modules/.package-lock.json ]; then
  (cd frontend && npm ci --no-audit --no-fund --loglevel=error)
fi
"$VPY" scripts/openapi.py frontend/openapi.json
# Quiet when it works; the type checker's or the bundler's messages when it does not.
(cd frontend && npm run --silent gen:api >/dev/null && { npm run --silent build >.build.log 2>&1 || { cat .build.log; exit 1; }; })
