#!/usr/bin/env bash
# Submit a covsim sweep to Slurm as an array job of N shards plus a collect
# job that runs when every shard has ended:
#
#   scripts/slurm-sweep.sh SWEEP.toml DIR [N] [--wait] [-- sbatch options…]
#
# N defaults to 4. Logs go to DIR/slurm/. With --wait, returns when the
# collect job has ended (its exit status is this script's). $COVSIM names
# the covsim binary (default: the one on PATH).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
if [ $# -lt 2 ]; then
  echo "usage: $0 SWEEP.toml DIR [N] [--wait] [-- sbatch options]" >&2
  exit 2
fi
sweep=$(realpath "$1")
dir=$(realpath -m "$2")
shift 2
n=4
wait=()
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --wait) wait=(--wait) ;;
    --) shift; extra=("$@"); break ;;
    *) n=$1 ;;
  esac
  shift
done
covsim=$(command -v "${COVSIM:-covsim}") || { echo "$0: no covsim on PATH (set COVSIM)" >&2; exit 2; }
mkdir -p "$dir/slurm"
array=$(COVSIM="$covsim" sbatch --parsable --export=ALL --array="0-$((n - 1))" \
  --output="$dir/slurm/sweep-%A_%a.out" "${extra[@]}" \
  "$here/slurm/sweep.sbatch" "$sweep" "$dir")
array=${array%%;*}
echo "submitted array job $array ($n shards of $sweep into $dir)"
collect=$(sbatch --parsable "${wait[@]}" --dependency="afterany:$array" --job-name=covsim-collect \
  --output="$dir/slurm/collect-%j.out" "${extra[@]}" \
  --wrap="'$covsim' collect '$dir'")
echo "collect job ${collect%%;*}: $dir/members.csv, $dir/sweep.json, table in $dir/slurm/collect-${collect%%;*}.out"
