//! Every invalid scene in a table of cases is refused with a scene error that
//! names the key (and, where the key is in the file, its span); nothing runs.

use spall_solver::{SceneIssue, Simulation, SolverError};
use spall_tests::scene_text;

fn issue(text: &str, overrides: &[&str]) -> SceneIssue {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    match Simulation::from_text(text, &o) {
        Err(SolverError::Scene(i)) => i,
        Err(e) => panic!("expected a scene error for {overrides:?}, got {e}"),
        Ok(_) => panic!("accepted {overrides:?}"),
    }
}

/// (overrides, key the error must name, words the reason must contain)
const CASES: &[(&[&str], &str, &str)] = &[
    (&["time.t_end=-1"], "time.t_end", "> 0"),
    (&["time.cfl=1.5"], "time.cfl", "cfl"),
    (&["time.cfl=0"], "time.cfl", "cfl"),
    (&["time.dt_min=10.0"], "time.dt_min", "t_end"),
    (&["time.dt_growth=0.5"], "time.dt_growth", "[1, 10]"),
    (&["time.t_end=\"1 m/s\""], "time.t_end", "time"),
    (&["time.cfll=0.3"], "time.cfll", "did you mean `cfl`"),
    (
        &["amr.coarsen=\"bogus\""],
        "amr.coarsen",
        "remap, before_regrid, defect",
    ),
    (&["material.0.rho0=0"], "material[0].rho0", "> 0"),
    (
        &["material.0.rho0=\"2 GPa\""],
        "material[0].rho0",
        "density",
    ),
    (
        &["material.0.eos={kind='ideal_gas', gamma=1.0}"],
        "material[0].eos.gamma",
        "> 1",
    ),
    (
        &["material.0.eos={kind='ideal_gaz', gamma=1.4}"],
        "material[0].eos.kind",
        "ideal_gas",
    ),
    (
        &["material.0.eos={kind='linear'}"],
        "material[0].eos.k",
        "missing",
    ),
    (
        &["material.0.eos={kind='linear', k=-1}"],
        "material[0].eos.k",
        "> 0",
    ),
    (
        &["material.0.strength={kind='power_law', g=0.2, a=0.004, b=0.0, c=0.1}"],
        "material[0].strength.b",
        "b > 0",
    ),
    (
        &["material.0.strength={kind='elastic', g=0}"],
        "material[0].strength.g",
        "> 0",
    ),
    (
        &["material.0.strength={kind='elastic', g=0.5, y0=1}"],
        "material[0].strength.y0",
        "unknown key",
    ),
    (
        &["material.0.densty=2"],
        "material[0].densty",
        "unknown key",
    ),
    (
        &["material.1={name='gas', rho0=1, eos={kind='ideal_gas', gamma=1.4}}"],
        "material[1].name",
        "twice",
    ),
    (&["mesh.cells=[0,1]"], "mesh.cells", ">= 1"),
    (&["mesh.cells=[10]"], "mesh.cells", "2 components"),
    (&["mesh.hi=[-1.0, 0.01]"], "mesh.hi", "greater"),
    (&["mesh.kind='sphere'"], "mesh.kind", "box, annulus"),
    (
        &["region.0.material='gass'"],
        "region[0].material",
        "did you mean \"gas\"",
    ),
    (
        &["region.0.velocity=[1.0]"],
        "region[0].velocity",
        "2 components",
    ),
    (&["region.0.density=-1"], "region[0].density", "> 0"),
    (&["region.0.energy=1.0"], "region[0].pressure", "not both"),
    (&["boundary.0.side='z-'"], "boundary[0].side", "not a side"),
    (
        &["boundary.0.side='x+'"],
        "boundary[1].side",
        "two boundary",
    ),
    (
        &["boundary.0.kind='velocity'"],
        "boundary[0].table",
        "table",
    ),
    (&["boundary.0.kind='slippery'"], "boundary[0].kind", "wall"),
    (
        &["boundary.0.grip=true"],
        "boundary[0].grip",
        "only velocity",
    ),
    (
        &["boundary.0.table=[[0.0, 1.0]]"],
        "boundary[0].table",
        "only velocity",
    ),
    (
        &[
            "boundary.0.kind='velocity'",
            "boundary.0.table=[[1.0, 0.0], [0.5, 1.0]]",
        ],
        "boundary[0].table",
        "increase",
    ),
    // A 2D scene switched to 3D: its vectors have two components.
    (
        &["scene.geometry='3d'"],
        "mesh.lo",
        "needs 3 components in this geometry",
    ),
    (
        &["scene.geometry='spherical'"],
        "scene.geometry",
        "axisymmetric",
    ),
    (&["amr.ratio=2"], "amr.ratio", "odd"),
    (
        &[
            "amr.max_levels=3",
            "amr.indicator=[{field='energy', threshold=0.1}]",
        ],
        "amr.indicator[0].field",
        "internal_energy",
    ),
    (
        &[
            "amr.max_levels=3",
            "amr.static=[{level=3, box={lo=[0,0], hi=[1,1]}}]",
        ],
        "amr.static[0].level",
        "between 1 and",
    ),
    (&["amr.efficiency=1.5"], "amr.efficiency", "(0, 1]"),
    (&["output.history_every=0"], "output.history_every", ">= 1"),
    (
        &["output.probe=[{name='a', node=[0.1,0.0], cell=[0.1,0.0]}]"],
        "output.probe[0].node",
        "exactly one",
    ),
    (
        &["output.probe=[{name='a', node=[0.1,0.0]}, {name='a', node=[0.2,0.0]}]"],
        "output.probe[1].name",
        "twice",
    ),
    (&["viscosity.linear=-1"], "viscosity.linear", ">= 0"),
    (&["hourglass.kappa=2"], "hourglass.kappa", "<= 1"),
    (
        &["load=[{kind='node_velocity', node=[0.5], velocity=[0,0], until=1}]"],
        "load[0].node",
        "2 components",
    ),
    (&["time=1"], "time", "invalid type"),
    (&["ale.enabled=true", "ale.every=0"], "ale.every", ">= 1"),
    (
        &["ale.enabled=true", "ale.distortion=1.5"],
        "ale.distortion",
        "(0, 1)",
    ),
    (
        &["ale.enabled=true", "ale.iterations=0"],
        "ale.iterations",
        "1..=100",
    ),
    (
        &[
            "ale.enabled=true",
            "ale.mode='eulerian'",
            "ale.distortion=0.5",
        ],
        "ale.distortion",
        "relax",
    ),
    (
        &[
            "ale.enabled=true",
            "ale.mode='eulerian'",
            "material.1={name='air', rho0=0.001, eos={kind='ideal_gas', gamma=1.4}}",
        ],
        "ale.mode",
        "mixed cells",
    ),
    (
        &["ale.enabled=true", "ale.mode='lagrange'"],
        "ale.mode",
        "relax",
    ),
    (
        &["material.0.failure={kind='johnson_cook', d1=0.5, d2=0, d3=0, d4=0, d5=0}"],
        "material[0].failure",
        "strength model that yields",
    ),
    (
        &[
            "material.0.strength={kind='power_law', g=0.2, a=0.004, b=0.01, c=0.1}",
            "material.0.failure={kind='johnson_cook', d1=0.5, d2=0, d3=0, d4=0, d5=0, eps_dot0=0}",
        ],
        "material[0].failure.eps_dot0",
        "> 0",
    ),
    (
        &[
            "material.0.strength={kind='power_law', g=0.2, a=0.004, b=0.01, c=0.1}",
            "material.0.failure={kind='johnson_cook', d1=0.5, d2=0, d3=0, d4=0, d5=0, scatter={kind='uniform', seed=3}}",
        ],
        "material[0].failure.scatter.width",
        "(0, 1)",
    ),
    (
        &[
            "material.0.strength={kind='power_law', g=0.2, a=0.004, b=0.01, c=0.1}",
            "material.0.failure={kind='johnson_cook', d1=0.5, d2=0, d3=0, d4=0, d5=0, scatter={kind='weibull', modulus=-2, seed=3}}",
        ],
        "material[0].failure.scatter.modulus",
        "> 0",
    ),
];

