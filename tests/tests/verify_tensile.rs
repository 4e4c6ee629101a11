//! The tensile tantalum plate (paper §6, docs/references.md §1.4):
//! `paper/tensile_plate.toml`, gripped ends pulled apart at 10 m/s, 2 AMR
//! levels (a static fine patch over the middle plus patches that follow εp).
//!
//! * the plate necks in the middle, then fractures there into two pieces;
//!   the neck and fracture times are printed beside the paper's 437 and
//!   557 µs;
//! * the adaptive run against the uniform 30×120 mesh of its finest
//!   resolution: neck and fracture times;
//! * free-sliding ends stretch a perfect mesh homogeneously: no neck (why the
//!   scene grips its ends), and a gripped end does not move sideways.
//!
//! The neck is measured as the width of the mid-plane (probes `mid_left`,
//! `mid_right`) against the width the plate would have if it stretched
//! uniformly, A0 / L with L the distance between the grips (probes `bottom`,
//! `top`): the neck has formed when the mid-plane is 2% narrower.

use spall_solver::Simulation;
use spall_tests::{assert_within, build, run_with};

const SCENE: &str = "paper/tensile_plate.toml";

/// The scene's plate: 5 cm wide, 20 cm long.
const AREA: f64 = 5.0 * 20.0;

/// What a plate run gives.
struct Plate {
    /// When the mid-plane width first fell 2% below A0/L.
    neck: Option<f64>,
    /// The smallest mid-plane width / (A0/L) seen up to `t_probe`.
    min_ratio_early: f64,
    /// First failure.
    t_fail: Option<f64>,
    /// Centroid y of the cells failed at the first failure.
    fail_y: Vec<f64>,
    /// When the plate was first found in two pieces (checked every 10
    /// cycles).
    t_split: Option<f64>,
    /// Final fragments.
    fragments: u64,
    /// Centre cell εp when the neck formed.
    eps_neck: f64,
    /// Largest |u| of a node on the ends (gripped: zero).
    end_slip: f64,
}

fn column(sim: &Simulation, name: &str) -> usize {
    sim.probe_columns()
        .iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no probe column {name}"))
}

fn plate(overrides: &[&str], t_probe: f64) -> (Simulation, Plate) {
    let mut sim = build(SCENE, overrides);
    let cols = [
        "mid_left.x",
        "mid_right.x",
        "bottom.y",
        "top.y",
        "centre.eps_p",
    ]
    .map(|c| column(&sim, c));
    let mut out = Plate {
        neck: None,
        min_ratio_early: f64::INFINITY,
        t_fail: None,
        fail_y: Vec::new(),
        t_split: None,
        fragments: 0,
        eps_neck: 0.0,
        end_slip: 0.0,
    };
    run_with(&mut sim, |s: &mut Simulation| {
        let v = s.probe_values();
        let width = v[cols[1]] - v[cols[0]];
        let uniform = AREA / (v[cols[3]] - v[cols[2]]);
        let ratio = width / uniform;
        if s.time() <= t_probe {
            out.min_ratio_early = out.min_ratio_early.min(ratio);
        }
        if out.neck.is_none() && ratio < 0.98 {
            out.neck = Some(s.time());
            out.eps_neck = v[cols[4]];
        }
        if out.t_fail.is_none() && s.first_failure_time().is_some() {
            out.t_fail = s.first_failure_time();
            out.fail_y = s
                .cell_records()
                .iter()
                .filter(|c| c.failed)
                .map(|c| c.y)
                .collect();
        }
        if out.t_fail.is_some()
            && out.t_split.is_none()
            && s.cycle().is_multiple_of(10)
            && s.fragments() > 1
        {
            out.t_split = Some(s.time());
        }
        for q in s.node_records() {
            if q.j == 0 || q.j == 40 {
                out.end_slip = out.end_slip.max(q.u.abs());
            }
        }
    })
    .expect("the plate runs to the end");
    out.fragments = sim.fragments();
    (sim, out)
}

#[test]
fn the_plate_necks_in_the_middle_then_breaks_there_in_two() {
    let (mut sim, p) = plate(&[], 0.0);
    // Mass exact; the energy audit closes with the grips' work to the AMR
    // interfaces' error (measured 5.4e-4).
    spall_tests::assert_audits(&mut sim, "tensile plate", 1e-14, 5.5e-4);
    let neck = p.neck.expect("the plate necks");
    let t_fail = p.t_fail.expect("the plate fails");
    let t_split = p.t_split.expect("the plate breaks");
    println!(
        "tensile plate: neck (mid-plane 2% narrower) at {neck:.1} us (paper: necking zone formed at 437 us), \
         centre eps_p {:.3} then; first failure at {t_fail:.1} us at y = {:.2?}, in two pieces at {t_split:.1} us \
         (paper: fracture at 557 us); {} failed cells, {} fragments at {:.0} us",
        p.eps_neck,
        p.fail_y,
        sim.failed_cells(),
        p.fragments,
        sim.time()
    );
    // docs/verification.md: the neck at 520 µs, the first failure at 1208 µs
    // in it (y = 9.15), two pieces at 1481 µs, each held to 2 µs (0.4%).
    // Considere's plane-strain onset (eps_p = 0.015) is far earlier; a neck
    // 2% deep takes a few hundred microseconds more to grow.
    assert_within("neck", neck, 520.0, 2.0);
    assert_within("first failure", t_fail, 1208.0, 2.0);
    assert_within("two pieces", t_split, 1481.0, 2.0);
    assert_eq!(p.fail_y.len(), 1, "one cell fails first: {:?}", p.fail_y);
    assert_within("first failed cell's y", p.fail_y[0], 9.15, 5e-3);
    assert!(p.eps_neck > 0.015, "the neck forms after Considere's onset");
    // Broken through the neck: two pieces, 53 failed cells at the end.
    assert_eq!(p.fragments, 2);
    assert_eq!(sim.failed_cells(), 53);
    assert_eq!(p.end_slip, 0.0, "gripped ends do not move sideways");
}

