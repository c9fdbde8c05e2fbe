#!/bin/bash
# needleplan: one shard of an exhaustive entry-point search, as a Slurm job-array task.
#
# Submit with submit.sh (which also queues the merge), or by hand:
#   sbatch --array=0-$((N-1)) --export=ALL,SCENARIO=/abs/scenario.toml,OUTDIR=/shared/run1,NSHARDS=$N sweep-array.sbatch
# Each task K plans the entries whose id ≡ K (mod N) into $OUTDIR/shard-K. Tasks run
# with --resume, so resubmitting a failed task (sbatch --array=K ...) continues it.
#
# Environment: SCENARIO (required), OUTDIR (required, on a file system all nodes see),
# NSHARDS (default: the array's task count), NEEDLEPLAN (path of the binary, default
# `needleplan` on PATH), SWEEP_ARGS (extra sweep options, e.g. "--iterations 500"),
# COST_TO_GO (the map search's field written by prepare.sbatch; submit.sh sets it, and
# without it each shard builds its own).
#SBATCH --job-name=needleplan-sweep
#SBATCH --cpus-per-task=1
#SBATCH --output=needleplan-sweep-%A_%a.log
set -euo pipefail
: "${SCENARIO:?set SCENARIO to the scenario file}"
: "${OUTDIR:?set OUTDIR to the shared output folder}"
: "${SLURM_ARRAY_TASK_ID:?run this as a job array (sbatch --array=0-N)}"
NSHARDS="${NSHARDS:-${SLURM_ARRAY_TASK_COUNT:?}}"
NEEDLEPLAN="${NEEDLEPLAN:-needleplan}"
K="$SLURM_ARRAY_TASK_ID"
mkdir -p "$OUTDIR"
# shellcheck disable=SC2086 # SWEEP_ARGS is a list of options
exec "$NEEDLEPLAN" sweep --scenario "$SCENARIO" --shard "$K/$NSHARDS" \
  --out "$OUTDIR/shard-$K" --resume --no-figures \
  --threads "${SLURM_CPUS_PER_TASK:-1}" ${COST_TO_GO:+--cost-to-go "$COST_TO_GO"} ${SWEEP_ARGS:-}
