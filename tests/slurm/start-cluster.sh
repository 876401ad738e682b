#!/usr/bin/env bash
# A one-node Slurm cluster on localhost for `pytest -m slurm` (tests/test_slurm_cluster.py):
# munge, slurmctld and slurmd, with a minimal slurm.conf written here. Needs root (it installs
# slurm-wlm and munge with apt-get if they are missing, and starts daemons). Idempotent: what is
# already running is left alone. tests/slurm/stop-cluster.sh stops what this script started.
#
#     sudo tests/slurm/start-cluster.sh      # prints the cluster's state when it is up
#     sudo tests/slurm/stop-cluster.sh
#
# State (configuration, spool, logs, pid files, what was started and by whom: $GB_SLURM_OWNER,
# default "manual") lives in $GB_SLURM_STATE
# (default /var/tmp/gesturebench-slurm). The configuration goes to /etc/slurm/slurm.conf unless
# a slurm.conf that this script did not write is there; then clients need
# SLURM_CONF=$GB_SLURM_STATE/slurm.conf, which the last line printed says.
set -euo pipefail

STATE=${GB_SLURM_STATE:-/var/tmp/gesturebench-slurm}
OWNER=${GB_SLURM_OWNER:-manual}   # recorded with each daemon started; stop-cluster.sh reads it
MARK="# written by gesturebench tests/slurm/start-cluster.sh"

say() { echo "start-cluster.sh: $*"; }
die() { echo "start-cluster.sh: $*" >&2; exit "${2:-1}"; }

[ "$(id -u)" = 0 ] || die "needs root (it installs packages and starts daemons)" 3

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
        || ! command -v munged >/dev/null; then
    command -v apt-get >/dev/null || die "slurm-wlm and munge are not installed, and there is no apt-get" 4
    say "installing slurm-wlm and munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null || die "apt-get update failed" 4
    apt-get install -y -qq slurm-wlm munge >/dev/null || die "apt-get install slurm-wlm munge failed" 4
fi

mkdir -p "$STATE"/{spool,ctld,log,run}

# ---- munge ----------------------------------------------------------------------------------
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    install -d -o munge -g munge -m 0700 /etc/munge /var/lib/munge /var/log/munge
    install -d -o munge -g munge -m 0755 /run/munge
    if [ ! -s /etc/munge/munge.key ]; then
        if command -v mungekey >/dev/null; then
            mungekey --create --keyfile=/etc/munge/munge.key
        else
            dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
        fi
    fi
    chown munge:munge /etc/munge/munge.key
    chmod 0400 /etc/munge/munge.key
    runuser -u munge -- /usr/sbin/munged
    echo "$OWNER" > "$STATE/run/started-munged"
    for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
    munge -n | unmunge >/dev/null || die "munged does not answer"
    say "munged started"
fi

# ---- slurm.conf -----------------------------------------------------------------------------
host=$(hostname -s)
node=$(slurmd -C | head -n 1)   # NodeName=<host> CPUs=... RealMemory=...
conf="$STATE/slurm.conf"
cat > "$conf.new" <<CONF
$MARK
ClusterName=gesturebench
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/spool
SlurmctldPidFile=$STATE/run/slurmctld.pid
SlurmdPidFile=$STATE/run/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
# finished jobs stay visible to scontrol for an hour (there is no accounting database)
MinJobAge=3600
MaxArraySize=10001
SchedulerParameters=defer_batch=0
# one GPU whose device file is /dev/null: jobs that ask for a GPU are scheduled as on a GPU
# node (CUDA_VISIBLE_DEVICES, SLURM_GPUS_ON_NODE); tests fake what their GPU probe sees
# (tests/test_slurm_cluster.py)
GresTypes=gpu
$node NodeAddr=127.0.0.1 Gres=gpu:1 State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
CONF
if [ -f "$conf" ] && cmp -s "$conf" "$conf.new"; then rm "$conf.new"; else mv "$conf.new" "$conf"; fi
printf '%s\nAutoDetect=off\nNodeName=%s Name=gpu File=/dev/null Count=1\n' "$MARK" "$host" \
    > "$STATE/gres.conf"

etc=/etc/slurm/slurm.conf
if [ ! -e "$etc" ] || grep -qF "$MARK" "$etc" 2>/dev/null; then
    mkdir -p /etc/slurm
    ln -sfn "$conf" "$etc"
    ln -sfn "$STATE/gres.conf" /etc/slurm/gres.conf
    client_conf=""
else
    client_conf="$conf"
    say "$etc exists and is not ours: clients need SLURM_CONF=$conf"
fi
export SLURM_CONF="$conf"

# ---- daemons --------------------------------------------------------------------------------
running() { [ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

if ! running "$STATE/run/slurmctld.pid"; then
    slurmctld -f "$conf"
    echo "$OWNER" > "$STATE/run/started-slurmctld"
    say "slurmctld started"
fi
if ! running "$STATE/run/slurmd.pid"; then
    slurmd -f "$conf"
    echo "$OWNER" > "$STATE/run/started-slurmd"
    say "slurmd started"
fi

# ---- wait until the node takes jobs ---------------------------------------------------------
state=""
for _ in $(seq 60); do
    state=$(sinfo -h -n "$host" -o %T 2>/dev/null | head -n 1 || true)
    case "$state" in
        idle*|mix*|alloc*) break ;;
        down*|drain*) scontrol update nodename="$host" state=resume >/dev/null 2>&1 || true ;;
    esac
    sleep 0.5
done
case "$state" in
    idle*|mix*|alloc*) ;;
    *) die "node $host is '${state:-unknown}' (logs in $STATE/log)" ;;
esac
say "cluster up: node $host $state, partition debug, conf $conf"
[ -z "$client_conf" ] || echo "export SLURM_CONF=$client_conf"
