//! 3D scenes (`geometry = "3d"`) end to end through the scene layer: the
//! bundled Sod tube along z gives the 2D strip's answer to round-off with
//! no transverse motion; an elastic–plastic piston driven from a high face
//! (the table's sign: velocity along +axis) mirrors the 2D piston driven
//! from x−; gripped ends and a shear drive on a plane-strain strip are the
//! 2D ones; a copper flyer striking an aluminium target (two materials)
//! along z is the 2D impact; a restored run continues bit-identically; what a 3D scene
//! cannot ask for yet is refused naming the key; a numerical failure names
//! the cell and keeps the last good state.

use spall_solver::diagnostics::CellRecord;
use spall_solver::diagnostics::hex::CellRecord3;
use spall_solver::scene::load;
use spall_solver::{HexSimulation, Simulation, SolverError};
use spall_tests::{build, scene_text};

fn hex(text: &str, sets: &[&str]) -> HexSimulation {
    let o: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    HexSimulation::from_text(text, &o).unwrap_or_else(|e| panic!("{e}"))
}

fn run_hex(sim: &mut HexSimulation) {
    while !sim.finished() {
        sim.step()
            .unwrap_or_else(|e| panic!("t = {}: {e}", sim.time()));
    }
}

fn run_2d(sim: &mut Simulation) {
    while !sim.finished() {
        sim.step()
            .unwrap_or_else(|e| panic!("t = {}: {e}", sim.time()));
    }
}

/// Largest |a − b| / max|b| over paired values.
fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// Density, pressure and εp of 3D cell k against 2D cell `of(k)`: the
/// largest difference of each over the 2D range ([`rel_diff`]).
fn field_diffs(c3: &[CellRecord3], c2: &[CellRecord], of: impl Fn(usize) -> usize) -> [f64; 3] {
    let pairs: Vec<([f64; 3], [f64; 3])> = (0..c3.len())
        .map(|k| {
            let (x, y) = (&c3[k], &c2[of(k)]);
            ([x.rho, x.p, x.eps_p], [y.rho, y.p, y.eps_p])
        })
        .collect();
    std::array::from_fn(|f| {
        let (a, b): (Vec<f64>, Vec<f64>) = pairs.iter().map(|(x, y)| (x[f], y[f])).unzip();
        rel_diff(&a, &b)
    })
}

#[test]
fn the_sod_3d_scene_is_the_2d_strip_along_z() {
    let mut s3 = hex(&scene_text("verify/sod_3d.toml"), &[]);
    let mut s2 = build("verify/sod.toml", &[]);
    run_hex(&mut s3);
    run_2d(&mut s2);
    assert_eq!(s3.cycle(), s2.cycle(), "the same step sequence");
    assert!((s3.time() - s2.time()).abs() < 1e-15);
    let (c3, c2) = (s3.cell_records(), s2.cell_records());
    assert_eq!(c3.len(), 200);
    // Cells of the 3D scene are stored x fastest, z slowest: cell k is the
    // 2D strip's cell i = k.
    for (a, b) in c3.iter().zip(&c2) {
        assert_eq!(a.ijk[2], b.i);
    }
    let [dr, dp, _] = field_diffs(&c3, &c2, |k| k);
    let (z3, x2): (Vec<f64>, Vec<f64>) = c3
        .iter()
        .zip(&c2)
        .map(|(a, b)| (a.centroid[2], b.x))
        .unzip();
    let dz = rel_diff(&z3, &x2);
    println!("sod_3d vs sod (2D): density {dr:.2e}, pressure {dp:.2e}, position {dz:.2e}");
    // Measured 7.6e-14 (density), 6.6e-14 (pressure), 5.9e-14 (position).
    assert!(
        dr < 1e-13 && dp < 1e-13 && dz < 1e-13,
        "{dr:e} {dp:e} {dz:e}"
    );
    // No transverse motion: x and y velocities exactly zero, nodes on the
    // side walls.
    for n in s3.node_records() {
        assert_eq!([n.u[0], n.u[1]], [0.0, 0.0], "node {:?}", n.ijk);
        assert!(n.x[0] == 0.0 || n.x[0] == 0.01);
        assert!(n.x[1] == 0.0 || n.x[1] == 0.01);
    }
    // Closed by walls: energy to round-off, mass exact.
    let audit = s3.energy_audit();
    assert!(audit.relative_error < 1e-13, "{audit:?}");
    let (m0, m1) = s3.masses();
    assert_eq!(m0, m1);
    // The probe reads the cell whose centre is nearest (0.005, 0.005, 0.5).
    assert_eq!(
        s3.probe_columns(),
        [
            "diaphragm.p",
            "diaphragm.rho",
            "diaphragm.eps_p",
            "diaphragm.damage"
        ]
    );
    let v = s3.probe_values();
    let at = c3
        .iter()
        .min_by(|a, b| {
            let d = |c: &CellRecord3| (c.ijk[2] as f64 + 0.5) * 0.005 - 0.5;
            d(a).abs().total_cmp(&d(b).abs())
        })
        .unwrap();
    assert_eq!(at.ijk[2], 99);
    assert_eq!([v[0], v[1]], [at.p, at.rho]);
}

