#!/usr/bin/env bash
# Sets up and builds Banyan (jobscripts/setup.sh), then runs a scene.
# Usage: jobscripts/run.sh [SCENE.yml] [banyan run options...]
#   default scene: inputs/evrard.yml, output in runs/<scene name>/
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$here/jobscripts/setup.sh" banyan   # the program alone: tests and benchmarks are test.sh's
scene="${1:-$here/inputs/evrard.yml}"
[ $# -gt 0 ] && shift
name="$(basename "$scene" .yml)"
exec "$here/build/bin/banyan" run "$scene" --output "$here/runs/$name" "$@"
