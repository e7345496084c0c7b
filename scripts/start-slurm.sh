#!/usr/bin/env bash
# Set up and start a single-node Slurm cluster on this machine, for the
# Slurm test of `covsim sweep` (tests/slurm.rs) and CI. Idempotent: what is
# already set up or running is left as it is.
#
#   scripts/start-slurm.sh            # set up and start (root; Slurm installed)
#   scripts/start-slurm.sh --install  # also apt-get install Debian's packages
#
# What it does (Debian 12, Slurm 22.05): a munge key, munged run as user
# munge, a minimal /etc/slurm/slurm.conf (SlurmUser=root,
# ProctrackType=proctrack/linuxproc, TaskPlugin=task/none,
# SelectType=select/cons_tres, one node `hostname -s` with `nproc` CPUs, one
# partition), then slurmctld and slurmd. Exit status 0 when the node answers
# `sinfo` as idle/mixed/allocated, 3 when it cannot be set up here (not root,
# not installed), 1 when a daemon does not come up (see /var/log/slurm/).
set -euo pipefail

install=0
[ "${1:-}" = "--install" ] && install=1

say() { echo "start-slurm: $*" >&2; }

if [ "$(id -u)" != 0 ]; then
  say "needs root (it writes /etc/slurm and starts daemons)"
  exit 3
fi

missing=0
for c in slurmctld slurmd sbatch sinfo scontrol munged; do
  command -v "$c" >/dev/null 2>&1 || PATH="$PATH:/usr/sbin:/sbin" command -v "$c" >/dev/null 2>&1 || missing=1
done
export PATH="$PATH:/usr/sbin:/sbin"
if [ "$missing" = 1 ]; then
  if [ "$install" = 1 ] && command -v apt-get >/dev/null 2>&1; then
    say "installing slurmctld slurmd slurm-client munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq slurmctld slurmd slurm-client munge >/dev/null
  else
    say "Slurm is not installed (apt-get install slurmctld slurmd slurm-client munge, or run with --install)"
    exit 3
  fi
fi

# munge: a key, and munged as user munge.
if [ ! -s /etc/munge/munge.key ]; then
  mkdir -p /etc/munge
  mungekey --create --keyfile=/etc/munge/munge.key
fi
chown munge:munge /etc/munge/munge.key
chmod 400 /etc/munge/munge.key
if ! pgrep -x munged >/dev/null 2>&1; then
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  runuser -u munge -- /usr/sbin/munged
fi

# slurm.conf for this node.
host=$(hostname -s)
cpus=$(nproc)
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
conf=$(cat <<EOF
# Written by covsim's scripts/start-slurm.sh: a single-node test cluster.
ClusterName=covsim
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
)
changed=0
if [ ! -f /etc/slurm/slurm.conf ] || [ "$(cat /etc/slurm/slurm.conf)" != "$conf" ]; then
  if [ -f /etc/slurm/slurm.conf ] && ! grep -q "covsim's scripts/start-slurm.sh" /etc/slurm/slurm.conf; then
    say "/etc/slurm/slurm.conf exists and was not written by this script; leaving it alone"
  else
    printf '%s\n' "$conf" > /etc/slurm/slurm.conf
    changed=1
  fi
fi

# The daemons.
if ! pgrep -x slurmctld >/dev/null 2>&1; then
  slurmctld
elif [ "$changed" = 1 ]; then
  scontrol reconfigure || true
fi
if ! pgrep -x slurmd >/dev/null 2>&1; then
  slurmd
fi

for _ in $(seq 1 100); do
  state=$(sinfo -h -n "$host" -o %T 2>/dev/null | head -n1 || true)
  case "$state" in
    idle*|mixed*|allocated*|completing*)
      say "node $host is $state ($cpus CPUs)"
      exit 0
      ;;
    down*|drain*)
      scontrol update nodename="$host" state=resume >/dev/null 2>&1 || true
      ;;
  esac
  sleep 0.2
done
say "node $host did not come up (state: ${state:-none}); see /var/log/slurm/"
exit 1
