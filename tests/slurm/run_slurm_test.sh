#!/usr/bin/env bash
# Prove profiles/slurm on a real SLURM: start a throw-away single-node SLURM on localhost,
# run `snakemake all` through snakemake-executor-plugin-slurm, run the same workflow locally,
# and require byte-identical results. Called by `make test-slurm`; not part of `make test`.
#
# What it does (and undoes):
#   1. installs Debian's slurm-wlm + munge if missing (apt-get update once, install -y);
#   2. creates a munge key if missing; starts munged unless one already answers;
#   3. writes /etc/slurm/slurm.conf (the DEFAULT path: the plugin's job step drops SLURM_*
#      variables, so SLURM_CONF would be lost inside jobs), starts slurmctld and slurmd;
#   4. makes a small dataset (virtual lab `quick` preset, else tests/io_helpers.make_good_dataset);
#   5. snakemake --profile profiles/slurm all   (status via squeue: there is no accounting DB);
#   6. snakemake --profile profiles/local all   into another results dir;
#   7. compares every output file byte for byte (logs/ excluded: free text);
#   8. on exit (success or failure) stops only the daemons it started, by pid, removes the
#      slurm.conf it wrote and its state directory (kept on failure for inspection).
# Refuses to run if a slurmctld/slurmd is already running or /etc/slurm/slurm.conf exists
# and was not written by this script. Needs root. Packages stay installed.
# Env: THREEP_SLURM_KEEP=1 keeps the work dir; THREEP_SLURM_JOBS (default 4) caps SLURM jobs;
#      THREEP_SLURM_DATA=auto|quick|good picks the dataset (auto: quick, else make_good_dataset).
set -Eeuo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$REPO"
PY="$REPO/.venv/bin/python"
SMK="$REPO/.venv/bin/snakemake"
CONF=/etc/slurm/slurm.conf
MARKER="# written by threep-analysis tests/slurm/run_slurm_test.sh"
NODE="$(hostname -s)"
PARTITION=threeptest

WORK=""
STARTED=()            # "name:pid" of daemons this script started, in start order
WROTE_CONF=0
MADE_MUNGE_RUNDIR=0
MADE_POLICY=0

CHILD=""              # pid of the snakemake run in progress (ours; stopped on abort)

say() { echo "[test-slurm] $*"; }
die() { echo "[test-slurm] FAIL: $*" >&2; exit 1; }

# stop_pid NAME PID SECONDS: SIGTERM one child of ours, SIGKILL it if still alive after SECONDS.
stop_pid() {
    local name=$1 pid=$2 n
    kill -0 "$pid" 2>/dev/null || return 0
    kill -TERM "$pid" 2>/dev/null || true
    for ((n = 0; n < $3 * 10; n++)); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then
        say "$name (pid $pid) still running $3 s after SIGTERM; sending SIGKILL"
        kill -KILL "$pid" 2>/dev/null || true
    fi
    wait "$pid" 2>/dev/null || true
    say "stopped $name (pid $pid)"
}

