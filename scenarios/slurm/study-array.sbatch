#!/bin/bash
# needleplan: a share of the grid points of a study, as a Slurm job-array task.
#
# Submit with submit-study.sh (which also queues the collecting job), or by hand:
#   sbatch --array=0-$((N-1)) --export=ALL,SCENARIO=/abs/s.toml,OUTDIR=/shared/st1,NSHARDS=$N,STUDY_ARGS="--vary needle.kappa_max=0.005:0.05:10" study-array.sbatch
# Task K runs the points whose number ≡ K (mod N) into $OUTDIR/<key>=<value>/, with
# --resume, so resubmitting a failed task (sbatch --array=K ...) continues it.
#
# Environment: SCENARIO, OUTDIR, STUDY_ARGS (required: the --vary options and any
# other study options), NSHARDS (default: the array's task count), NEEDLEPLAN.
#SBATCH --job-name=needleplan-study
#SBATCH --cpus-per-task=1
#SBATCH --output=needleplan-study-%A_%a.log
set -euo pipefail
: "${SCENARIO:?set SCENARIO to the scenario file}"
: "${OUTDIR:?set OUTDIR to the shared output folder}"
: "${STUDY_ARGS:?set STUDY_ARGS to the --vary options}"
: "${SLURM_ARRAY_TASK_ID:?run this as a job array (sbatch --array=0-N)}"
NSHARDS="${NSHARDS:-${SLURM_ARRAY_TASK_COUNT:?}}"
NEEDLEPLAN="${NEEDLEPLAN:-needleplan}"
K="$SLURM_ARRAY_TASK_ID"
mkdir -p "$OUTDIR"
# shellcheck disable=SC2086 # STUDY_ARGS is a list of options
exec "$NEEDLEPLAN" study --scenario "$SCENARIO" --shard "$K/$NSHARDS" --out "$OUTDIR" \
  --resume --threads "${SLURM_CPUS_PER_TASK:-1}" $STUDY_ARGS
