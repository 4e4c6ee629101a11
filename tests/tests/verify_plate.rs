//! The paper's clamped elastic plate (docs/references.md §1.1): the period of the
//! driven point converges with the mesh towards the continuum plane-strain
//! value 59.6 us, not to the paper's thin-beam 51 us.

use spall_tests::{assert_within, build, mean_period, run_with};

fn period(nx: usize, ny: usize) -> f64 {
    let cells = format!("mesh.cells=[{nx},{ny}]");
    let mut sim = build("paper/vibrating_plate_2d.toml", &[&cells]);
    let (mut t, mut x) = (Vec::new(), Vec::new());
    run_with(&mut sim, |s| {
        let v = s.probe_values();
        t.push(s.time());
        x.push(v[0]);
    })
    .expect("plate runs");
    let audit = sim.audit_energy();
    assert!(
        audit.relative_error < 1e-9,
        "energy audit {}",
        audit.relative_error
    );
    let (p, n) = mean_period(&t, &x, 60.0);
    assert!(n >= 4, "only {n} periods");
    p
}

#[test]
fn plate_period_converges_to_the_continuum_value() {
    let meshes = [(2, 12), (4, 24), (8, 48), (16, 96)];
    let periods: Vec<f64> = meshes.iter().map(|&(a, b)| period(a, b)).collect();
    for (m, p) in meshes.iter().zip(&periods) {
        println!("plate {}x{}: period {p:.3} us", m.0, m.1);
    }
    for w in periods.windows(2) {
        assert!(w[1] < w[0], "period must fall with refinement: {periods:?}");
    }
    // Successive differences shrink (convergence, not drift).
    let d: Vec<f64> = periods.windows(2).map(|w| w[0] - w[1]).collect();
    assert!(d[2] < d[1] && d[1] < d[0], "differences {d:?}");
    // The four periods of docs/verification.md, to their stated 0.01 µs
    // (0.02%), and their Richardson limit from the last three (differences
    // 0.51 and 0.13 µs): 59.71 µs, 0.2% above the continuum's 59.6 µs and
    // nowhere near the thin beam's 51 µs.
    for (k, want) in [62.13, 60.39, 59.88, 59.75].into_iter().enumerate() {
        let (a, b) = meshes[k];
        assert_within(&format!("period on {a}x{b}"), periods[k], want, 0.01);
    }
    let r = d[2] / d[1];
    let limit = periods[3] - d[2] * r / (1.0 - r);
    println!("plate: extrapolated period {limit:.3} us");
    assert_within("extrapolated period", limit, 59.71, 0.02);
}
