#!/usr/bin/env bash
# A one-node Slurm cluster on localhost, for CI and for trying the Slurm runner by hand.
#
#   tests/slurm/cluster.sh start   # install (Debian's slurm-wlm + munge) if missing, start, wait until idle
#   tests/slurm/cluster.sh stop    # stop slurmd, slurmctld and the munged that `start` started
#
# Everything lives in $SLURM_STATE_DIR (default /tmp/twin-slurm): slurm.conf, the daemons' state,
# spool, pid and log files. One partition, `twin` (the default), has this machine's nproc CPUs
# and ~95% of its memory. No accounting (no sacct): a job's status comes from squeue and
# `scontrol show job`, which keeps finished jobs for MinJobAge (1 h here).
#
# Client commands (sbatch, squeue, scontrol, scancel) need no environment: when
# /etc/slurm/slurm.conf is absent (or is a link this script made) it is made a symlink to the
# state folder's slurm.conf. When that file belongs to someone else it is left alone, and then
# callers must `source "$SLURM_STATE_DIR/env"` (one line, `export SLURM_CONF=...`, always
# written and printed by `start`; sourcing it is harmless either way).
#
# Containers: no systemd is needed (the daemons are started by hand, as root), and no cgroup is
# touched (proctrack/linuxproc, task/none, no jobacct_gather), so it works under gVisor too.
# `start` is idempotent: daemons that already run (per their pid files) are left running.
# `stop` leaves running jobs (slurmstepd) alone: a later `start` finds them again (scancel first
# to end them). A job requeued (`scontrol requeue`) waits 120 s (Reason=BeginTime) before it runs
# again, as Slurm always does; `scontrol update jobid=J StartTime=now` lets it run at once.
set -euo pipefail

STATE="${SLURM_STATE_DIR:-/tmp/twin-slurm}"
export SLURM_CONF="$STATE/slurm.conf"
export PATH="$PATH:/usr/sbin:/sbin"
NODE="$(hostname -s)"
MARK="# written by tests/slurm/cluster.sh"

# alive NAME PIDFILE: the pid in PIDFILE is a running NAME (a zombie is not: here pid 1 takes
# seconds to reap a killed daemon).
alive() {
    local p; p="$(cat "$2" 2>/dev/null)" && [ -n "$p" ] && [ "$(cat "/proc/$p/comm" 2>/dev/null)" = "$1" ] &&
        ! grep -q '^State:[[:space:]]*Z' "/proc/$p/status" 2>/dev/null
}

# halt NAME PIDFILE: TERM the daemon, wait up to 20 s, then KILL it.
halt() {
    alive "$1" "$2" || { rm -f "$2"; return 0; }
    local p n=0; p="$(cat "$2")"; kill "$p" 2>/dev/null || true
    while alive "$1" "$2" && [ $((n += 1)) -le 40 ]; do sleep 0.5; done
    alive "$1" "$2" && kill -9 "$p"
    rm -f "$2"; echo "stopped $1 ($p)"
}

diagnose() {
    echo "== the cluster did not come up; diagnostics:" >&2
    timeout 10 scontrol show node "$NODE" >&2 || true
    for f in "$STATE"/slurmctld.log "$STATE"/slurmd.log /var/log/munge/munged.log; do
        echo "== tail $f" >&2; tail -n 40 "$f" >&2 || true
    done
    exit 1
}

install_pkgs() {
    command -v sbatch && command -v slurmctld && command -v slurmd && command -v munged && return 0
    echo "installing slurm-wlm and munge with apt-get" >&2
    export DEBIAN_FRONTEND=noninteractive
    local get=(apt-get install -y -q --no-install-recommends slurm-wlm munge) log="$STATE/apt.log"
    "${get[@]}" > "$log" 2>&1 || { apt-get update -q >> "$log" 2>&1 && "${get[@]}" >> "$log" 2>&1; } ||
        { cat "$log" >&2; exit 1; }
} > /dev/null

