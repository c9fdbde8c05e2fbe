#!/bin/bash
# needleplan: the preparation job of a job-array sweep (queued by submit.sh before the
# array): the distance maps and the map search's cost-to-go field (D17) of the
# scenario's target, written once to $OUTDIR/prepare/ so that every shard reads the
# field (sweep --cost-to-go) instead of building its own.
# Environment: SCENARIO, OUTDIR (required), NEEDLEPLAN.
#SBATCH --job-name=needleplan-prepare
#SBATCH --cpus-per-task=1
#SBATCH --output=needleplan-prepare-%j.log
set -euo pipefail
: "${SCENARIO:?}" "${OUTDIR:?}"
NEEDLEPLAN="${NEEDLEPLAN:-needleplan}"
mkdir -p "$OUTDIR"
exec "$NEEDLEPLAN" fields --scenario "$SCENARIO" --out "$OUTDIR/prepare"
