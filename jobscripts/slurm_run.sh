#!/usr/bin/env bash
#SBATCH --job-name=banyan
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=16
#SBATCH --time=24:00:00
#SBATCH --output=banyan-%j.out
# SLURM job script: runs (or resumes) a scene on the job's ranks x threads: one MPI rank per
# task (srun), --threads from --cpus-per-task, each rank's threads pinned to its cores. It
# stops cleanly 15 minutes before the job's wall-time limit with a checkpoint and submits
# itself again to continue from it; the next part may use another number of ranks (a
# checkpoint resumes on any).
#   sbatch jobscripts/slurm_run.sh inputs/evrard.yml runs/evrard
#   sbatch --nodes=4 --ntasks-per-node=2 --cpus-per-task=32 jobscripts/slurm_run.sh inputs/sedov_3d.yml runs/sedov
set -euo pipefail
scene="${1:?usage: sbatch slurm_run.sh SCENE.yml OUTPUT_DIR}"
out="${2:?usage: sbatch slurm_run.sh SCENE.yml OUTPUT_DIR}"
here="${SLURM_SUBMIT_DIR:-$(cd "$(dirname "$0")/.." && pwd)}"
banyan="$here/build/bin/banyan"
threads="${SLURM_CPUS_PER_TASK:-$(nproc)}"
ranks="${SLURM_NTASKS:-1}"
export OMP_NUM_THREADS="$threads" OMP_PROC_BIND=close OMP_PLACES=cores

# Hours left for the run: the job's limit minus a safety margin for the final checkpoint.
limit_min=$(squeue -h -j "${SLURM_JOB_ID:-0}" -o %l 2>/dev/null | awk -F'[-:]' '{
  if (NF==4) print $1*1440+$2*60+$3; else if (NF==3) print $1*60+$2; else if (NF==2) print $1; else print 1440 }' || echo 1440)
hours=$(awk -v m="${limit_min:-1440}" 'BEGIN { h=(m-15)/60; if (h<0.1) h=0.1; print h }')

args=(run "$scene" --threads "$threads" --output "$out" -P "Restarts:max_run_hours:$hours")
if [ -f "$out/checkpoint/checkpoint.bin" ] || compgen -G "$out/checkpoint/checkpoint_0_of_*.bin" >/dev/null; then
  args+=(--restart "$out")
fi
if [ "$ranks" -gt 1 ]; then
  srun --cpus-per-task="$threads" --cpu-bind=cores "$banyan" "${args[@]}"
else
  "$banyan" "${args[@]}"
fi
# Stopped at the wall-time limit with a checkpoint (not finished): submit the next part.
if tail -n 3 "$out/run.log" 2>/dev/null | grep -q "Restarts:max_run_hours reached: checkpoint written"; then
  sbatch "$0" "$scene" "$out"
fi