stop_daemons() {
    local i entry
    for ((i = ${#STARTED[@]} - 1; i >= 0; i--)); do
        entry="${STARTED[$i]}"
        stop_pid "${entry%%:*}" "${entry##*:}" 10
    done
    STARTED=()
}

# Run a command in the background and wait for it, so INT/TERM traps fire at once
# instead of after the command ends. Output goes to the file given first.
run_logged() {
    local logfile=$1; shift
    "$@" > "$logfile" 2>&1 &
    CHILD=$!
    local rc=0
    wait "$CHILD" || rc=$?
    CHILD=""
    return "$rc"
}

cleanup() {
    local rc=$?
    trap - EXIT INT TERM
    set +e
    # Aborted mid-run: cancel this cluster's jobs (all ours: the partition exists only here),
    # then stop snakemake (SIGTERM makes it wait for running jobs; they are cancelled).
    if ((${#STARTED[@]})) && command -v scancel >/dev/null; then
        scancel --partition "$PARTITION" >/dev/null 2>&1
    fi
    [[ -n $CHILD ]] && stop_pid snakemake "$CHILD" 30
    stop_daemons
    if ((WROTE_CONF)) && [[ -f $CONF ]] && head -n1 "$CONF" | grep -qxF "$MARKER"; then
        rm -f "$CONF" && say "removed $CONF"
    fi
    ((MADE_MUNGE_RUNDIR)) && rmdir /run/munge 2>/dev/null
    ((MADE_POLICY)) && rm -f /usr/sbin/policy-rc.d
    if [[ -n $WORK && -d $WORK ]]; then
        if ((rc != 0)); then
            for f in "$WORK"/slurmctld.log "$WORK"/slurmd.log "$WORK"/munge/munged.out; do
                [[ -f $f ]] && { echo "--- last lines of $f"; tail -n 15 "$f"; }
            done
            say "FAILED (exit $rc); work dir kept for inspection: $WORK"
        elif [[ ${THREEP_SLURM_KEEP:-0} == 1 ]]; then
            say "work dir kept: $WORK"
        else
            rm -rf "$WORK"
        fi
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# ---------------------------------------------------------------- preconditions
[[ $(id -u) == 0 ]] || die "must run as root (installs packages, writes $CONF, starts daemons)"
[[ -x $SMK && -x $PY ]] || die "no .venv with snakemake; run 'make setup' first"
"$PY" -c "import snakemake_executor_plugin_slurm" 2>/dev/null \
    || die "snakemake-executor-plugin-slurm is not installed in .venv"

# ---------------------------------------------------------------- 1. packages
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
    || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
    say "installing slurm-wlm and munge (apt-get)"
    if [[ ! -e /usr/sbin/policy-rc.d ]]; then
        # keep the packages' maintainer scripts from starting services we would not own
        printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d
        chmod 755 /usr/sbin/policy-rc.d
        MADE_POLICY=1
    fi
    apt-get update -q || die "apt-get update failed"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurm-wlm munge \
        || die "apt-get install slurm-wlm munge failed"
    ((MADE_POLICY)) && { rm -f /usr/sbin/policy-rc.d; MADE_POLICY=0; }
fi
say "$(slurmctld -V 2>&1 | head -n1), $(munged -V 2>&1 | head -n1)"

# ---------------------------------------------------------------- 2. refuse to touch a real SLURM
pgrep -x slurmctld >/dev/null && die "a slurmctld is already running here; not touching it"
pgrep -x slurmd >/dev/null && die "a slurmd is already running here; not touching it"
if [[ -e $CONF ]] && ! head -n1 "$CONF" | grep -qxF "$MARKER"; then
    die "$CONF exists and was not written by this script; not overwriting it"
fi

WORK="$(mktemp -d /tmp/threep-slurm.XXXXXX)"
chmod 755 "$WORK"
say "work dir $WORK"

# ---------------------------------------------------------------- 3. munge
if [[ ! -s /etc/munge/munge.key ]]; then
    say "creating /etc/munge/munge.key"
    install -d -o munge -g munge -m 700 /etc/munge
    if command -v mungekey >/dev/null; then
        mungekey --create --keyfile=/etc/munge/munge.key
    else
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
    fi
    chown munge:munge /etc/munge/munge.key
    chmod 400 /etc/munge/munge.key
fi
if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    say "munged already running; using it (will not stop it)"
else
    if [[ ! -d /run/munge ]]; then
        install -d -o munge -g munge -m 755 /run/munge
        MADE_MUNGE_RUNDIR=1
    fi
    install -d -o munge -g munge -m 700 "$WORK/munge"
    MUNGED_ARGS=(--foreground --log-file="$WORK/munge/munged.log"
        --pid-file="$WORK/munge/munged.pid" --seed-file="$WORK/munge/munged.seed")
    if command -v setpriv >/dev/null; then
        # as the munge user, like the packaged service; setpriv execs, so $! is munged
        setpriv --reuid=munge --regid=munge --clear-groups -- munged "${MUNGED_ARGS[@]}" \
            > "$WORK/munge/munged.out" 2>&1 &
    else
        munged --force "${MUNGED_ARGS[@]}" > "$WORK/munge/munged.out" 2>&1 &
    fi
    STARTED+=("munged:$!")
    for ((n = 0; n < 50; n++)); do
        munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break
        kill -0 "$!" 2>/dev/null || die "munged exited; see $WORK/munge/munged.out"
        sleep 0.2
    done
    munge -n | unmunge >/dev/null || die "munge credential round trip fails"
    say "started munged (pid ${STARTED[-1]##*:})"
fi

# ---------------------------------------------------------------- 4. slurm.conf at the default path
MEM_MB=$(awk '/^MemTotal:/ {print int($2 / 1024)}' /proc/meminfo)
REAL_MB=$((MEM_MB * 9 / 10))   # below the detected total, else slurmd drains the node
CPUS=2
# The largest request in profiles/slurm is 8000 MB x attempt 2. On a smaller machine
# declare that much anyway: config_overrides makes slurmd trust slurm.conf over the
# hardware, and nothing enforces memory here (no cgroups); the jobs themselves are small.
NEED_MB=16000
OVERRIDES=""
if ((REAL_MB < NEED_MB || $(nproc) < CPUS)); then
    say "machine has ${MEM_MB} MB / $(nproc) CPUs; declaring ${NEED_MB} MB / $CPUS CPUs"
    REAL_MB=$((REAL_MB < NEED_MB ? NEED_MB : REAL_MB))
    OVERRIDES="SlurmdParameters=config_overrides"
fi
mkdir -p "$WORK/ctld" "$WORK/spool"
install -d -m 755 /etc/slurm
WROTE_CONF=1
cat > "$CONF" <<EOF
$MARKER
# Throw-away single-node SLURM for the profiles/slurm test. Removed when the test ends.
ClusterName=threeptest
SlurmctldHost=$NODE(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=6817
SlurmdPort=6818
AuthType=auth/munge
StateSaveLocation=$WORK/ctld
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/slurmctld.log
SlurmdLogFile=$WORK/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
# no cgroups here: plain process tracking, no task binding, no accounting gather
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
# no accounting database: sacct cannot see jobs, the executor must poll squeue,
# which keeps finished jobs for MinJobAge seconds (the plugin wants >= 120)
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MinJobAge=300
MpiDefault=none
SwitchType=switch/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
SlurmdTimeout=60
$OVERRIDES
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$REAL_MB State=UNKNOWN
PartitionName=$PARTITION Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
say "wrote $CONF (node $NODE, CPUs=$CPUS, RealMemory=$REAL_MB MB)"

# ---------------------------------------------------------------- 5. daemons
slurmctld -D -i > "$WORK/slurmctld.out" 2>&1 &
STARTED+=("slurmctld:$!")
for ((n = 0; n < 100; n++)); do
    scontrol ping 2>/dev/null | grep -q UP && break
    kill -0 "${STARTED[-1]##*:}" 2>/dev/null || die "slurmctld exited; see $WORK/slurmctld.log"
    sleep 0.2
done
scontrol ping | grep -q UP || die "slurmctld does not answer 'scontrol ping'"
say "started slurmctld (pid ${STARTED[-1]##*:})"
slurmd -D > "$WORK/slurmd.out" 2>&1 &
STARTED+=("slurmd:$!")
say "started slurmd (pid ${STARTED[-1]##*:})"
state=""
for ((n = 0; n < 120; n++)); do
    state="$(sinfo -h -n "$NODE" -o %t 2>/dev/null | head -n1)"
    [[ $state == idle ]] && break
    kill -0 "${STARTED[-1]##*:}" 2>/dev/null || die "slurmd exited; see $WORK/slurmd.log"
    sleep 0.5
done
[[ $state == idle ]] || die "node $NODE not idle after 60 s (state '$state'): $(sinfo -R -h)"
say "sinfo: $(sinfo -h -o '%P %a %D %t %N')"

# ---------------------------------------------------------------- 6. dataset
RAW="$WORK/raw"
DATASET=""
DATA_MODE="${THREEP_SLURM_DATA:-auto}"   # auto | quick | good
[[ $DATA_MODE =~ ^(auto|quick|good)$ ]] || die "THREEP_SLURM_DATA must be auto, quick or good"
if [[ $DATA_MODE != good && -f src/threep_analysis/lab/generate.py ]] \
    && .venv/bin/threep lab generate --help 2>/dev/null | grep -q -- quick; then
    if .venv/bin/threep lab generate --out "$RAW/quick" --truth "$WORK/truth_quick.json" \
        --seed 0 --preset quick > "$WORK/generate.log" 2>&1; then
        DATASET=quick
    else
        say "virtual lab 'quick' preset failed (see $WORK/generate.log); using make_good_dataset"
        rm -rf "${RAW:?}/quick"
    fi
fi
[[ -z $DATASET && $DATA_MODE == quick ]] && die "the virtual lab 'quick' preset is unavailable"
if [[ -z $DATASET ]]; then
    DATASET=slurmtest
    (cd tests && "$PY" -c "import sys; from io_helpers import make_good_dataset; \
make_good_dataset(sys.argv[1])" "$RAW/$DATASET") || die "make_good_dataset failed"
fi
say "dataset '$DATASET' in $RAW/$DATASET ($(du -sh "$RAW/$DATASET" | cut -f1))"

# ---------------------------------------------------------------- 7. workflow through SLURM
CONFIG=(dataset="$DATASET" raw_dir="$RAW")
export THREEP_SLURM_PARTITION="$PARTITION"
unset THREEP_SLURM_ACCOUNT
say "running 'snakemake --profile profiles/slurm all' through SLURM"
t0=$(date +%s.%N)
if ! run_logged "$WORK/snakemake_slurm.log" \
    "$SMK" --profile profiles/slurm --jobs "${THREEP_SLURM_JOBS:-4}" --max-threads "$CPUS" \
    --slurm-status-command squeue --slurm-no-account \
    --slurm-init-seconds-before-status-checks 5 \
    --slurm-logdir "$WORK/slurm_logs" --slurm-keep-successful-logs \
    --config "${CONFIG[@]}" results_dir="$WORK/results_slurm" -- all; then
    tail -n 40 "$WORK/snakemake_slurm.log"
    die "snakemake through SLURM failed (log: $WORK/snakemake_slurm.log)"
fi
t1=$(date +%s.%N)

# Evidence that the jobs really ran as SLURM jobs, and all completed.
mapfile -t SUBMITTED < <(grep -oE 'submitted with SLURM jobid [0-9]+' \
    "$WORK/snakemake_slurm.log" | awk '{print $NF}')
((${#SUBMITTED[@]} > 0)) || die "snakemake log shows no SLURM submissions"
# the executor silently switches to sacct if it thinks MinJobAge is too short; sacct has
# no data without an accounting DB, so that would be a broken setup
if grep -q "Falling back to 'sacct'" "$WORK/snakemake_slurm.log"; then
    die "the executor fell back to sacct status queries (MinJobAge too low?)"
fi
RUN_ID="$(grep -oE 'SLURM run ID: [0-9a-f-]+' "$WORK/snakemake_slurm.log" | awk '{print $NF}')"
say "snakemake submitted ${#SUBMITTED[@]} SLURM jobs (run ID $RUN_ID): ${SUBMITTED[*]}"
squeue -h --states=all -o '%i|%j|%P|%T|%M|%R' | sed 's/^/[test-slurm]   squeue: /'
for id in "${SUBMITTED[@]}"; do
    st="$(squeue -h --states=all -j "$id" -o %T 2>/dev/null | head -n1)"
    [[ $st == COMPLETED ]] || die "SLURM job $id is '$st', not COMPLETED"
done
# each job's own SLURM log (kept via --slurm-keep-successful-logs) names its job id
nlogs=$(find "$WORK/slurm_logs" -name '*.log' | wc -l)
((nlogs == ${#SUBMITTED[@]})) \
    || die "$nlogs SLURM job logs for ${#SUBMITTED[@]} submitted jobs"
say "all ${#SUBMITTED[@]} SLURM jobs COMPLETED; $nlogs job logs in $WORK/slurm_logs"

# ---------------------------------------------------------------- 8. same workflow locally
say "running 'snakemake --profile profiles/local --cores 2 all' locally"
t2=$(date +%s.%N)
if ! run_logged "$WORK/snakemake_local.log" "$SMK" --profile profiles/local --cores 2 \
    --config "${CONFIG[@]}" results_dir="$WORK/results_local" -- all; then
    tail -n 40 "$WORK/snakemake_local.log"
    die "local snakemake failed (log: $WORK/snakemake_local.log)"
fi
t3=$(date +%s.%N)

# ---------------------------------------------------------------- 9. compare
"$PY" "$REPO/tests/slurm/compare_results.py" \
    "$WORK/results_slurm/$DATASET" "$WORK/results_local/$DATASET" \
    || die "SLURM and local results differ"

say "$(awk -v a="$t0" -v b="$t1" -v c="$t2" -v d="$t3" \
    'BEGIN {printf "wall time: SLURM run %.1f s, local run %.1f s", b - a, d - c}')"
say "PASS: ${#SUBMITTED[@]} SLURM jobs; results identical to the local run"
