#!/usr/bin/env bash
# A single-node Slurm on this machine for tests: munged, slurmctld and slurmd from Debian's
# packages, every file (key, sockets, state, logs, slurm.conf) under one folder, non-default
# ports, nothing in /etc touched.
#   scripts/slurm_localhost.sh start DIR   prints "export SLURM_CONF=DIR/slurm.conf" once the node is idle
#   scripts/slurm_localhost.sh stop DIR
# Exit 3 when the packages are missing, 4 when the daemons do not come up (see DIR/*.log).
set -u
cmd=${1:-}; dir=${2:-}
[[ -n "$cmd" && -n "$dir" ]] || { echo "usage: $0 start|stop DIR" >&2; exit 2; }
mkdir -p "$dir"; dir=$(cd "$dir" && pwd)
stop() {
  for p in slurmd slurmctld munged; do
    [[ -f "$dir/$p.pid" ]] && kill "$(cat "$dir/$p.pid")" 2>/dev/null
  done
  sleep 1
  for p in slurmd slurmctld munged; do
    [[ -f "$dir/$p.pid" ]] && kill -9 "$(cat "$dir/$p.pid")" 2>/dev/null; rm -f "$dir/$p.pid"
  done
  return 0
}
if [[ "$cmd" == stop ]]; then stop; exit 0; fi
for b in munged mungekey slurmctld slurmd sbatch sinfo; do
  command -v "$b" >/dev/null 2>&1 || [[ -x "/usr/sbin/$b" ]] || { echo "missing $b (Debian: munge slurmctld slurmd slurm-client)" >&2; exit 3; }
done
export PATH="$PATH:/usr/sbin"
host=$(hostname -s)
user=$(id -un)
mkdir -p "$dir/state" "$dir/spool" "$dir/munge"
chmod 700 "$dir/munge"
[[ -f "$dir/munge/munge.key" ]] || mungekey --create --keyfile="$dir/munge/munge.key" >/dev/null 2>&1 ||
  dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 2>/dev/null
chmod 600 "$dir/munge/munge.key"
munged --force --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
  --pid-file="$dir/munged.pid" --log-file="$dir/munged.log" --seed-file="$dir/munge/munge.seed" ||
  { echo "munged did not start ($dir/munged.log)" >&2; exit 4; }
# Two free ports (another Slurm, or another test's, may hold the defaults).
port=0
for _ in $(seq 1 50); do
  p=$(( 20000 + RANDOM % 20000 ))
  if ! ss -ltn 2>/dev/null | grep -qE ":($p|$((p + 1)))\b"; then port=$p; break; fi
done
(( port > 0 )) || { echo "no free port pair found" >&2; stop; exit 4; }
cpus=$(nproc)
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
cat > "$dir/slurm.conf" <<CONF
ClusterName=orbistest
SlurmctldHost=$host
SlurmUser=$user
SlurmdUser=$user
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
SchedulerParameters=sched_min_interval=100000
MpiDefault=none
ReturnToService=2
MaxArraySize=10001
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=orbis Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$dir/slurm.conf"
slurmctld -f "$SLURM_CONF" || { echo "slurmctld did not start ($dir/slurmctld.log)" >&2; stop; exit 4; }
slurmd -f "$SLURM_CONF" || { echo "slurmd did not start ($dir/slurmd.log)" >&2; stop; exit 4; }
for _ in $(seq 1 60); do
  if sinfo -h -o %T 2>/dev/null | grep -qx idle; then echo "export SLURM_CONF=$SLURM_CONF"; exit 0; fi
  sleep 0.5
done
echo "the Slurm node did not become idle in 30 s ($dir/slurmctld.log, $dir/slurmd.log)" >&2
stop
exit 4