/// The elastic–plastic piston of `verify/piston.toml` in 3D along z,
/// driven from z+ into the block: the table gives the velocity along +z,
/// so the face moves at −0.002.
const PISTON_3D: &str = r#"
[scene]
title = "piston from z+"
geometry = "3d"
[time]
t_end = 50.0
[[material]]
name = "copper"
rho0 = 8.93
eos = { kind = "mie_gruneisen", c0 = 0.394, s = 1.489, gamma0 = 2.02 }
strength = { kind = "perfect_plastic", g = 0.45, y0 = 0.0009 }
[mesh]
kind = "box"
lo = [0.0, 0.0, 0.0]
hi = [0.1, 0.1, 100.0]
cells = [1, 1, 1000]
[[region]]
material = "copper"
[[boundary]]
side = "z+"
kind = "velocity"
component = "z"
table = [[0.0, -0.002]]
[[boundary]]
side = "x-"
kind = "wall"
[[boundary]]
side = "x+"
kind = "wall"
[[boundary]]
side = "y-"
kind = "wall"
[[boundary]]
side = "y+"
kind = "wall"
[output]
[[output.probe]]
name = "face"
node = [0.0, 0.0, 100.0]
"#;

#[test]
fn a_piston_on_a_high_face_mirrors_the_2d_piston() {
    let mut s3 = hex(PISTON_3D, &[]);
    let mut s2 = build("verify/piston.toml", &["time.t_end=50.0"]);
    run_hex(&mut s3);
    run_2d(&mut s2);
    assert_eq!(s3.cycle(), s2.cycle());
    let (c3, c2) = (s3.cell_records(), s2.cell_records());
    // 3D cell k is the 2D cell 999 − k.
    assert_eq!((c3.len(), c2.len()), (1000, 1000));
    let [dr, dp, de] = field_diffs(&c3, &c2, |k| 999 - k);
    println!("piston from z+ vs x- (2D): density {dr:.2e}, pressure {dp:.2e}, eps_p {de:.2e}");
    // Measured 7.0e-12 (density), 1.4e-9 (pressure), 7.4e-10 (εp): the
    // mirrored block's positions sit near z = 100, where a coordinate's last
    // bit is 100 times coarser than near the 2D piston's x = 0 (the x−
    // piston of verify_hex.rs agrees to 5e-13 in density); the stiff EOS
    // amplifies the density's round-off about 200-fold in the pressure.
    // docs/verification.md: 7.0e-12, 1.4e-9, 7.4e-10.
    assert!(
        dr < 8e-12 && dp < 1.5e-9 && de < 8e-10,
        "{dr:e} {dp:e} {de:e}"
    );
    // The face node moved by −0.002 × 50 along z.
    let v = s3.probe_values();
    assert!((v[2] - (100.0 - 0.1)).abs() < 1e-11, "face z = {}", v[2]);
    assert_eq!(v[5], -0.002);
    // The work of the piston is tallied: the audit closes.
    let audit = s3.energy_audit();
    assert!(audit.boundary_work > 0.0);
    assert!(audit.relative_error < 1e-11, "{audit:?}");
}

/// The key a scene error names.
fn refused_key(text: &str, sets: &[&str]) -> String {
    let o: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    match load(text, &o) {
        Err(SolverError::Scene(issue)) => issue.key,
        Err(e) => panic!("not a scene error: {e}"),
        Ok(s) => match HexSimulation::from_scene(&s) {
            Err(SolverError::Scene(issue)) => issue.key,
            other => panic!("accepted: {sets:?} {:?}", other.map(|_| ())),
        },
    }
}

fn eulerian_on() -> [&'static str; 2] {
    ["ale.enabled=true", "ale.mode='eulerian'"]
}

