#!/bin/bash
# Submits a needleplan study as a Slurm job array over its grid points plus a
# dependent job that writes study.csv and study.png.
#   scenarios/slurm/submit-study.sh SCENARIO.toml OUTDIR N --vary KEY=VALUES [...]
# Prints the two job ids. Each point's sweep lands in OUTDIR/<key>=<value>/.
set -euo pipefail
if [ $# -lt 4 ]; then
  echo "usage: $0 SCENARIO.toml OUTDIR N --vary KEY=VALUES [study options...]" >&2
  exit 2
fi
here="$(cd "$(dirname "$0")" && pwd)"
scenario="$(realpath "$1")"; outdir="$(realpath -m "$2")"; n="$3"; shift 3
mkdir -p "$outdir"
export SCENARIO="$scenario" OUTDIR="$outdir" NSHARDS="$n" STUDY_ARGS="$*"
export NEEDLEPLAN="${NEEDLEPLAN:-$(command -v needleplan || true)}"
: "${NEEDLEPLAN:?put needleplan on PATH or set NEEDLEPLAN}"
array=$(sbatch --parsable --chdir="$outdir" --array="0-$((n - 1))" --export=ALL "$here/study-array.sbatch")
collect=$(sbatch --parsable --chdir="$outdir" --dependency="afterany:$array" --export=ALL "$here/study-collect.sbatch")
echo "array job $array, collect job $collect"
