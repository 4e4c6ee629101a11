#!/usr/bin/env bash
# Close the TUI's terminal (kill its tmux session) while a run is paused: the
# process must end within seconds (SIGHUP stops the run, which writes its
# outputs) instead of spinning on the closed terminal.
# Usage: tui_hangup.sh SPALL_BINARY SCENE OUT_DIR
set -euo pipefail
bin=$1 scene=$2 out=$3
session="spall-hup-$$"
trap 'tmux kill-session -t "$session" 2>/dev/null || true; pkill -9 -f -- "--out $out" 2>/dev/null || true' EXIT
rm -rf "$out"
tmux new-session -d -s "$session" -x 120 -y 40 \
  "'$bin' run '$scene' --paused --threads 1 --out '$out'"
t=0
until tmux capture-pane -p -t "$session" | grep -qF "status   paused"; do
  sleep 0.1; t=$((t + 1))
  [ "$t" -lt 600 ] || { echo "FAIL: the TUI never showed the paused run" >&2; exit 1; }
done
tmux kill-session -t "$session"
t=0
while pgrep -f -- "--out $out" >/dev/null; do
  sleep 0.1; t=$((t + 1))
  [ "$t" -lt 100 ] || { echo "FAIL: still running 10 s after its terminal closed" >&2; exit 1; }
done
[ -f "$out/summary.json" ] || { echo "FAIL: no summary.json after the hangup" >&2; exit 1; }
echo "ok: ended after the hangup and wrote its outputs"
