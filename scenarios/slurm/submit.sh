#!/bin/bash
# Submits an N-shard needleplan sweep as a preparation job (the map search's cost-to-go
# field, once), a Slurm job array that depends on it, and a dependent merge job.
#   scenarios/slurm/submit.sh SCENARIO.toml OUTDIR N [extra sweep options...]
# Prints the three job ids. Results land in OUTDIR/merged. Name OUTDIR after the scenario
# (like the local default output/<scenario name>/); `needleplan figures -s SCENARIO.toml
# --from OUTDIR/merged` then draws every figure, and refuses a folder of another scenario.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 SCENARIO.toml OUTDIR N [sweep options...]" >&2
  exit 2
fi
here="$(cd "$(dirname "$0")" && pwd)"
scenario="$(realpath "$1")"; outdir="$(realpath -m "$2")"; n="$3"; shift 3
mkdir -p "$outdir"
export SCENARIO="$scenario" OUTDIR="$outdir" NSHARDS="$n" SWEEP_ARGS="$*"
export NEEDLEPLAN="${NEEDLEPLAN:-$(command -v needleplan || true)}"
: "${NEEDLEPLAN:?put needleplan on PATH or set NEEDLEPLAN}"
prep=$(sbatch --parsable --chdir="$outdir" --export=ALL "$here/prepare.sbatch")
export COST_TO_GO="$outdir/prepare/cost_to_go.bin"
array=$(sbatch --parsable --chdir="$outdir" --dependency="afterok:$prep" --array="0-$((n - 1))" --export=ALL "$here/sweep-array.sbatch")
merge=$(sbatch --parsable --chdir="$outdir" --dependency="afterany:$array" --export=ALL "$here/merge.sbatch")
echo "prepare job $prep, array job $array, merge job $merge"
