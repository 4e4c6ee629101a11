//! The TUI in a real terminal: `tests/scripts/tui_tmux.sh` starts it under tmux
//! on paper/impact_2d.toml, pauses, steps, changes a threshold, toggles
//! advection and AMR, opens the help, quits, and checks the screen each time;
//! `tests/scripts/tui_hangup.sh` closes the terminal under a paused run;
//! `tests/scripts/tui_end.sh` runs a short scene to its end and looks at
//! the final state, which stays on screen until `q`.

use std::path::Path;
use std::process::Command;

/// Whether tmux can run here (CI must install it).
fn have_tmux() -> bool {
    let have = Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success());
    if !have {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install tmux (.ci/run)"
        );
        eprintln!("skipped: tmux is not installed");
    }
    have
}

/// Run `tests/scripts/SCRIPT` on the impact scene with a fresh output folder
/// and require it to succeed and print `done`.
fn run_script(script: &str, out_prefix: &str, done: &str) {
    if !have_tmux() {
        return;
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("{out_prefix}-{}", std::process::id()));
    let o = Command::new("bash")
        .arg(dir.join("tests/scripts").join(script))
        .arg(env!("CARGO_BIN_EXE_spall"))
        .arg(dir.join("../inputs/paper/impact_2d.toml"))
        .arg(&out)
        .output()
        .expect("bash runs");
    let log = format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{log}");
    assert!(log.contains(done), "{log}");
}

#[test]
fn the_tui_leaves_when_its_terminal_closes() {
    run_script("tui_hangup.sh", "spall-hup", "ok: ended after the hangup");
}

#[test]
fn the_tui_under_tmux_follows_every_key() {
    run_script("tui_tmux.sh", "spall-tui", "ok: quit wrote");
}

#[test]
fn the_tui_keeps_the_final_state_until_q() {
    run_script("tui_end.sh", "spall-end", "ok: left the final state with q");
}
