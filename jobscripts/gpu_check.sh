#!/bin/sh
# Run on the GPU machine from the bundle (jobscripts/gpu_bundle.sh): the device the OpenMP
# runtime sees, the offload kernels against the scalar reference on it (tests/offload), then
# Sedov 64^3 (to t = 0.02) and Evrard 10^5 (to t = 0.1) on the node's CPU cores
# (Offload:mode: off) and with the offload loops on the device (on), printing each run's wall
# time and the largest differences of the final snapshots; then the CPU back ends' thread
# scaling on the same node: Sedov 64^3 to t = 0.02 on 1, 2, 4, ... threads up to THREADS
# (Offload:mode: off, the scene's own precision), the wall time and the steps' own time of each
# and the efficiency against one thread. Under 5 minutes on an H100 node.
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
# Thread scaling of the CPU back ends: the steps' own time (run.log's s/step, summed) is what
# start-up and the outputs do not blur.
steps_time() { awk '/^step/ { for (i = 2; i <= NF; i++) if ($i == "s/step") s += $(i - 1) } END { printf "%.3f", s }' "$1"; }
t=1
t1=""
while :; do
  start=$(date +%s%N)
  "$here/run" banyan run "$here/inputs/sedov_3d.yml" --threads "$t" --output "$out/scaling.$t" \
    -P Offload:mode:off -P Restarts:enable:false -P InitialConditions:n:64 -P TimeIntegration:time_end:0.02 \
    > "$out/scaling.$t.out" 2>&1
  rc=$?
  end=$(date +%s%N)
  st=$(steps_time "$out/scaling.$t/run.log")
  [ -z "$t1" ] && t1="$st"
  eff=$(awk -v a="$t1" -v b="$st" -v n="$t" 'BEGIN { if (b > 0) printf "%.3f", a / (n * b); else print "nan" }')
  echo "gpu_check: scaling sedov64, $t threads: exit $rc, $(( (end - start) / 1000000 )) ms wall, steps $st s, efficiency $eff"
  [ "$t" -ge "$threads" ] && break
  t=$(( t * 2 > threads ? threads : t * 2 ))
done
