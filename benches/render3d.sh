#!/usr/bin/env bash
# Times `covsim render RUN --view 3d --frames` over every snapshot of the
# control trial (issue 14: the ~100 snapshots of a run with
# --snapshot-every 125 must render in under 60 s on lavapipe). Makes the run
# first when RUN has no snapshots. Not a test: it prints the numbers.
#
#   benches/render3d.sh [RUN_DIR] [extra render options, e.g. --rays full]
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=${1:-runs/paper-control-snapshots}
shift || true
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
cargo build --release -q
BIN=target/release/covsim
if [ ! -d "$RUN/snapshots" ]; then
  "$BIN" run scenes/paper-control.toml --out "$RUN" --snapshot-every 125 --backend cpu --quiet
fi
n=$(find "$RUN/snapshots" -name 'field_t*.npy' | wc -l)
adapter=$("$BIN" adapters | sed -n 's/^--backend gpu *→ //p')
start=$(date +%s.%N)
"$BIN" render "$RUN" --view 3d --frames "$@" >/dev/null
end=$(date +%s.%N)
awk -v n="$n" -v s="$start" -v e="$end" -v a="$adapter" -v l="$(cut -d' ' -f1-3 /proc/loadavg)" \
  'BEGIN { printf "%d frames in %.1f s (%.2f s per frame) on %s; load average %s\n", n, e - s, (e - s) / n, a, l }'
