#!/bin/bash
# Starts (or stops) a one-node Slurm cluster on this machine, for tests and
# for trying tools/slurm/campaign.sbatch without a real cluster.
#
#   tools/slurm/one-node-cluster.sh start DIR   # writes DIR/slurm.conf, starts munged, slurmctld, slurmd
#   export SLURM_CONF=DIR/slurm.conf            # then sbatch, squeue, sinfo use it
#   tools/slurm/one-node-cluster.sh stop DIR
#
# Needs root and Debian's slurm-wlm and munge. SlurmUser=root,
# ProctrackType=proctrack/linuxproc, TaskPlugin=task/none and
# SelectType=select/cons_tres: no cgroups, no accounting database.
set -euo pipefail
what=${1:?usage: one-node-cluster.sh start|stop DIR}
dir=$(realpath -m "${2:?usage: one-node-cluster.sh start|stop DIR}")

stop() {
    for p in slurmd slurmctld; do
        if [ -f "$dir/$p.pid" ]; then kill "$(cat "$dir/$p.pid")" 2>/dev/null || true; fi
    done
    if [ -f "$dir/munged.pid" ]; then kill "$(cat "$dir/munged.pid")" 2>/dev/null || true; fi
    sleep 1
}

if [ "$what" = stop ]; then stop; exit 0; fi
[ "$what" = start ] || { echo "usage: one-node-cluster.sh start|stop DIR" >&2; exit 2; }
for p in munged slurmctld slurmd sbatch; do
    command -v "$p" >/dev/null || { echo "$p is missing: apt-get install slurm-wlm munge" >&2; exit 2; }
done
[ "$(id -u)" = 0 ] || { echo "a one-node cluster is started as root (SlurmUser=root)" >&2; exit 2; }

host=$(hostname -s)
cpus=$(nproc)
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 512 ))
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
mkdir -p "$dir/state" "$dir/spool" "$dir/munge"
chmod 700 "$dir/munge"

# munge: a key of our own and a socket in DIR, so a system munged is left alone.
[ -f "$dir/munge/munge.key" ] || dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$dir/munge/munge.key"
munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
    --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/munged.seed"

cat > "$dir/slurm.conf" <<CONF
ClusterName=marineblue-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
SchedulerType=sched/builtin
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
CONF
export SLURM_CONF="$dir/slurm.conf"
slurmctld
slurmd
# Ready when the node takes jobs.
for _ in $(seq 60); do
    if sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
        echo "slurm: one node ($host, $cpus CPUs) up; export SLURM_CONF=$dir/slurm.conf"
        exit 0
    fi
    sleep 0.5
done
echo "slurm did not come up; logs in $dir" >&2
tail -n 20 "$dir"/*.log >&2 || true
stop
exit 1
