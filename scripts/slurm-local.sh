#!/usr/bin/env bash
# A one-node Slurm cluster on this host (controller and compute daemon on localhost), for
# the cluster tests (tests/slurm.rs). Debian's slurm-wlm and munge; no systemd needed.
#
#   scripts/slurm-local.sh install      apt-get install slurm-wlm munge (as root)
#   scripts/slurm-local.sh start DIR    write DIR/slurm.conf, start munged, slurmctld and
#                                       slurmd, wait until the node is idle
#   scripts/slurm-local.sh stop DIR     stop the daemons that `start DIR` started, by pid
#
# Commands reach this cluster with SLURM_CONF=DIR/slurm.conf in their environment.
set -euo pipefail

die() { echo "error: slurm-local: $*" >&2; exit 1; }

install() {
    if command -v sbatch >/dev/null && command -v slurmctld >/dev/null && command -v munged >/dev/null; then
        return 0
    fi
    [ "$(id -u)" = 0 ] || die "installing slurm-wlm and munge needs root"
    command -v apt-get >/dev/null || die "no apt-get to install slurm-wlm and munge with"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
}

# Waits up to $2 seconds for the command $1 to succeed.
wait_for() {
    local deadline=$((SECONDS + $2))
    until eval "$1" >/dev/null 2>&1; do
        [ "$SECONDS" -lt "$deadline" ] || return 1
        sleep 0.5
    done
}

start() {
    local dir="$1"
    [ "$(id -u)" = 0 ] || die "the daemons run as root here (SlurmUser=root)"
    mkdir -p "$dir"/state "$dir"/spool "$dir"/log
    dir="$(cd "$dir" && pwd)"
    local host node memory
    host="$(hostname -s)"
    # This host's real node line, with less memory than it has (a node reporting less than
    # its line says is drained).
    node="$(slurmd -C | head -n 1)"
    memory="$(echo "$node" | sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p')"
    node="$(echo "$node" | sed "s/RealMemory=[0-9]*/RealMemory=$((memory / 2))/")"
    cat >"$dir/slurm.conf" <<EOF
ClusterName=wingsweep
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
MinJobAge=3600
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
$node
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    # munged needs its socket folder, which only systemd would make.
    if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
        mkdir -p /run/munge && chown munge:munge /run/munge
        runuser -u munge -- /usr/sbin/munged
        wait_for "munge -n | unmunge" 20 || die "munged did not start"
        cp /run/munge/munged.pid "$dir/munged.pid"
    fi
    export SLURM_CONF="$dir/slurm.conf"
    slurmctld -f "$SLURM_CONF"
    wait_for "scontrol ping | grep -q UP" 30 || die "slurmctld did not answer (see $dir/log/slurmctld.log)"
    slurmd -f "$SLURM_CONF"
    wait_for "sinfo -h -o %T | grep -qx idle" 60 || die "the node did not become idle: $(sinfo -h -o '%T %E' 2>&1) (see $dir/log)"
    echo "slurm-local: node $host idle; SLURM_CONF=$SLURM_CONF" >&2
}

stop() {
    local dir="$1"
    for d in slurmd slurmctld munged; do
        local pidfile="$dir/$d.pid"
        [ -f "$pidfile" ] || continue
        local pid
        pid="$(cat "$pidfile")"
        if kill "$pid" 2>/dev/null; then
            for _ in $(seq 1 40); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
            kill -9 "$pid" 2>/dev/null || true
        fi
        rm -f "$pidfile"
    done
}

case "${1:-}" in
    install) install ;;
    start) [ -n "${2:-}" ] || die "usage: $0 start DIR"; start "$2" ;;
    stop) [ -n "${2:-}" ] || die "usage: $0 stop DIR"; stop "$2" ;;
    *) die "usage: $0 install | start DIR | stop DIR" ;;
esac
