#!/usr/bin/env bash
# The end of a run in a real terminal (tmux): a short run completes, its
# final state stays on screen (status finished, the field view and cursor
# still usable, `c` still writes a checkpoint, stepping refused) until `q`.
# Usage: tui_end.sh SPALL_BINARY SCENE OUT_DIR
set -euo pipefail
bin=$1 scene=$2 out=$3
session="spall-end-$$"
trap 'tmux kill-session -t "$session" 2>/dev/null || true' EXIT
rm -rf "$out"
tmux new-session -d -s "$session" -x 120 -y 40 \
  "'$bin' run '$scene' --set time.t_end=2.0 --threads 1 --out '$out'; echo \"EXIT=\$?\"; sleep 60"

# shellcheck source=tmux_screen.sh
. "$(dirname "$0")/tmux_screen.sh"

expect "finished (reached its end time)" 60
# The outputs are written before the final state is held.
test -s "$out/summary.json" || { echo "FAIL: no summary.json while held" >&2; exit 1; }
grep -q '"completed"' "$out/summary.json" || { echo "FAIL: summary not completed" >&2; exit 1; }
sleep 1
screen | grep -qF "EXIT=" && { echo "FAIL: the TUI closed at the end of the run" >&2; exit 1; }
echo "ok: held after the end"
key v
expect "field view: eps_p"
key Up
expect "rho "
key s
expect "refused: the run has ended"
key c
expect "checkpoint written"
ls "$out"/checkpoint_*.h5 >/dev/null 2>&1 || { echo "FAIL: no checkpoint at the end" >&2; exit 1; }
key +
expect "threshold 4.9500e-2"
key g
expect "regridded"
key q
expect "EXIT=0" 30
echo "ok: left the final state with q"
