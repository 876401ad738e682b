#!/usr/bin/env bash
# Stop what tests/slurm/start-cluster.sh started (slurmd, slurmctld, munged), and remove the
# /etc/slurm/slurm.conf link it made. Daemons it found already running are left alone; with
# GB_SLURM_OWNER set, only the daemons started under that owner are stopped.
set -euo pipefail

STATE=${GB_SLURM_STATE:-/var/tmp/gesturebench-slurm}
MARK="# written by gesturebench tests/slurm/start-cluster.sh"
say() { echo "stop-cluster.sh: $*"; }

[ "$(id -u)" = 0 ] || { echo "stop-cluster.sh: needs root" >&2; exit 3; }
[ -d "$STATE" ] || { say "nothing to stop ($STATE does not exist)"; exit 0; }

mine() {  # marker: started by start-cluster.sh, under $GB_SLURM_OWNER when that is set
    [ -e "$1" ] && { [ -z "${GB_SLURM_OWNER:-}" ] || [ "$(cat "$1")" = "$GB_SLURM_OWNER" ]; }
}

stop_pidfile() {  # name pidfile
    local pid
    [ -s "$2" ] || return 0
    pid=$(cat "$2")
    if kill -0 "$pid" 2>/dev/null; then
        kill "$pid"
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -0 "$pid" 2>/dev/null && kill -9 "$pid"
        say "$1 stopped"
    fi
}

if mine "$STATE/run/started-slurmd"; then
    stop_pidfile slurmd "$STATE/run/slurmd.pid"
    rm -f "$STATE/run/started-slurmd"
fi
if mine "$STATE/run/started-slurmctld"; then
    stop_pidfile slurmctld "$STATE/run/slurmctld.pid"
    rm -f "$STATE/run/started-slurmctld"
fi
if mine "$STATE/run/started-munged"; then
    stop_pidfile munged /run/munge/munged.pid
    rm -f "$STATE/run/started-munged"
fi
etc=/etc/slurm/slurm.conf
if [ -L "$etc" ] && grep -qF "$MARK" "$etc" 2>/dev/null \
        && ! ls "$STATE"/run/started-* >/dev/null 2>&1; then
    rm -f "$etc"  # nothing of ours runs any more
    [ -L /etc/slurm/gres.conf ] && grep -qF "$MARK" /etc/slurm/gres.conf 2>/dev/null \
        && rm -f /etc/slurm/gres.conf
fi
say "done (state kept in $STATE)"