#[test]
fn what_a_3d_scene_cannot_ask_for_yet_is_refused_by_key() {
    let sod = scene_text("verify/sod_3d.toml");
    // 3D AMR is static boxes, on one level of ALE, without checkpoints.
    assert_eq!(refused_key(&sod, &["amr.max_levels=2"]), "amr.static");
    let patch = "amr.static=[{level=1, box={lo=[0.0, 0.0, 0.4], hi=[0.01, 0.01, 0.6]}}]";
    assert_eq!(
        refused_key(
            &sod,
            &[
                "amr.max_levels=2",
                patch,
                "amr.indicator=[{field='density', threshold=0.1}]"
            ]
        ),
        "amr.indicator"
    );
    assert_eq!(
        refused_key(
            &sod,
            &[
                "amr.max_levels=2",
                patch,
                eulerian_on()[0],
                eulerian_on()[1]
            ]
        ),
        "ale.enabled"
    );
    assert_eq!(
        refused_key(
            &sod,
            &["amr.max_levels=2", patch, "output.checkpoint_every=10.0"]
        ),
        "output.checkpoint_every"
    );
    assert_eq!(
        refused_key(&sod, &["amr.max_levels=3", patch]),
        "amr.static"
    );
    // 3D ALE is the Eulerian remap between walls, velocity and fixed faces.
    assert_eq!(refused_key(&sod, &["ale.enabled=true"]), "ale.mode");
    let eulerian = ["ale.enabled=true", "ale.mode='eulerian'"];
    assert_eq!(
        refused_key(&sod, &[eulerian[0], eulerian[1], "ale.distortion=0.5"]),
        "ale.distortion"
    );
    assert_eq!(
        refused_key(&sod, &[eulerian[0], eulerian[1], "boundary[5].kind='free'"]),
        "boundary[5].kind"
    );
    let open = sod.replace("[[boundary]]\nside = \"z+\"\nkind = \"wall\"\n", "");
    assert_eq!(refused_key(&open, &eulerian), "boundary");
    assert_eq!(refused_key(&sod, &["mesh.cells=[1,1]"]), "mesh.cells");
    assert_eq!(
        refused_key(&sod, &["region[0].velocity=[0.0,1.0]"]),
        "region[0].velocity"
    );
    let circle = sod.replace(
        "where = { box = { lo = [0.0, 0.0, 0.5], hi = [0.01, 0.01, 1.0] } }",
        "where = { circle = { center = [0.0, 0.0, 0.5], radius = 0.1 } }",
    );
    assert_eq!(refused_key(&circle, &[]), "region[1].where.circle");
    // A cell no region covers is named.
    let gap = sod.replace(
        "[[region]]                       # left state everywhere ...\nmaterial = \"gas\"",
        "[[region]]\nmaterial = \"gas\"\nwhere = { box = { lo = [0.0, 0.0, 0.0], hi = [0.01, 0.01, 0.25] } }",
    );
    assert_eq!(refused_key(&gap, &[]), "region");
    // z sides belong to 3D scenes only.
    let sod2 = scene_text("verify/sod.toml").replace("side = \"y+\"", "side = \"z+\"");
    assert_eq!(refused_key(&sod2, &[]), "boundary[3].side");
    // And the 2D build refuses a 3D scene rather than misreading it.
    let s = load(&sod, &[]).unwrap();
    assert!(matches!(
        Simulation::from_scene(&s),
        Err(SolverError::Scene(i)) if i.key == "scene.geometry"
    ));
}

#[test]
fn a_collapsing_step_names_the_cell_and_keeps_the_last_good_state() {
    // A floor above the first step (2.1e-4 us, a tenth of the stable step
    // of the 0.005 cm cells) and below the validation's bound for it
    // (4.2e-4 us, from the longest cell side, 0.01 cm): the scene is valid
    // and the run stops at its first step, naming the cell.
    let mut sim = hex(&scene_text("verify/sod_3d.toml"), &["time.dt_min=3e-4"]);
    let before = sim.cell_records();
    let e = sim.step().expect_err("dt below dt_min");
    assert!(e.is_numerical());
    let text = e.to_string();
    assert!(
        text.contains("time step collapsed") && text.contains("cell (0, 0, "),
        "{text}"
    );
    assert_eq!(sim.cycle(), 0);
    assert_eq!(sim.cell_records(), before);
}

