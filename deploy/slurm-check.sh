#!/usr/bin/env bash
# Brings up a real single-node Slurm (slurm-wlm + munge from Debian, no systemd) and checks
# that a job array of deploy/slurm-workers.sbatch drains a small sweep from a local server.
# Run as root on a scratch machine: it writes /etc/slurm/slurm.conf and a munge key.
# usage: deploy/slurm-check.sh            (exit 0: every run of the sweep done by Slurm tasks)
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x build/granpack ] || bash deploy/build.sh
export DEBIAN_FRONTEND=noninteractive
command -v slurmctld >/dev/null || { apt-get update -qq && apt-get install -y -qq slurm-wlm munge >/dev/null; }
work=$(mktemp -d)
mkdir -p "$work"/{state,spool,log,jobs} /etc/munge /run/munge /var/lib/munge /var/log/munge /etc/slurm
[ -f /etc/munge/munge.key ] || dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge
chmod 400 /etc/munge/munge.key
pgrep -x munged >/dev/null || /usr/sbin/munged --force
host=$(hostname -s)
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=granpack-check
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldLogFile=$work/log/ctld.log
SlurmdLogFile=$work/log/d.log
SlurmctldPidFile=$work/ctld.pid
SlurmdPidFile=$work/d.pid
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
ReturnToService=2
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
pkill -x slurmctld || true
pkill -x slurmd || true
sleep 1
/usr/sbin/slurmctld
/usr/sbin/slurmd
for _ in $(seq 30); do sinfo -h -o %t 2>/dev/null | grep -q idle && break; sleep 1; done

port=18795
./build/granpack serve --db "$work/sweep.db" --workers 0 --port $port > "$work/log/serve.log" 2>&1 &
server_pid=$!
trap 'kill $server_pid 2>/dev/null || true' EXIT
sleep 1
cat > "$work/sweep.json" <<JSON
{"name": "slurm-check", "seed": 7, "run": {"time": "0.3 ms"},
 "scene": {"preset": "paper-fast", "n": 60, "box": {"lx": "20 um", "ly": "20 um", "lz": "25 um"}},
 "grid": {"distributions": ["uniform"], "epsilon": ["0 aJ", "1 aJ", "2 aJ", "3 aJ"], "realizations": 1}}
JSON
./build/granpack submit "$work/sweep.json" --server http://127.0.0.1:$port
top=$(pwd)
(cd "$work/jobs" && GRANPACK="$top/build/granpack" GRANPACK_IDLE_EXIT=5 \
  sbatch --export=ALL --array=1-2 "$top/deploy/slurm-workers.sbatch" http://127.0.0.1:$port)
for _ in $(seq 120); do squeue -h | grep -q . || break; sleep 1; done
./build/granpack status 1 --server http://127.0.0.1:$port
cat "$work"/jobs/*.log | grep "run(s) done"
./build/granpack results 1 --server http://127.0.0.1:$port --format csv > "$work/results.csv"
done_runs=$(curl -s http://127.0.0.1:$port/v1/sweeps/1 | python3 -c 'import json,sys; print(json.load(sys.stdin)["counts"]["done"])')
[ "$done_runs" = 4 ] && echo "slurm check: 4/4 runs done by Slurm array tasks"
