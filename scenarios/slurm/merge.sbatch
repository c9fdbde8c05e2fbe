#!/bin/bash
# needleplan: merge the shards of a job-array sweep into the files one run writes.
# Queued by submit.sh with --dependency=afterany on the array, so it also runs when a
# shard failed, and then reports which shard numbers are missing and exits non-zero
# without writing merged results (with afterok it would wait forever instead).
# For the map search (the default) the merge also runs the neighbour exchange (D17)
# over every entry: it loads the volume and evaluates edges, so more CPUs shorten it.
# Environment: OUTDIR, NSHARDS (required), NEEDLEPLAN, MERGE_ARGS (e.g. "--no-figures").
#SBATCH --job-name=needleplan-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=needleplan-merge-%j.log
set -euo pipefail
: "${OUTDIR:?}" "${NSHARDS:?}"
NEEDLEPLAN="${NEEDLEPLAN:-needleplan}"
shards=()
for ((k = 0; k < NSHARDS; k++)); do shards+=("$OUTDIR/shard-$k"); done
# shellcheck disable=SC2086
exec "$NEEDLEPLAN" merge --out "$OUTDIR/merged" ${MERGE_ARGS:-} "${shards[@]}"