/// A 3D run restored from its state continues bit-identically: an
/// elastic–plastic block with damage, a velocity table and a node load,
/// stopped after 25 steps and restored into a freshly built run, holds the
/// same bits after 25 more as the run that never stopped.
/// [`PISTON_3D`] on a 3 × 4 × 40 box with Johnson–Cook failure and a
/// scattered failure strain, a ramped piston and a node load.
fn failing_piston() -> String {
    PISTON_3D
        .replace("cells = [1, 1, 1000]", "cells = [3, 4, 40]")
        .replace("hi = [0.1, 0.1, 100.0]", "hi = [0.3, 0.4, 4.0]")
        .replace(
            "strength = { kind = \"perfect_plastic\", g = 0.45, y0 = 0.0009 }",
            "strength = { kind = \"perfect_plastic\", g = 0.45, y0 = 0.0009 }\n\
             failure = { kind = \"johnson_cook\", d1 = 0.05, d2 = 0.0, d3 = 0.0, d4 = 0.0, d5 = 0.0, eps_dot0 = 1.0, \
             scatter = { kind = \"uniform\", width = 0.3, seed = 7 } }",
        )
        .replace("table = [[0.0, -0.002]]", "table = [[0.0, 0.0], [2.0, -0.05]]")
        .replace(
            "[output]",
            "[[load]]\nkind = \"node_velocity\"\nnode = [0.3, 0.4, 2.0]\nvelocity = [0.01, 0.0, 0.0]\nuntil = 1.0\n\n[output]",
        )
}

#[test]
fn a_restored_3d_run_continues_bit_identically() {
    let scene = failing_piston();
    let mut whole = hex(&scene, &[]);
    for _ in 0..25 {
        whole.step().expect("step");
    }
    let state = whole.run_state();
    for _ in 0..25 {
        whole.step().expect("step");
    }
    let s = load(&scene, &[]).expect("scene");
    let mut again = HexSimulation::restore_scene(&s, &state).expect("restore");
    assert_eq!(again.run_state(), state);
    for _ in 0..25 {
        again.step().expect("step");
    }
    let (a, b) = (whole.run_state(), again.run_state());
    assert!(
        a.stress.iter().flatten().any(|&x| x != 0.0),
        "the block yields"
    );
    // The first value that differs, by array and storage index.
    let first_difference = |a: &spall_solver::checkpoint::HexState,
                            b: &spall_solver::checkpoint::HexState|
     -> Option<String> {
        let groups = [
            ("node", &a.node, &b.node),
            ("cell", &a.cell, &b.cell),
            ("stress", &a.stress, &b.stress),
        ];
        for (what, xa, xb) in groups {
            for (n, (va, vb)) in xa.iter().zip(xb.iter()).enumerate() {
                if let Some(i) = (0..va.len()).find(|&i| va[i].to_bits() != vb[i].to_bits()) {
                    return Some(format!(
                        "{what} array {n}, index {i}: {} vs {}",
                        va[i], vb[i]
                    ));
                }
            }
        }
        None
    };
    assert_eq!(first_difference(&a, &b), None);
    assert_eq!(a, b);
    assert_eq!(whole.energy_audit(), again.energy_audit());
    // A state of another block is refused, naming the shapes.
    let other = load(
        &scene.replace("cells = [3, 4, 40]", "cells = [3, 4, 41]"),
        &[],
    )
    .expect("scene");
    let e = HexSimulation::restore_scene(&other, &state).expect_err("another block");
    assert!(e.to_string().contains("[3, 4, 40]"), "{e}");
}

/// A 2D scene of a copper strip and its 3D twin one cell thick between
/// walls at z− and z+ (plane strain): `{bc}` holds the boundary tables,
/// `{lo}`/`{hi}`/`{cells}` the mesh's third components. The steps are fixed
/// (`dt_max` below the stable step) and the hourglass filter is off: for a
/// deformation in the x–y plane the 3D filter's modes and coefficient
/// (κρcV^{2/3}/8) and the step length V/|S|max are the 3D definitions, not
/// the quadrilateral's, and differ from 2D at the level of 1e-2 in εp
/// (measured); everything else, the boundary conditions under test among
/// it, then agrees to round-off.
const STRIP: &str = r#"
[scene]
title = "strip"
geometry = "{geometry}"
[time]
t_end = 20.0
dt_initial = 0.02
dt_max = 0.02
[[material]]
name = "copper"
rho0 = 8.93
eos = { kind = "mie_gruneisen", c0 = 0.394, s = 1.489, gamma0 = 2.02 }
strength = { kind = "power_law", g = 0.477, a = 0.0012, b = 0.01, c = 0.3 }
[mesh]
kind = "box"
lo = [0.0, 0.0{lo}]
hi = [2.0, 0.2{hi}]
cells = [40, 4{cells}]
[[region]]
material = "copper"
{bc}
[hourglass]
kappa = 0.0
"#;

