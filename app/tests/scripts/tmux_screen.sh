# Helpers of the scripts that drive the TUI under tmux (sourced; `session`
# names the tmux session).
# screen: the pane's text now.
screen() { tmux capture-pane -p -t "$session"; }
# expect TEXT [SECONDS]: wait until the screen shows TEXT (default 20 s).
expect() {
  local text=$1 limit=${2:-20} t=0
  while ! screen | grep -qF -- "$text"; do
    sleep 0.1
    t=$((t + 1))
    if [ "$t" -ge $((limit * 10)) ]; then
      echo "FAIL: the screen never showed: $text" >&2
      screen >&2
      exit 1
    fi
  done
  echo "ok: $text"
}
# absent TEXT: the screen does not show TEXT.
absent() {
  sleep 0.3
  if screen | grep -qF -- "$1"; then
    echo "FAIL: the screen still shows: $1" >&2
    screen >&2
    exit 1
  fi
  echo "ok: gone: $1"
}
# key KEY...: send keys to the TUI.
key() { tmux send-keys -t "$session" "$@"; }
