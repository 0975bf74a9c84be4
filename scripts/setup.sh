#!/usr/bin/env bash
# Installs the Debian 12 packages Ossify needs to build, test and run. Idempotent: when everything
# is present it prints nothing and touches nothing. Uses sudo when not root.
set -euo pipefail

packages=(
  # toolchain
  g++ cmake make xz-utils git
  # libraries
  libeigen3-dev libglm-dev libmeshoptimizer-dev libtinygltf-dev nlohmann-json3-dev libstb-dev libzstd-dev libassimp-dev
  # tests and benchmarks; clang + libclang-rt-14-dev for the libFuzzer target; FBX and Collada fixtures
  libgtest-dev libgmock-dev libbenchmark-dev clang libclang-rt-14-dev assimp-testmodels
  # OpenGL / EGL: headers, the GL vendor-neutral dispatch, and Mesa (llvmpipe) as the driver here
  libegl-dev libopengl-dev libgl-dev libegl-mesa0 libgl1-mesa-dri
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

echo "ossify setup: installing ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "ossify setup: need root or sudo to install ${missing[*]}" >&2; exit 1; }
  SUDO="sudo"
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