/// The 2D and 3D strips of [`STRIP`] with boundaries `bc`, run to the end:
/// the largest relative difference of their cells' density, pressure and
/// εp.
fn strip_2d_vs_3d(bc: &str) -> [f64; 3] {
    let two = STRIP
        .replace("{geometry}", "planar")
        .replace("{lo}", "")
        .replace("{hi}", "")
        .replace("{cells}", "")
        .replace("{bc}", bc);
    let walls = "[[boundary]]\nside = \"z-\"\nkind = \"wall\"\n[[boundary]]\nside = \"z+\"\nkind = \"wall\"\n";
    let three = STRIP
        .replace("{geometry}", "3d")
        .replace("{lo}", ", 0.0")
        .replace("{hi}", ", 0.05")
        .replace("{cells}", ", 1")
        .replace("{bc}", &format!("{bc}{walls}"));
    let mut s2 = Simulation::from_text(&two, &[]).unwrap_or_else(|e| panic!("2D: {e}"));
    let mut s3 = hex(&three, &[]);
    run_2d(&mut s2);
    run_hex(&mut s3);
    assert_eq!(s2.cycle(), s3.cycle(), "the same steps");
    let (c2, c3) = (s2.cell_records(), s3.cell_records());
    assert_eq!(c2.len(), c3.len());
    for (a, b) in c2.iter().zip(&c3) {
        assert_eq!([a.i, a.j], [b.ijk[0], b.ijk[1]]);
    }
    let out = field_diffs(&c3, &c2, |k| k);
    assert!(c3.iter().any(|c| c.eps_p > 0.0), "the strip yields");
    let audit = s3.energy_audit();
    assert!(
        audit.boundary_work > 0.0 && audit.relative_error < 1e-11,
        "{audit:?}"
    );
    out
}

#[test]
fn a_gripped_3d_strip_is_the_2d_gripped_strip() {
    // Both ends pulled apart along x and held in y (and z): the grips.
    let bc = r#"
[[boundary]]
side = "x-"
kind = "velocity"
component = "x"
table = [[0.0, 0.0], [5.0, -0.005]]
grip = true
[[boundary]]
side = "x+"
kind = "velocity"
component = "x"
table = [[0.0, 0.0], [5.0, 0.005]]
grip = true
"#;
    let d = strip_2d_vs_3d(bc);
    println!(
        "gripped strip 3D vs 2D: rho {:.2e}, p {:.2e}, eps_p {:.2e}",
        d[0], d[1], d[2]
    );
    // Measured 2.1e-14, 2.7e-11, 2.0e-13.
    // docs/verification.md: ρ 2.1e-14 / 1.3e-14, p 2.7e-11 / 2.2e-11, εp
    // 2.0e-13 / 1.7e-13 (gripped / sheared).
    assert!(d[0] < 3e-14 && d[1] < 3e-11 && d[2] < 3e-13, "{d:?}");
}

#[test]
fn a_shear_drive_on_a_3d_face_is_the_2d_shear_drive() {
    // The bottom clamped, the top dragged along x: a tangential drive.
    let bc = r#"
[[boundary]]
side = "y-"
kind = "fixed"
[[boundary]]
side = "y+"
kind = "velocity"
component = "x"
table = [[0.0, 0.0], [10.0, 0.004]]
"#;
    let d = strip_2d_vs_3d(bc);
    println!(
        "sheared strip 3D vs 2D: rho {:.2e}, p {:.2e}, eps_p {:.2e}",
        d[0], d[1], d[2]
    );
    // Measured 1.3e-14, 2.2e-11, 1.7e-13.
    // docs/verification.md: ρ 2.1e-14 / 1.3e-14, p 2.7e-11 / 2.2e-11, εp
    // 2.0e-13 / 1.7e-13 (gripped / sheared).
    assert!(d[0] < 3e-14 && d[1] < 3e-11 && d[2] < 3e-13, "{d:?}");
}

