#!/usr/bin/env bash
# Runs the Slurm job-array recipe (scenarios/slurm/) on a real one-node Slurm on this
# machine and checks that the merged results equal a single-machine run, then that a
# failed shard is reported by the merge and can be resubmitted alone; then that a study
# split over an array (submit-study.sh) equals a study on one machine.
# Needs root (it installs packages and starts munged, slurmctld and slurmd); every
# daemon it starts is stopped again by PID on exit.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$(pwd)"
bin="$root/target/release/needleplan"
scenario="$root/scenarios/mni-stn-left-2mm.toml"
sweep_args="${SLURM_TEST_SWEEP_ARGS:---iterations 300}"
[ -x "$bin" ] || cargo build --release --locked --bin needleplan
if [ ! -f "$root/../shared/data/mni-dbs/dbs_labels_2mm.nii.gz" ]; then
  echo "slurm test: ../shared/data/mni-dbs is missing" >&2
  exit 1
fi

export DEBIAN_FRONTEND=noninteractive
need=""
for p in slurmctld slurmd slurm-client munge; do dpkg -s "$p" >/dev/null 2>&1 || need="$need $p"; done
if [ -n "$need" ]; then
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends $need
fi

work="$(mktemp -d /tmp/needleplan-slurm.XXXXXX)"
chmod 755 "$work"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  sleep 1
  for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

# munge: runs as the munge user, needs /run/munge.
mkdir -p /run/munge && chown munge:munge /run/munge
runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/needleplan-ci.pid --socket=/run/munge/munge.socket.2
for _ in $(seq 50); do [ -s /run/munge/needleplan-ci.pid ] && break; sleep 0.1; done
pids+=("$(cat /run/munge/needleplan-ci.pid)")

host="$(hostname -s)"
node="$(slurmd -C | head -n 1)"
mkdir -p "$work/spool/ctld" "$work/spool/d"
cat >"$work/slurm.conf" <<CONF
ClusterName=needleplan-ci
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
StateSaveLocation=$work/spool/ctld
SlurmdSpoolDir=$work/spool/d
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
$node State=UNKNOWN
PartitionName=ci Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$work/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
for _ in $(seq 100); do [ -s "$work/slurmctld.pid" ] && [ -s "$work/slurmd.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$work/slurmctld.pid")" "$(cat "$work/slurmd.pid")")
for _ in $(seq 100); do
  state="$(sinfo -h -o %T 2>/dev/null | head -n 1 || true)"
  [ "$state" = "idle" ] && break
  sleep 0.2
done
echo "slurm: node $host is ${state:-unknown}"
[ "$state" = "idle" ] || { cat "$work/slurmctld.log" "$work/slurmd.log" >&2; exit 1; }

wait_jobs() { # waits until none of the given job ids is queued or running
  for _ in $(seq 1800); do
    [ -z "$(squeue -h -j "$(IFS=,; echo "$*")" 2>/dev/null)" ] && return 0
    sleep 0.5
  done
  echo "slurm: jobs $* did not finish" >&2
  return 1
}
merged_ok() { # did the merge job exit 0? (no accounting database: read its log)
  grep -q "^merged " "$1"
}

export NEEDLEPLAN="$bin"
n=4

# 1. The recipe as a user submits it.
t0=$(date +%s.%N)
out1="$work/run1"
read -r _ _ prep _ _ array _ _ merge < <(scenarios/slurm/submit.sh "$scenario" "$out1" "$n" $sweep_args)
wait_jobs "${prep%,}" "${array%,}" "${merge%,}"
# Every shard read the one field the preparation job wrote (D17).
[ -s "$out1/prepare/cost_to_go.bin" ] || { echo "slurm: no prepared cost-to-go field" >&2; exit 1; }
for k in $(seq 0 $((n - 1))); do
  [ ! -e "$out1/shard-$k/cost_to_go.bin" ] || { echo "slurm: shard $k built its own field" >&2; exit 1; }
