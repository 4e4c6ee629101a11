//! The TUI in a real terminal: `tests/scripts/tui_tmux.sh` starts it under tmux
//! on paper/impact_2d.toml, pauses, steps, changes a threshold, toggles
//! advection and AMR, opens the help, quits, and checks the screen each time.

use std::path::Path;
use std::process::Command;

#[test]
fn the_tui_under_tmux_follows_every_key() {
    let have_tmux = Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success());
    if !have_tmux {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install tmux (.ci/run)"
        );
        eprintln!("skipped: tmux is not installed");
        return;
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("spall-tui-{}", std::process::id()));
    let o = Command::new("bash")
        .arg(dir.join("tests/scripts/tui_tmux.sh"))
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
    assert!(log.contains("ok: quit wrote"), "{log}");
}