/// A copper flyer (x < 2, moving at 200 m/s) striking an aluminium target
/// at rest, along x in 2D (`{mesh}`, `{walls}` fill in the geometry).
const FLYER: &str = r#"
[scene]
title = "flyer"
geometry = "{geometry}"
[time]
t_end = 6.0
[[material]]
name = "copper"
rho0 = 8.93
eos = { kind = "mie_gruneisen", c0 = 0.394, s = 1.489, gamma0 = 2.02 }
strength = { kind = "perfect_plastic", g = 0.45, y0 = 0.0009 }
[[material]]
name = "aluminium"
rho0 = 2.74
eos = { kind = "linear", k = 0.76 }
strength = { kind = "power_law", g = 0.248, a = 0.0046, b = 0.008, c = 0.1 }
{mesh}
[[region]]
material = "aluminium"
[[region]]
material = "copper"
{flyer}
{walls}
"#;

#[test]
fn a_two_material_impact_along_z_is_the_2d_impact() {
    let two = FLYER
        .replace("{geometry}", "planar")
        .replace(
            "{mesh}",
            "[mesh]\nkind = \"box\"\nlo = [0.0, 0.0]\nhi = [10.0, 0.05]\ncells = [200, 1]",
        )
        .replace(
            "{flyer}",
            "where = { box = { lo = [0.0, 0.0], hi = [2.0, 0.05] } }\nvelocity = [0.02, 0.0]",
        )
        .replace(
            "{walls}",
            "[[boundary]]\nside = \"y-\"\nkind = \"wall\"\n[[boundary]]\nside = \"y+\"\nkind = \"wall\"",
        );
    let mut walls = String::new();
    for side in ["x-", "x+", "y-", "y+"] {
        walls += &format!("[[boundary]]\nside = \"{side}\"\nkind = \"wall\"\n");
    }
    let three = FLYER
        .replace("{geometry}", "3d")
        .replace(
            "{mesh}",
            "[mesh]\nkind = \"box\"\nlo = [0.0, 0.0, 0.0]\nhi = [0.05, 0.05, 10.0]\ncells = [1, 1, 200]",
        )
        .replace(
            "{flyer}",
            "where = { box = { lo = [0.0, 0.0, 0.0], hi = [0.05, 0.05, 2.0] } }\nvelocity = [0.0, 0.0, 0.02]",
        )
        .replace("{walls}", &walls);
    let mut s2 = Simulation::from_text(&two, &[]).unwrap_or_else(|e| panic!("2D: {e}"));
    let mut s3 = hex(&three, &[]);
    run_2d(&mut s2);
    run_hex(&mut s3);
    assert_eq!(s2.cycle(), s3.cycle(), "the same steps");
    let (c2, c3) = (s2.cell_records(), s3.cell_records());
    assert_eq!((c3.len(), c2.len()), (200, 200));
    let [dr, dp, de] = field_diffs(&c3, &c2, |k| k);
    println!("two-material impact 3D vs 2D: rho {dr:.2e}, p {dp:.2e}, eps_p {de:.2e}");
    // Both materials yield, and the interface carries the copper density on
    // one side and aluminium's on the other.
    assert!(c3[..40].iter().any(|c| c.eps_p > 0.0) && c3[40..].iter().any(|c| c.eps_p > 0.0));
    assert!(
        c3[39].rho > 8.0 && c3[40].rho < 3.0,
        "{} {}",
        c3[39].rho,
        c3[40].rho
    );
    // Measured 4.3e-12, 5.0e-10, 1.9e-10: round-off, amplified by the stiff
    // equations of state as in the piston above.
    assert!(
        dr < 5e-12 && dp < 6e-10 && de < 2e-10,
        "{dr:e} {dp:e} {de:e}"
    );
    let audit = s3.energy_audit();
    assert!(audit.relative_error < 1e-12, "{audit:?}");
}

