#!/usr/bin/env bash
# Sets up and builds Banyan (jobscripts/setup.sh), then runs a scene.
# Usage: jobscripts/run.sh [--ranks N] [SCENE.yml] [banyan run options...]
#   default scene: inputs/evrard.yml, output in runs/<scene name>/
#   --ranks N: N MPI ranks under mpirun on this machine (each with --threads from the options,
#              default 1); as root it sets what Open MPI needs to run, and oversubscribes when N
#              exceeds the cores. On a cluster use jobscripts/slurm_run.sh.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ranks=1
if [ "${1:-}" = "--ranks" ]; then
  ranks="${2:?--ranks needs a number}"
  shift 2
  case "$ranks" in '' | *[!0-9]* | 0) echo "run.sh: --ranks must be a positive integer, not '$ranks'" >&2; exit 2 ;; esac
fi
"$here/jobscripts/setup.sh" banyan banyan_python   # the program and the Python module its plotting scripts import (tests and benchmarks are test.sh's)
scene="${1:-$here/inputs/evrard.yml}"
[ $# -gt 0 ] && shift
name="$(basename "$scene" .yml)"
banyan="$here/build/bin/banyan"
if [ "$ranks" -eq 1 ]; then
  exec "$banyan" run "$scene" --output "$here/runs/$name" "$@"
fi
launcher=(mpirun -np "$ranks")
if [ "$(id -u)" -eq 0 ]; then
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi
[ "$ranks" -gt "$(nproc)" ] && launcher+=(--oversubscribe)
threads=()
case " $* " in *" --threads "*) ;; *) threads=(--threads 1) ;; esac
exec "${launcher[@]}" "$banyan" run "$scene" --output "$here/runs/$name" "${threads[@]}" "$@"