#[test]
fn every_bad_scene_names_its_key() {
    let base = scene_text("verify/sod.toml");
    let mut wrong = Vec::new();
    for (overrides, key, words) in CASES {
        let i = issue(&base, overrides);
        if &i.key != key
            || !i.reason.contains(words)
            || (i.from_override.is_none() && i.span.is_none())
        {
            wrong.push(format!(
                "{overrides:?}: want key `{key}` mentioning `{words}`, got {i}"
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn errors_in_the_file_carry_the_span() {
    let base = scene_text("verify/sod.toml");
    let text = base.replace("cfl = 0.5", "cfl = 5.0");
    let i = issue(&text, &[]);
    assert_eq!(i.key, "time.cfl");
    let (a, b) = i.span.expect("span");
    assert_eq!(&text[a..b], "5.0");
    let text = base.replace("t_end = 0.25", "t_end = 0.25\nt_ned = 1");
    let i = issue(&text, &[]);
    assert!(i.reason.contains("did you mean"), "{}", i.reason);
    let text = base.replace("[mesh]", "[mesh\n");
    let i = issue(&text, &[]);
    assert!(i.reason.contains("not valid TOML") && i.span.is_some());
}

#[test]
fn uncovered_cells_are_refused() {
    let base = scene_text("verify/sod.toml");
    let text = base.replacen(
        "[[region]]                       # left state everywhere ...\nmaterial = \"gas\"",
        "[[region]]\nmaterial = \"gas\"\nwhere = { box = { lo = [0.0, 0.0], hi = [0.2, 0.01] } }",
        1,
    );
    assert_ne!(text, base);
    let i = issue(&text, &[]);
    assert_eq!(i.key, "region");
    assert!(i.reason.contains("no region"), "{}", i.reason);
}

#[test]
fn not_yet_built_capabilities_are_refused_not_ignored() {
    let base = scene_text("verify/sod.toml");
    let i = issue(
        &base,
        &[
            "ale.enabled=true",
            "ale.mode=\"eulerian\"",
            "amr.max_levels=2",
        ],
    );
    assert_eq!(i.key, "ale.mode");
    assert!(i.reason.contains("not in this build"), "{}", i.reason);
    for (o, key) in [
        ("output.checkpoint_every=0.0", "output.checkpoint_every"),
        ("output.fields_every=-1.0", "output.fields_every"),
    ] {
        let i = issue(&base, &[o]);
        assert_eq!(i.key, key);
        assert!(i.reason.contains("positive"), "{}", i.reason);
    }
}

#[test]
fn a_grip_on_an_annulus_face_is_refused() {
    let i = issue(
        &scene_text("paper/expanding_ring.toml"),
        &["boundary.0.grip=true"],
    );
    assert_eq!(i.key, "boundary[0].grip", "{i}");
    assert!(i.reason.contains("annulus"), "{i}");
}