start_munge() {
    if munge -n < /dev/null 2>/dev/null | unmunge > /dev/null 2>&1; then return 0; fi   # one runs already
    mkdir -p /etc/munge /var/lib/munge /var/log/munge /run/munge
    chown munge:munge /etc/munge /var/lib/munge /var/log/munge /run/munge
    chmod 0700 /etc/munge /var/lib/munge /var/log/munge; chmod 0755 /run/munge
    if [ ! -s /etc/munge/munge.key ]; then
        mungekey --create --keyfile=/etc/munge/munge.key 2>/dev/null ||
            dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
    chown munge:munge /etc/munge/munge.key; chmod 0400 /etc/munge/munge.key
    runuser -u munge -- munged
    cp /run/munge/munged.pid "$STATE/munged.pid"   # the mark that this munged is ours, for `stop`
}

write_conf() {
    local cpus mem new="$SLURM_CONF.new"
    cpus="$(nproc)"
    mem="$(awk '/^MemTotal:/ { printf "%d", $2 / 1024 * 0.95 }' /proc/meminfo)"   # MiB
    cat > "$new" <<EOF
$MARK
ClusterName=twin
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
MpiDefault=none
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
JobRequeue=1
ReturnToService=2
MinJobAge=3600
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/spool
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/slurmctld.log
SlurmdLogFile=$STATE/slurmd.log
NodeName=$NODE NodeHostname=$NODE NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=twin Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
    if cmp -s "$new" "$SLURM_CONF"; then rm "$new"; return 0; fi
    mv "$new" "$SLURM_CONF"
    # A changed config reaches daemons that already run.
    if alive slurmctld "$STATE/slurmctld.pid"; then scontrol reconfigure || true; fi
}

start() {
    mkdir -p "$STATE/ctld" "$STATE/spool"
    install_pkgs
    start_munge
    write_conf
    # Client commands find the config without SLURM_CONF when /etc/slurm/slurm.conf is ours.
    local etc=/etc/slurm/slurm.conf
    if [ ! -e "$etc" ] || { [ -L "$etc" ] && grep -qx "$MARK" "$etc"; }; then
        mkdir -p /etc/slurm; ln -sfn "$SLURM_CONF" "$etc"
    fi
    echo "export SLURM_CONF=$SLURM_CONF" > "$STATE/env"
    local since=0 s t end=$((SECONDS + 60))
    alive slurmctld "$STATE/slurmctld.pid" || slurmctld -f "$SLURM_CONF"
    alive slurmd "$STATE/slurmd.pid" || { since="$(date +%s)"; slurmd -f "$SLURM_CONF" -N "$NODE"; }
    # Wait (60 s at most) for the node to be up, and registered by the slurmd just started (a
    # restarted slurmctld says "idle" from its saved state before that). A client retries for
    # ~9 s when no controller answers, hence the timeout and the daemons' check.
    while :; do
        s="$(timeout 10 sinfo -h -n "$NODE" -o %T 2>/dev/null || true)"
        t="$(timeout 10 scontrol show node "$NODE" 2>/dev/null | grep -oP 'SlurmdStartTime=\K\S+' || true)"
        t="$(date -d "$t" +%s 2>/dev/null || echo 0)"
        case "$s" in idle | mixed | allocated | completing) [ "$t" -ge $((since - 1)) ] && break ;; esac
        if ! alive slurmctld "$STATE/slurmctld.pid" || ! alive slurmd "$STATE/slurmd.pid" ||
            [ $SECONDS -ge $end ]; then diagnose; fi
        sleep 1
    done
    echo "slurm $(sinfo -V | cut -d' ' -f2) up: node $NODE $s, partition twin; state in $STATE"
    echo "export SLURM_CONF=$SLURM_CONF"
}

stop() {
    halt slurmd "$STATE/slurmd.pid"
    halt slurmctld "$STATE/slurmctld.pid"
    if [ -f "$STATE/munged.pid" ]; then   # only the munged that `start` started
        cp "$STATE/munged.pid" "$STATE/munged.pid.stop"; rm "$STATE/munged.pid"
        halt munged "$STATE/munged.pid.stop"
    fi
}

case "${1:-}" in
    start) start ;;
    stop) stop ;;
    *) echo "usage: $0 start|stop   (state in \$SLURM_STATE_DIR, default /tmp/twin-slurm)" >&2; exit 2 ;;
esac
