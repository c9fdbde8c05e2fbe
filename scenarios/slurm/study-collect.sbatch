#!/bin/bash
# needleplan: collect a job-array study into study.csv and study.png.
# Queued by submit-study.sh with --dependency=afterany on the array, so it also runs
# when a task failed; it then names the unfinished points and exits non-zero.
# Environment: SCENARIO, OUTDIR, STUDY_ARGS (as for study-array.sbatch), NEEDLEPLAN.
#SBATCH --job-name=needleplan-study-collect
#SBATCH --cpus-per-task=1
#SBATCH --output=needleplan-study-collect-%j.log
set -euo pipefail
: "${SCENARIO:?}" "${OUTDIR:?}" "${STUDY_ARGS:?}"
NEEDLEPLAN="${NEEDLEPLAN:-needleplan}"
# shellcheck disable=SC2086
"$NEEDLEPLAN" study --scenario "$SCENARIO" --out "$OUTDIR" --collect $STUDY_ARGS
echo "collected $OUTDIR/study.csv"