#[test]
fn the_adaptive_plate_matches_the_uniform_mesh_of_its_finest_resolution() {
    // Without the scatter, whose cells follow the base mesh (so the uniform
    // 30x120 mesh draws a different field): both fail where the neck is
    // thinnest, at the mean failure strain.
    let failure =
        "material.0.failure={kind='johnson_cook', d1=0.24, d2=1.0, d3=-1.5, d4=0.01, d5=0.0}";
    let (_, amr) = plate(&[failure], 0.0);
    let (_, uni) = plate(
        &[
            failure,
            "mesh.cells=[30,120]",
            "amr.max_levels=1",
            "amr.static=[]",
        ],
        0.0,
    );
    let (na, nu) = (amr.neck.expect("AMR neck"), uni.neck.expect("uniform neck"));
    let (fa, fu) = (
        amr.t_fail.expect("AMR failure"),
        uni.t_fail.expect("uniform failure"),
    );
    println!(
        "tensile plate without scatter: neck {na:.1} (AMR) vs {nu:.1} us (uniform 30x120), \
         first failure {fa:.1} vs {fu:.1} us, fragments {} vs {}",
        amr.fragments, uni.fragments
    );
    // docs/verification.md: neck 520 vs 540 µs (−3.7%), failure 1403 vs
    // 1443 µs (−2.8%), each to 2 µs; both in two pieces.
    assert_within("AMR neck", na, 520.0, 2.0);
    assert_within("uniform neck", nu, 540.0, 2.0);
    assert_within("AMR failure", fa, 1403.0, 2.0);
    assert_within("uniform failure", fu, 1443.0, 2.0);
    assert_eq!((amr.fragments, uni.fragments), (2, 2));
}

#[test]
fn free_sliding_ends_stretch_a_perfect_mesh_without_a_neck() {
    let free = [
        "boundary.0.grip=false",
        "boundary.1.grip=false",
        "time.t_end=700.0",
        "amr.max_levels=1",
        "amr.static=[]",
    ];
    let (_, p) = plate(&free, 700.0);
    println!(
        "tensile plate, free-sliding ends: smallest mid-plane width / (A0/L) to 700 us {:.5}, end slip {:.2e} cm/us",
        p.min_ratio_early, p.end_slip
    );
    // Gripped, the same mesh is 4% necked by 700 us; free, the plate narrows
    // everywhere alike (the mid-plane stays within 0.5% of A0/L: the elastic
    // volume change and the waves).
    assert!(p.neck.is_none());
    assert!(p.min_ratio_early > 0.995, "{}", p.min_ratio_early);
    assert!(p.end_slip > 1e-5, "free ends contract sideways");
    let gripped = ["time.t_end=700.0", "amr.max_levels=1", "amr.static=[]"];
    let (_, g) = plate(&gripped, 700.0);
    assert!(g.min_ratio_early < 0.97, "{}", g.min_ratio_early);
}

#[test]
fn a_grip_lets_go_with_its_table() {
    // The pull ends at 14.5 us; with after = "free" the ends are then free in
    // both directions, so the grip must let go too.
    let mut sim = build(
        SCENE,
        &[
            "boundary.0.after='free'",
            "boundary.1.after='free'",
            "time.t_end=60.0",
            "amr.max_levels=1",
            "amr.static=[]",
        ],
    );
    let (mut held, mut after) = (0.0_f64, 0.0_f64);
    run_with(&mut sim, |s: &mut Simulation| {
        let slip = s
            .node_records()
            .iter()
            .filter(|q| q.j == 0 || q.j == 40)
            .map(|q| q.u.abs())
            .fold(0.0, f64::max);
        if s.time() <= 14.5 {
            held = held.max(slip);
        } else {
            after = after.max(slip);
        }
    })
    .expect("runs");
    println!("grip released at 14.5 us: end slip {held:.2e} before, {after:.2e} cm/us after");
    assert_eq!(held, 0.0);
    assert!(after > 1e-6, "{after}");
}
