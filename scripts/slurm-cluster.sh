#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for tests (the `--launcher slurm` test of
# steerlab's study). Needs root, and Debian's `slurm-wlm` and `munge` packages
# (`apt-get install -y slurm-wlm munge`; .ci/run installs them).
#
#   scripts/slurm-cluster.sh start STATE_DIR   start the cluster; prints and writes STATE_DIR/env
#   scripts/slurm-cluster.sh stop STATE_DIR    cancel its jobs and stop the daemons it started
#   scripts/slurm-cluster.sh status STATE_DIR  sinfo / squeue of the cluster
#
# `start` writes STATE_DIR/slurm.conf (cluster `steerlab-test`, this host as controller and
# only node with CPUs = `nproc`, one default partition `test`, auth/munge, SlurmUser and
# SlurmdUser root, no accounting, no cgroups: ProctrackType=proctrack/linuxproc,
# TaskPlugin=task/none), with every state, spool, pid and log file under STATE_DIR and two free
# TCP ports for slurmctld and slurmd. It creates /etc/munge/munge.key if missing, starts munged
# if none answers, then `slurmctld -f` and `slurmd -f` with that file, and waits (up to
# SLURM_CLUSTER_TIMEOUT seconds, default 60) until `sinfo` shows the node idle; if it does not,
# it prints the daemons' log tails, stops what it started and fails. Then it writes
#
#   STATE_DIR/env    `export SLURM_CONF=STATE_DIR/slurm.conf` (source it, then sbatch/squeue
#                    /scancel/sinfo talk to this cluster)
#   STATE_DIR/pids   one `NAME PID` line per daemon this script started (munged only if it
#                    started it)
#
# and prints the env line. Each start begins with an empty Slurm state (no jobs; job ids
# restart at 1), so a STATE_DIR can be started again after `stop`. `start` refuses while the
# daemons of STATE_DIR/pids still run.
#
# `stop` cancels every job of the cluster, waits for them to end, then sends SIGTERM to exactly
# the pids of STATE_DIR/pids (each checked to still be that program), waits for them to exit
# (SIGKILL after 20 s) and removes STATE_DIR/pids. It leaves the rest of STATE_DIR (logs) in
# place, and does nothing (successfully) when nothing is running.
set -euo pipefail

usage() {
    sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit 2
}

die() {
    echo "slurm-cluster: $*" >&2
    exit 1
}

log() {
    echo "slurm-cluster: $*" >&2
}

[ $# -eq 2 ] || usage
cmd=$1
state_dir=$2
case $cmd in start | stop | status) ;; *) usage ;; esac
mkdir -p "$state_dir"
state_dir=$(cd "$state_dir" && pwd)
conf=$state_dir/slurm.conf
pids_file=$state_dir/pids
env_file=$state_dir/env
timeout_s=${SLURM_CLUSTER_TIMEOUT:-60}

# Whether TCP port $1 is free: no socket of /proc/net/tcp{,6} is bound to it locally.
port_free() {
    local hex
    hex=$(printf '%04X' "$1")
    ! awk -v p=":$hex" 'NR > 1 && substr($2, length($2) - 4) == p { found = 1 } END { exit !found }' \
        /proc/net/tcp /proc/net/tcp6 2>/dev/null
}

