#!/usr/bin/env bash
# Sets up and builds Banyan (jobscripts/setup.sh), then runs the whole Boost.Test suite; then
# builds the GPU offload variant with its bundle (jobscripts/gpu_bundle.sh, build-offload/,
# gpu_bundle/) and runs, from the bundle, `banyan --version` and the offload tests on whatever
# the OpenMP runtime sees (the host, where there is no GPU), so that neither rots.
# Usage: jobscripts/test.sh [ctest options, e.g. -L hydro]
#   BANYAN_OFFLOAD_CHECK=0: skip the offload variant (it installs gcc-12-offload-nvptx and
#   builds the code a second time, ~5 minutes on 2 cores).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$here/jobscripts/setup.sh"
cd "$here/build"
ctest --output-on-failure -j "$(nproc)" "$@"
if [ "${BANYAN_OFFLOAD_CHECK:-1}" != 0 ] && [ $# -eq 0 ]; then
  echo "test: the offload variant (BANYAN_OFFLOAD=nvptx) and its bundle"
  "$here/jobscripts/gpu_bundle.sh"
  version="$("$here/gpu_bundle/run" banyan --version)"
  echo "$version"
  grep -q "offload: build targets nvptx-none" <<< "$version"
  "$here/gpu_bundle/run" test_offload --report_level=short
  "$here/gpu_bundle/run" test_offload_end_to_end --report_level=short
fi
