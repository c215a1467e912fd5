#!/usr/bin/env bash
# Install whatever Snell needs that is missing on this Debian 12 machine, and
# nothing when everything is there: the Debian packages, the Python venv and
# the viewer's npm packages. `make run`, `make test` and `make bench` call it.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(
  g++ cmake ninja-build pkg-config
  libembree-dev libtbb-dev libopenimageio-dev openimageio-tools
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc
  libgtest-dev nlohmann-json3-dev libassimp-dev libcli11-dev libnanoflann-dev libssl-dev libhwy-dev
  pybind11-dev python3-dev clang-14 libfuzzer-14-dev libclang-rt-14-dev
  redis-server chromium python3-venv iproute2
)

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

install_debian_packages() {
  local missing=() p
  command -v node >/dev/null || APT_PACKAGES+=(nodejs npm)
  for p in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return
  echo "setup: installing Debian packages: ${missing[*]}"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
}

# Reinstall only when the pinned requirements or the service package change.
install_python_venv() {
  local stamp=.venv/.snell-stamp want
  want=$(cat deploy/requirements.txt service/coordinator/pyproject.toml | sha256sum | cut -d' ' -f1)
  [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && return
  echo "setup: preparing the Python venv in .venv"
  [ -x .venv/bin/python ] || python3 -m venv .venv
  .venv/bin/pip install -q --upgrade pip
  .venv/bin/pip install -q -r deploy/requirements.txt
  .venv/bin/pip install -q --no-deps -e service/coordinator
  echo "$want" > "$stamp"
}

install_web_packages() {
  [ -f web/package-lock.json ] || return 0
  local stamp=web/node_modules/.snell-stamp want
  want=$(sha256sum web/package-lock.json | cut -d' ' -f1)
  [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && return
  echo "setup: installing the viewer's npm packages"
  (cd web && npm ci --no-audit --no-fund --loglevel=error)
  echo "$want" > "$stamp"
}

install_debian_packages
install_python_venv
install_web_packages