# Prints two distinct free ports (for slurmctld and slurmd) from a random start in 20000–59999.
free_ports() {
    local p=$((20000 + RANDOM % 40000)) found=()
    local tries=0
    while [ ${#found[@]} -lt 2 ] && [ $tries -lt 2000 ]; do
        if port_free "$p"; then found+=("$p"); fi
        p=$((p + 1))
        [ $p -lt 60000 ] || p=20000
        tries=$((tries + 1))
    done
    [ ${#found[@]} -eq 2 ] || die "no two free TCP ports found in 20000-59999"
    echo "${found[@]}"
}

# Whether pid $1 is alive and its program is $2 (guards against a reused pid).
is_our_process() {
    local pid=$1 name=$2 comm
    [ -r "/proc/$pid/comm" ] || return 1
    comm=$(cat "/proc/$pid/comm" 2>/dev/null) || return 1
    [ "$comm" = "$name" ]
}

# Whether a munged answers on the default socket.
munge_works() {
    command -v munge >/dev/null && munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1
}

# Waits up to $2 seconds for file $1 to hold a pid; prints it.
wait_pid_file() {
    local file=$1 secs=$2 i pid
    for ((i = 0; i < secs * 10; i++)); do
        if [ -s "$file" ]; then
            pid=$(tr -dc '0-9' <"$file")
            if [ -n "$pid" ]; then
                echo "$pid"
                return 0
            fi
        fi
        sleep 0.1
    done
    return 1
}

log_tails() {
    local f
    for f in "$state_dir"/log/slurmctld.log "$state_dir"/log/slurmctld.stderr \
        "$state_dir"/log/slurmd.log "$state_dir"/log/slurmd.stderr /var/log/munge/munged.log; do
        if [ -s "$f" ]; then
            echo "----- last lines of $f" >&2
            tail -n 25 "$f" >&2
        fi
    done
}

# Stops the daemons listed in $pids_file (reverse start order), by pid.
stop_daemons() {
    [ -f "$pids_file" ] || return 0
    local lines=() line name pid i
    mapfile -t lines <"$pids_file"
    for ((i = ${#lines[@]} - 1; i >= 0; i--)); do
        line=${lines[i]}
        name=${line%% *}
        pid=${line##* }
        [ -n "$name" ] && [ -n "$pid" ] || continue
        if ! is_our_process "$pid" "$name"; then
            continue
        fi
        kill -TERM "$pid" 2>/dev/null || true
        local waited=0
        while is_our_process "$pid" "$name"; do
            if [ $waited -ge 200 ]; then
                log "$name ($pid) did not exit after SIGTERM; sending SIGKILL"
                kill -KILL "$pid" 2>/dev/null || true
                sleep 0.2
                break
            fi
            sleep 0.1
            waited=$((waited + 1))
        done
        log "stopped $name ($pid)"
    done
    rm -f "$pids_file"
}

# Whether any daemon of $pids_file still runs.
any_running() {
    [ -f "$pids_file" ] || return 1
    local name pid
    while read -r name pid; do
        [ -n "${pid:-}" ] || continue
        if is_our_process "$pid" "$name"; then return 0; fi
    done <"$pids_file"
    return 1
}

ensure_munge_key() {
    local key=/etc/munge/munge.key owner=root
    id munge >/dev/null 2>&1 && owner=munge
    if [ ! -s "$key" ]; then
        log "creating $key"
        mkdir -p /etc/munge
        if command -v mungekey >/dev/null; then
            mungekey --create --keyfile="$key" >/dev/null
        else
            dd if=/dev/urandom of="$key" bs=1 count=1024 status=none
        fi
        chown "$owner:$owner" "$key"
        chmod 0400 "$key"
        chown "$owner:$owner" /etc/munge
        chmod 0700 /etc/munge
    fi
}

# Starts munged (as user munge when it exists) unless one answers; appends it to $pids_file.
ensure_munged() {
    if munge_works; then
        log "munged already running; using it"
        return 0
    fi
    command -v munged >/dev/null || die "munged not found: install Debian's munge package"
    ensure_munge_key
    local user=root
    id munge >/dev/null 2>&1 && user=munge
    mkdir -p /run/munge /var/log/munge /var/lib/munge
    chown "$user:$user" /run/munge /var/log/munge /var/lib/munge
    chmod 0755 /run/munge
    rm -f /run/munge/munged.pid
    if [ "$user" = root ]; then
        munged >/dev/null 2>&1 </dev/null || die "munged failed to start (see /var/log/munge/munged.log)"
    else
        runuser -u munge -- /usr/sbin/munged >/dev/null 2>&1 </dev/null ||
            die "munged failed to start (see /var/log/munge/munged.log)"
    fi
    local pid
    pid=$(wait_pid_file /run/munge/munged.pid 10) || die "munged wrote no pid file"
    echo "munged $pid" >>"$pids_file"
    local i
    for ((i = 0; i < 50; i++)); do
        munge_works && return 0
        sleep 0.1
    done
    die "munged ($pid) started but does not answer"
}

write_conf() {
    local host=$1 ctld_port=$2 slurmd_port=$3 cpus mem
    cpus=$(nproc)
    # 90 % of the memory, MB (jobs are not scheduled by memory: SelectTypeParameters=CR_Core).
    mem=$(awk '/^MemTotal:/ { printf "%d", $2 / 1024 * 0.9 }' /proc/meminfo)
    [ "$mem" -ge 1 ] || mem=1
    cat >"$conf.tmp" <<EOF
# Written by scripts/slurm-cluster.sh: a one-node test cluster; everything under $state_dir.
ClusterName=steerlab-test
SlurmctldHost=$host
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
AuthType=auth/munge
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$state_dir/state
SlurmdSpoolDir=$state_dir/spool
SlurmctldPidFile=$state_dir/run/slurmctld.pid
SlurmdPidFile=$state_dir/run/slurmd.pid
SlurmctldLogFile=$state_dir/log/slurmctld.log
SlurmdLogFile=$state_dir/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
ReturnToService=2
# The node is taken as configured (CPUs = nproc), never drained for differing from slurmd -C.
SlurmdParameters=config_overrides
# Short timeouts: a fast start, a fast stop, failures seen quickly.
SlurmctldTimeout=10
SlurmdTimeout=10
MessageTimeout=5
TCPTimeout=2
InactiveLimit=0
KillWait=2
Waittime=0
# A job whose dependencies are done is started within the controller's one-second background
# pass (the default batch_sched_delay of 3 s left the one-node graph of a test study idle
# between every pair of dependent jobs).
SchedulerParameters=batch_sched_delay=0
# Finished jobs stay visible to squeue for 5 min.
MinJobAge=300
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    mv "$conf.tmp" "$conf"
}

start() {
    if any_running; then
        die "the cluster of $state_dir is running (see $pids_file); run: $0 stop $state_dir"
    fi
    [ "$(id -u)" -eq 0 ] || die "must run as root (SlurmUser=root, munged)"
    local prog
    for prog in slurmctld slurmd sinfo sbatch; do
        command -v "$prog" >/dev/null ||
            die "$prog not found (PATH=$PATH): install Debian's slurm-wlm package"
    done
    local t0=$SECONDS
    rm -f "$pids_file" "$env_file"
    # A fresh Slurm state each time.
    rm -rf "$state_dir/state" "$state_dir/spool" "$state_dir/run"
    mkdir -p "$state_dir/state" "$state_dir/spool" "$state_dir/run" "$state_dir/log"
    : >"$pids_file"

    local host ports
    host=$(hostname -s)
    read -r -a ports <<<"$(free_ports)"
    write_conf "$host" "${ports[0]}" "${ports[1]}"
    export SLURM_CONF=$conf

    # Whatever fails from here (an error, `die`, a signal) stops what was started.
    trap 'log_tails; stop_daemons' EXIT
    ensure_munged

    slurmctld -c -f "$conf" >"$state_dir/log/slurmctld.stderr" 2>&1 </dev/null || {
        log "slurmctld failed to start"
        false
    }
    local pid
    pid=$(wait_pid_file "$state_dir/run/slurmctld.pid" 20) || {
        log "slurmctld wrote no pid file"
        false
    }
    echo "slurmctld $pid" >>"$pids_file"

    slurmd -f "$conf" >"$state_dir/log/slurmd.stderr" 2>&1 </dev/null || {
        log "slurmd failed to start"
        false
    }
    pid=$(wait_pid_file "$state_dir/run/slurmd.pid" 20) || {
        log "slurmd wrote no pid file"
        false
    }
    echo "slurmd $pid" >>"$pids_file"

    local st="" deadline=$((SECONDS + timeout_s))
    while [ $SECONDS -lt $deadline ]; do
        st=$(sinfo -h -N -n "$host" -o %T 2>/dev/null | head -n 1 || true)
        [ "$st" = idle ] && break
        sleep 0.5
    done
    if [ "$st" != idle ]; then
        log "node $host not idle after ${timeout_s} s (sinfo says: '${st:-nothing}')"
        false
    fi
    trap - EXIT
    printf 'export SLURM_CONF=%q\n' "$conf" >"$env_file"
    log "cluster steerlab-test up in $((SECONDS - t0)) s: node $host, $(nproc) CPUs, ports ${ports[*]}"
    cat "$env_file"
}

stop() {
    if [ -f "$conf" ] && any_running; then
        export SLURM_CONF=$conf
        # Cancel every job of this cluster and wait (≤ 20 s) until none runs.
        local ids
        ids=$(squeue -h -o %A 2>/dev/null || true)
        if [ -n "$ids" ]; then
            # shellcheck disable=SC2086
            scancel $ids 2>/dev/null || true
            local i
            for ((i = 0; i < 40; i++)); do
                [ -z "$(squeue -h -t RUNNING,COMPLETING,CONFIGURING -o %A 2>/dev/null || true)" ] && break
                sleep 0.5
            done
        fi
    fi
    stop_daemons
    rm -f "$env_file"
}

status() {
    [ -f "$conf" ] || die "no cluster in $state_dir"
    export SLURM_CONF=$conf
    sinfo
    squeue
}

"$cmd"