/// A run continued to a later end time: the state written at the end of a
/// run to 0.1 (its last steps fitted to 0.1, the next one zero) restored
/// into the scene run to 0.2 takes its next step from the stable limit and
/// the growth factor, and runs to the new end with its audit intact.
#[test]
fn a_3d_run_continued_to_a_later_end_refits_its_next_step() {
    let text = scene_text("verify/noh_3d.toml");
    let sets = |t_end: &str| {
        vec![
            "mesh.cells=[5,5,5]".to_string(),
            format!("time.t_end={t_end}"),
        ]
    };
    let mut first = HexSimulation::from_text(&text, &sets("0.1")).expect("noh");
    run_hex(&mut first);
    let state = first.run_state();
    assert!(
        first.reached_end() && state.dt_next == 0.0,
        "{}",
        state.dt_next
    );
    let later = load(&text, &sets("0.2")).expect("scene");
    let mut more = HexSimulation::restore_scene(&later, &state).expect("restore");
    let dt = more.dt_next();
    assert!(
        dt > 0.0 && dt <= 1.1 * state.dt_last && dt <= state.limit.0,
        "{dt}"
    );
    run_hex(&mut more);
    assert!(more.reached_end() && more.cycle() > state.cycle);
    let audit = more.energy_audit();
    assert!(audit.relative_error < 1e-12, "{audit:?}");
}

/// The fields of a 3D state as bits, without the boundary work (a sum over
/// blocks, the same to round-off only).
fn state_bits(s: &spall_solver::checkpoint::HexState) -> Vec<u64> {
    s.node
        .iter()
        .chain(&s.cell)
        .chain(&s.stress)
        .flatten()
        .chain([&s.t, &s.dt_last, &s.dt_next, &s.limit.0])
        .map(|x| x.to_bits())
        .collect()
}

/// `cycles` steps of `scene` with `sets`: its cells, nodes, probe values
/// and state at the end, and the energy audit's error.
fn blocked_run(
    scene: &str,
    sets: &[&str],
    cycles: usize,
) -> (
    HexSimulation,
    Vec<CellRecord3>,
    Vec<spall_solver::diagnostics::hex::NodeRecord3>,
    Vec<f64>,
) {
    let mut sim = hex(scene, sets);
    for _ in 0..cycles {
        sim.step().unwrap_or_else(|e| panic!("{sets:?}: {e}"));
    }
    let (c, n, p) = (sim.cell_records(), sim.node_records(), sim.probe_values());
    (sim, c, n, p)
}

