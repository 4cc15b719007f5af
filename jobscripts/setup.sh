#!/usr/bin/env bash
# Installs the Debian packages Banyan needs (when missing), then configures and builds a
# Release build in build/. Idempotent: a second call only rebuilds what changed.
# Usage: jobscripts/setup.sh [TARGET...]   (called by run.sh and test.sh)
#   TARGETs: the CMake targets to build (run.sh: banyan and banyan_python); none: everything.
#   BANYAN_OFFLOAD=nvptx: the OpenMP target loops of offload/ for NVIDIA GPUs too (installs
#   gcc-12-offload-nvptx and libgomp's nvptx plugin; configures -DBANYAN_OFFLOAD=nvptx).
#   BANYAN_BUILD_DIR: the build folder (default build/).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

packages=(
  g++ cmake make pkg-config git
  libopenmpi-dev openmpi-bin          # MPI
  libhdf5-openmpi-dev hdf5-tools      # parallel HDF5 (+ h5dump for inspection)
  libmetis-dev                        # graph partitioning of the top-level cells
  libhwy-dev                          # Google Highway SIMD kernels
  libfftw3-dev                        # the particle mesh of periodic self-gravity (TreePM)
  libboost-test-dev                   # test suite
  libyaml-cpp-dev                     # scene files
  libbenchmark-dev                    # benchmarks in tests/bench
  python3-h5py python3-numpy python3-matplotlib python3-yt   # plots, yt/h5py tests
  pybind11-dev python3-dev python3-pytest                    # the Python module and its tests
)
offload="${BANYAN_OFFLOAD:-off}"
if [ "$offload" = nvptx ]; then
  packages+=(gcc-12-offload-nvptx libgomp-plugin-nvptx1)    # GCC's nvptx offload compiler, libgomp's CUDA plugin
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

build="${BANYAN_BUILD_DIR:-$here/build}"
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Release -DBANYAN_OFFLOAD="$offload"
fi
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build "$build" -j "$(nproc)" "${targets[@]}"
