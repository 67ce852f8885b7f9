#!/usr/bin/env bash
# Installs every package sgbounce needs from Debian 12 and configures + builds the project.
# Idempotent: packages already present are not reinstalled; an existing build folder is reused.
# Usage: tools/scripts/setup.sh [build-dir]   (default: build; BUILD_TYPE=Debug|Release, default Release)
set -euo pipefail
cd "$(dirname "$0")/../.."
build_dir="${1:-build}"
build_type="${BUILD_TYPE:-Release}"

packages=(
  build-essential cmake ninja-build pkg-config
  libvulkan-dev mesa-vulkan-drivers vulkan-validationlayers vulkan-tools
  glslang-tools spirv-tools
  libembree-dev libglm-dev libtinygltf-dev nlohmann-json3-dev libstb-dev
  libopenimageio-dev openimageio-tools
  libcli11-dev libfmt-dev libgtest-dev googletest
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${#missing[@]} missing Debian packages: ${missing[*]}"
  sudo_cmd=""
  if [ "$(id -u)" != 0 ]; then sudo_cmd="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $sudo_cmd apt-get update -qq
  $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: all ${#packages[@]} Debian packages already installed"
fi

echo "setup: configuring $build_dir ($build_type)"
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE="$build_type" >/dev/null
echo "setup: building (executables go to $build_dir/bin/)"
cmake --build "$build_dir" --parallel "$(nproc)"
