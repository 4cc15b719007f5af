#!/usr/bin/env bash
# Ranks against threads on one machine: a scene run as 1 rank x T threads and as T ranks x 1
# thread (the same cores), wall time and each rank's split (run.log: tasks, proxy exchanges,
# migrations). Usage: jobscripts/bench_ranks.sh [THREADS] [SCENE.yml] [-P ...]
#   default: 2, inputs/sedov_3d.yml at 64^3 to t = 0.05 (the bench README's case)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
t="${1:-2}"
scene="${2:-$here/inputs/sedov_3d.yml}"
shift $(( $# > 2 ? 2 : $# )) || true
extra=("$@")
[ ${#extra[@]} -eq 0 ] && extra=(-P InitialConditions:n:64)
banyan="$here/build/bin/banyan"
out="$(mktemp -d)"
[ "$(id -u)" -eq 0 ] && export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
if grep -q avx512f /proc/cpuinfo; then echo 'cpu: AVX-512'; elif grep -q avx2 /proc/cpuinfo; then echo 'cpu: AVX2'; fi
run() {  # label, threads per rank, launcher...
  local label="$1" threads="$2"; shift 2
  local start end
  start=$(date +%s.%N)
  "$@" "$banyan" run "$scene" --threads "$threads" --quiet --output "$out/$label" -P Restarts:enable:false \
    "${extra[@]}" >/dev/null
  end=$(date +%s.%N)
  printf '%-12s %8.2f s  %s\n' "$label" "$(echo "$end - $start" | bc)" "$(grep -c '^step' "$out/$label/run.log") steps"
  grep '^rank ' "$out/$label/run.log" | sed 's/^/             /' || true
}
run "1x$t" "$t"
run "${t}x1" 1 mpirun -np "$t" --bind-to core
rm -rf "$out"