#[test]
fn a_3d_scene_cut_into_blocks_holds_the_fields_of_one_block_bit_for_bit() {
    // The failing piston (failure with scatter, a ramped table, a node
    // load, a probe) in 28 blocks, some one cell thick; the two-material
    // 3D impact in blocks of at most 4 cells a side.
    let piston = failing_piston();
    let impact = scene_text("paper/impact_3d.toml");
    for (scene, cut, cycles) in [
        (piston.as_str(), "mesh.max_patch=3", 60),
        (impact.as_str(), "mesh.max_patch=4", 40),
    ] {
        let (one, c1, n1, p1) = blocked_run(scene, &[], cycles);
        let (many, c2, n2, p2) = blocked_run(scene, &[cut], cycles);
        assert_eq!(one.level().blocks.len(), 1);
        assert!(
            many.level().blocks.len() > 20,
            "{}",
            many.level().blocks.len()
        );
        assert!(c1 == c2, "{cut}: cells.csv differs");
        assert!(n1 == n2, "{cut}: nodes.csv differs");
        assert_eq!(
            p1.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            p2.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(one.fragments(), many.fragments());
        assert_eq!(one.maxima(), many.maxima());
        let (s1, s2) = (one.run_state(), many.run_state());
        assert!(
            state_bits(&s1) == state_bits(&s2),
            "{cut}: the state differs"
        );
        // Sums over blocks agree to round-off.
        let (a1, a2) = (one.energy_audit(), many.energy_audit());
        let e = (a1.now.total() - a2.now.total()).abs() / a1.now.total().abs();
        assert!(e < 1e-14, "{cut}: energy {e:e}");
        let w = (s1.boundary_work - s2.boundary_work).abs();
        assert!(w <= 1e-14 * a1.now.total().abs(), "{cut}: work {w:e}");
        // A checkpoint continues on another cut: one block's state in
        // blocks, and the blocks' in one block.
        let s = load(scene, &[cut.to_string()]).expect("scene");
        let mut cont = HexSimulation::restore_scene(&s, &s1).expect("restore in blocks");
        let mut more = one;
        for _ in 0..10 {
            cont.step().expect("step");
            more.step().expect("step");
        }
        assert!(state_bits(&cont.run_state()) == state_bits(&more.run_state()));
        let back = HexSimulation::restore_scene(&load(scene, &[]).expect("scene"), &s2)
            .expect("restore in one block");
        assert!(state_bits(&back.run_state()) == state_bits(&s2));
    }
    let s = failing_piston();
    let (sim, ..) = blocked_run(&s, &[], 60);
    assert!(
        sim.maxima().failed_cells > 0,
        "the piston's run fails cells"
    );
}

/// The L1 density error of a 3D Sod run along z against the exact
/// solution.
fn sod_l1(sim: &HexSimulation) -> f64 {
    let ex = spall_tests::exact::riemann::RiemannSolution::solve(
        spall_tests::exact::riemann::Primitive::new(1.0, 0.0, 1.0),
        spall_tests::exact::riemann::Primitive::new(0.125, 0.0, 0.1),
        1.4,
    );
    let cells = sim.cell_records();
    let h = 1.0 / cells.len() as f64;
    cells
        .iter()
        .map(|c| (c.rho - ex.sample((c.centroid[2] - 0.5) / 0.25).rho).abs() * h)
        .sum()
}

#[test]
fn the_3d_eulerian_sod_scene_converges_and_is_the_same_in_blocks_and_after_a_restart() {
    let sod = scene_text("verify/sod_3d.toml");
    let eulerian = ["ale.enabled=true", "ale.mode='eulerian'"];
    // The L1 errors of the 2D Eulerian runs (tests/tests/verify_ale.rs:
    // 5.33e-3, 2.85e-3, 1.56e-3), which the 3D tube matches to round-off.
    for (n, want) in [(100, 5.33e-3), (200, 2.85e-3), (400, 1.56e-3)] {
        let cells = format!("mesh.cells=[1,1,{n}]");
        let mut sim = hex(&sod, &[eulerian[0], eulerian[1], &cells]);
        run_hex(&mut sim);
        let err = sod_l1(&sim);
        let ale = *sim.ale().expect("a remapping run");
        println!(
            "3D Eulerian Sod N = {n}: L1(rho) {err:.4e}, {} cycles, {} remaps, KE dissipated {:.3e}",
            sim.cycle(),
            ale.remaps,
            ale.kinetic_dissipated
        );
        assert_eq!(ale.remaps, sim.cycle(), "one remap per cycle");
        assert!(ale.kinetic_dissipated > 0.0);
        spall_tests::assert_figure(&format!("3D Eulerian L1(rho), N = {n}"), err, want, 5e-3);
        let (m0, m1) = sim.masses();
        assert!(((m1 - m0) / m0).abs() < 1e-14, "mass {m0} → {m1}");
        let audit = sim.energy_audit();
        assert!(audit.relative_error < 1e-13, "{audit:?}");
        // The mesh is where it started.
        for c in sim.cell_records() {
            let want = (c.ijk[2] as f64 + 0.5) / n as f64;
            let z = c.centroid[2];
            assert!((z - want).abs() < 1e-14, "cell {:?} at {z}", c.ijk);
        }
    }
    // In blocks of 16 (7 of them) the same bits as one block, and a
    // checkpoint taken half-way continues bit-identically on another cut
    // (the remap count, which orders the sweeps, comes with it).
    let sets = [eulerian[0], eulerian[1], "mesh.cells=[1,1,100]"];
    let (one, c1, n1, _) = blocked_run(&sod, &sets, 60);
    let cut = [sets[0], sets[1], sets[2], "mesh.max_patch=16"];
    let (many, c2, n2, _) = blocked_run(&sod, &cut, 60);
    assert_eq!(many.level().blocks.len(), 7);
    assert!(
        c1 == c2 && n1 == n2,
        "cells.csv or nodes.csv differ in blocks"
    );
    assert!(state_bits(&one.run_state()) == state_bits(&many.run_state()));
    let mut first = hex(&sod, &sets);
    for _ in 0..25 {
        first.step().expect("step");
    }
    let state = first.run_state();
    assert_eq!(state.ale.map(|a| a.remaps), Some(25));
    let owned: Vec<String> = cut.iter().map(|s| s.to_string()).collect();
    let mut again =
        HexSimulation::restore_scene(&load(&sod, &owned).expect("scene"), &state).expect("restore");
    for _ in 0..35 {
        again.step().expect("step");
    }
    assert!(state_bits(&again.run_state()) == state_bits(&one.run_state()));
    assert_eq!(again.ale(), one.ale());
    // A Lagrangian scene does not take an Eulerian run's checkpoint.
    let lagrangian = load(&sod, &["mesh.cells=[1,1,100]".to_string()]).expect("scene");
    let e = HexSimulation::restore_scene(&lagrangian, &state).expect_err("not remapping");
    assert!(e.to_string().contains("ghost layers"), "{e}");
}
