#!/usr/bin/env bash
# Drive the TUI in a real terminal (tmux): start a real scene paused, step,
# change a threshold, toggle advection and AMR, cycle the field view and read
# the cell under the cursor, open the help, resume, pause, quit — and check
# the screen after each key.
# Usage: tui_tmux.sh SPALL_BINARY SCENE OUT_DIR
set -euo pipefail
bin=$1 scene=$2 out=$3
session="spall-tui-$$"
trap 'tmux kill-session -t "$session" 2>/dev/null || true' EXIT
rm -rf "$out"
tmux new-session -d -s "$session" -x 120 -y 40 \
  "'$bin' run '$scene' --paused --threads 1 --out '$out'; echo \"EXIT=\$?\"; sleep 60"

# shellcheck source=tmux_screen.sh
. "$(dirname "$0")/tmux_screen.sh"

expect "status   paused" 60
expect "cycle    0"
expect "levels   3  (AMR regrid on)"
expect "> 0: internal_energy"
expect "threshold 4.5000e-2"
key s
expect "cycle    1"
key s
expect "cycle    2"
sleep 0.5
screen | grep -qF "cycle    2" || { echo "FAIL: a paused run moved on" >&2; exit 1; }
key +
expect "threshold 4.9500e-2"
key -
expect "threshold 4.4550e-2"
key a
expect "refused: this run has no ALE"
key r
expect "(AMR regrid off)"
key r
expect "(AMR regrid on)"
key g
expect "regridded"
key c
expect "checkpoint written"
test -s "$out/checkpoint_2.h5" || { echo "FAIL: no checkpoint_2.h5" >&2; exit 1; }
key v
expect "field view: eps_p"
key Down
expect "C[0:internal_energy]"
expect "rho "
key S-Left
key z
expect "field view: eps_p"
key 0
for k in v v v v; do key "$k"; done
expect "field view: indicator 0 (internal_energy, threshold 0.04455)"
key v
expect "field view: levels"
key '?'
expect "write a checkpoint now"
key Escape
absent "write a checkpoint now"
key Space
expect "status   running"
key Space
expect "status   paused"
key q
expect "EXIT=130" 60
test -s "$out/summary.json" || { echo "FAIL: no summary.json" >&2; exit 1; }
grep -q '"stopped by the user' "$out/summary.json" || { echo "FAIL: summary does not say it was stopped" >&2; exit 1; }
echo "ok: quit wrote $out/summary.json"
