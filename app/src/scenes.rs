//! The scenes bundled into the binary (`inputs/`), so `spall scenes` and
//! `spall run paper/impact_2d` work from any directory.

/// One bundled scene.
pub struct Bundled {
    /// Path under inputs/.
    pub path: &'static str,
    /// The TOML.
    pub text: &'static str,
}

macro_rules! bundled {
    ($($p:literal),* $(,)?) => {
        &[$(Bundled { path: $p, text: include_str!(concat!("../../inputs/", $p)) }),*]
    };
}

/// Every file under inputs/ (a test checks that none is missing).
pub const SCENES: &[Bundled] = bundled![
    "paper/expanding_ring.toml",
    "paper/impact_2d.toml",
    "paper/impact_3d.toml",
    "paper/impact_rz.toml",
    "paper/tensile_plate.toml",
    "paper/vibrating_plate_2d.toml",
    "paper/vibrating_plate_3d.toml",
    "paper/vibrating_plate_static_amr.toml",
    "verify/impact_ale.toml",
    "verify/noh.toml",
    "verify/noh_3d.toml",
    "verify/piston.toml",
    "verify/sedov.toml",
    "verify/sedov_3d.toml",
    "verify/sod.toml",
    "verify/sod_3d.toml",
    "verify/tension_strip.toml",
];

/// Find a bundled scene by path (`paper/impact_2d.toml`), path without
/// extension, or file stem (`impact_2d`).
pub fn find(name: &str) -> Option<&'static Bundled> {
    let name = name.trim_start_matches("inputs/");
    SCENES.iter().find(|s| {
        s.path == name
            || s.path.strip_suffix(".toml") == Some(name)
            || std::path::Path::new(s.path)
                .file_stem()
                .and_then(|x| x.to_str())
                == Some(name)
    })
}

/// The scene's title from its `[scene]` table.
pub fn title(text: &str) -> String {
    text.lines()
        .find_map(|l| {
            let l = l.trim();
            l.strip_prefix("title")
                .and_then(|r| r.trim_start().strip_prefix('='))
                .map(|r| r.trim().trim_matches('"').to_string())
        })
        .unwrap_or_default()
}

/// Print the list for `spall scenes` (stops quietly when stdout closes, as
/// under `| head`).
pub fn print_list() {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    for s in SCENES {
        if writeln!(out, "{:32} {}", s.path, title(s.text)).is_err() {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_input_file_is_bundled_and_valid() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../inputs");
        let mut files = Vec::new();
        for dir in ["paper", "verify"] {
            for e in std::fs::read_dir(root.join(dir)).expect("inputs dir") {
                let p = e.expect("entry").path();
                if p.extension().is_some_and(|x| x == "toml") {
                    files.push(format!(
                        "{dir}/{}",
                        p.file_name().expect("name").to_string_lossy()
                    ));
                }
            }
        }
        files.sort();
        let bundled: Vec<&str> = SCENES.iter().map(|s| s.path).collect();
        assert_eq!(files, bundled);
        for s in SCENES {
            assert!(!title(s.text).is_empty(), "{} has no title", s.path);
            assert!(
                s.text.starts_with('#'),
                "{} must open with a comment",
                s.path
            );
            let scene = spall_solver::scene::load(s.text, &[])
                .unwrap_or_else(|e| panic!("{} is not valid: {e}", s.path));
            let built = if scene.scene.geometry == spall_solver::kernels::Geometry::ThreeD {
                spall_solver::HexSimulation::from_scene(&scene).map(|_| ())
            } else {
                spall_solver::Simulation::from_scene(&scene).map(|_| ())
            };
            if let Err(e) = built {
                panic!("{} does not build: {e}", s.path);
            }
        }
    }

    #[test]
    fn find_by_stem_and_path() {
        assert!(find("impact_2d").is_some());
        assert!(find("paper/impact_2d").is_some());
        assert!(find("inputs/verify/sod.toml").is_some());
        assert!(find("nope").is_none());
    }
}
