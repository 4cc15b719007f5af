#!/bin/sh
# Run on the GPU machine from the bundle (jobscripts/gpu_bundle.sh): the device the OpenMP
# runtime sees, the offload kernels against the scalar reference on it (tests/offload), then
# Sedov 64^3 (to t = 0.02) and Evrard 10^5 (to t = 0.1) on the node's CPU cores
# (Offload:mode: off) and with the offload loops on the device (on), printing each run's wall
# time and the largest differences of the final snapshots. Under 5 minutes on an H100 node.
#   gpu_bundle/gpu_check.sh [THREADS]     (default: every core)
here="$(cd "$(dirname "$0")" && pwd)"
threads="${1:-$(nproc)}"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>/dev/null || echo "gpu_check: no nvidia-smi"
"$here/run" banyan --version
echo "gpu_check: kernel tests (offload/ against the scalar reference)"
time "$here/run" test_offload --log_level=message --report_level=short
out="${TMPDIR:-/tmp}/gpu_check.$$"
mkdir -p "$out"
run_case() {  # NAME SCENE MODE ARGS...
  name="$1" scene="$2" mode="$3"
  shift 3
  start=$(date +%s%N)
  "$here/run" banyan run "$here/inputs/$scene" --threads "$threads" --output "$out/$name.$mode" \
    -P Offload:mode:"$mode" -P Scheduler:precision:double -P Scheduler:sph_precision:double \
    -P Restarts:enable:false "$@" > "$out/$name.$mode.out" 2>&1
  rc=$?
  end=$(date +%s%N)
  echo "gpu_check: $name, Offload:mode $mode, $threads threads: exit $rc, $(( (end - start) / 1000000 )) ms wall"
  grep -E "^  offload:|^offload:|^done:" "$out/$name.$mode/run.log" 2>/dev/null
}
for m in off on; do
  run_case sedov64 sedov_3d.yml "$m" -P InitialConditions:n:64 -P TimeIntegration:time_end:0.02
done
for m in off on; do
  run_case evrard1e5 evrard.yml "$m" -P InitialConditions:n:100000 -P TimeIntegration:time_end:0.1
done
# The differences: h5diff is not in the bundle; the runs' statistics rows side by side.
for name in sedov64 evrard1e5; do
  echo "gpu_check: $name statistics, last row, off then on"
  tail -1 "$out/$name.off/statistics.csv" 2>/dev/null
  tail -1 "$out/$name.on/statistics.csv" 2>/dev/null
done