done
t1=$(date +%s.%N)
merged_ok "$out1/needleplan-merge-$merge.log" || { cat "$out1"/*.log >&2; exit 1; }

# Provenance: figures of another scenario refuse the merged folder, naming both.
if "$bin" figures -s "$root/scenarios/mni-fornix-2mm.toml" --from "$out1/merged" --out "$work/figs" 2>"$work/prov.err"; then
  echo "slurm: figures accepted a sweep of another scenario" >&2
  exit 1
fi
grep -q "mni-stn-left-2mm" "$work/prov.err" && grep -q "mni-fornix-2mm" "$work/prov.err"
echo "slurm: figures of another scenario said: $(grep -m1 '^error' "$work/prov.err")"

# 2. The same scenario and seed on one machine.
"$bin" sweep --scenario "$scenario" --out "$work/single" --no-figures $sweep_args >/dev/null
t2=$(date +%s.%N)
for f in results.csv results.json paths.json; do
  cmp "$out1/merged/$f" "$work/single/$f" || { echo "slurm: merged $f differs from a single run" >&2; exit 1; }
done
rows=$(($(wc -l <"$work/single/results.csv") - 1))
awk -v n="$n" -v a="$t0" -v b="$t1" -v c="$t2" -v r="$rows" 'BEGIN {
  printf "slurm: %d-shard array + merge %.1f s, single run %.1f s, %d entries, merged == single\n", n, b - a, c - b, r }'

# 3. A failed shard: task 2 gets a scenario path that does not exist.
out2="$work/run2"
mkdir -p "$out2"
export SCENARIO="$scenario" OUTDIR="$out2" NSHARDS="$n" SWEEP_ARGS="$sweep_args"
a2=$(sbatch --parsable --chdir="$out2" --array="0,1,3" --export=ALL scenarios/slurm/sweep-array.sbatch)
b2=$(sbatch --parsable --chdir="$out2" --array="2" --export=ALL,SCENARIO=/nonexistent/scenario.toml scenarios/slurm/sweep-array.sbatch)
m2=$(sbatch --parsable --chdir="$out2" --dependency="afterany:$a2:$b2" --export=ALL scenarios/slurm/merge.sbatch)
wait_jobs "$a2" "$b2" "$m2"
if merged_ok "$out2/needleplan-merge-$m2.log" || [ -e "$out2/merged/results.csv" ]; then
  echo "slurm: the merge should have failed with a missing shard" >&2
  exit 1
fi
echo "slurm: merge with a failed shard said: $(grep -m1 '^error' "$out2/needleplan-merge-$m2.log")"
grep -q "missing shards 2 of 4" "$out2/needleplan-merge-$m2.log"
# Resubmit only shard 2, then merge again.
r2=$(sbatch --parsable --chdir="$out2" --array="2" --export=ALL scenarios/slurm/sweep-array.sbatch)
m3=$(sbatch --parsable --chdir="$out2" --dependency="afterany:$r2" --export=ALL scenarios/slurm/merge.sbatch)
wait_jobs "$r2" "$m3"
merged_ok "$out2/needleplan-merge-$m3.log" || { cat "$out2"/*.log >&2; exit 1; }
cmp "$out2/merged/results.csv" "$work/single/results.csv"
echo "slurm: resubmitted shard 2 alone; merge complete and equal to the single run"

# 4. A study over a job array (issue 16): 2 tasks share 3 grid points, then the
# collect job writes study.csv; every point equals a single-machine study's, and so
# does study.csv but for its wall-time column.
study_args="--vary needle.kappa_max=0.01,0.025,0.04 $sweep_args"
out4="$work/study"
read -r _ _ a4 _ _ c4 < <(scenarios/slurm/submit-study.sh "$scenario" "$out4" 2 $study_args)
wait_jobs "$a4" "$c4"
grep -q "^collected " "$out4/needleplan-study-collect-$c4.log" || { cat "$out4"/*.log >&2; exit 1; }
"$bin" study --scenario "$scenario" --out "$work/study-single" $study_args >/dev/null 2>&1
for k in 0.01 0.025 0.04; do
  for f in results.csv results.json paths.json; do
    cmp "$out4/needle.kappa_max=$k/$f" "$work/study-single/needle.kappa_max=$k/$f"
  done
done
drop_wall() { awk -F, -v OFS=, '{ $(NF - 1) = ""; print }' "$1"; }
cmp <(drop_wall "$out4/study.csv") <(drop_wall "$work/study-single/study.csv")
echo "slurm: a 2-task study of 3 points + collect equals a single-machine study"
rm -rf "$work"
