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
            "ale.every=2",
            "amr.max_levels=2",
        ],
        "ale.every",
        "every cycle",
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
    // Found by the fuzz pass (app/tests/fuzz.rs), each a class of input
    // that crashed spall or ran as if it meant something.
    (&["amr.ratio=11"], "amr.ratio", "at most 9"),
    (&["amr.ratio=4"], "amr.ratio", "odd"),
    (
        &[
            "amr.max_levels=2",
            "amr.indicator=[{field='density', threshold=0.0}]",
        ],
        "amr.indicator[0].threshold",
        "> 0",
    ),
    (
        &[
            "amr.max_levels=2",
            "amr.static=[{level=1, box={lo=[2.0, 0.0], hi=[3.0, 0.01]}}]",
        ],
        "amr.static[0].box",
        "refines nothing",
    ),
    (
        &[
            "region.1.where.box.lo=[5.0, 0.0]",
            "region.1.where.box.hi=[6.0, 0.01]",
        ],
        "region[1].where",
        "selects no cell",
    ),
    (
        &["region.1.where={point=[-3.0, 0.0]}"],
        "region[1].where",
        "outside the mesh",
    ),
    (&["time.t_end=1e300"], "time.t_end", "beyond"),
    (&["time.t_end=1e20"], "time.t_end", "first step"),
    (&["time.dt_min=0.01"], "time.dt_min", "first step"),
    (&["mesh.hi=[1e-300, 0.01]"], "mesh.cells", "underflow"),
    (
        &["mesh.lo=[1e10, 0.0]", "mesh.hi=[1.0000000001e10, 0.01]"],
        "mesh.cells",
        "last place",
    ),
    (&["material.0.rho0=1e300"], "material[0].rho0", "beyond"),
    (
        &["region.0.velocity=[-1e300, 0.0]"],
        "region[0].velocity[0]",
        "beyond",
    ),
    (
        &["region.0.velocity=[4e4, 0.0]"],
        "region[0].velocity[0]",
        "speed of light",
    ),
    (&["region.0.pressure=-1.0"], "region[0]", "non-negative"),
    (
        &["material.0.t_room=300.0", "material.0.t_melt=-5.0"],
        "material[0].t_melt",
        "> 0",
    ),
    (
        &[
            "material.0.strength={kind='power_law', g=0.2, a=0.004, b=0.01, c=0.1}",
            "material.0.failure={kind='johnson_cook', d1=-0.6, d2=1.0, d3=-1.5, d4=0, d5=0}",
        ],
        "material[0].failure.d1",
        "failure strain",
    ),
    (
        &[
            "material.0.strength={kind='power_law', g=0.2, a=0.004, b=0.01, c=0.1}",
            "material.0.failure={kind='johnson_cook', d1=0.2, d2=1.0, d3=-1.5, d4=-0.5, d5=0}",
        ],
        "material[0].failure.d4",
        "rate factor",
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
            "material.1={name='air', rho0=0.001, eos={kind='ideal_gas', gamma=1.4}}",
        ],
    );
    assert_eq!(i.key, "ale.mode");
    assert!(i.reason.contains("mixed cells"), "{}", i.reason);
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

#[test]
fn bad_override_paths_are_refused_not_followed() {
    let base = scene_text("verify/sod.toml");
    for (o, says) in [
        ("time..t_end=0.1", "empty"),
        ("time.t_end.=0.1", "empty"),
        (".time=0.1", "empty"),
        ("time[0=1", "brackets"),
    ] {
        let i = issue(&base, &[o]);
        assert!(i.reason.contains(says), "{o}: {i}");
        assert_eq!(i.from_override.as_deref(), Some(o));
    }
    // Tens of thousands of segments used to overflow the stack.
    let deep = format!("time{}=1", ".x".repeat(30_000));
    let i = issue(&base, &[&deep]);
    assert!(i.reason.contains("at most 256 characters"), "{}", i.reason);
    // Messages quote a long override by its start and length only.
    let shown = SolverError::Scene(i).to_string();
    assert!(shown.len() < 1000, "{} bytes", shown.len());
    assert!(shown.contains("(60006 bytes)"), "{shown}");
}

#[test]
fn a_long_value_is_not_echoed_back_whole() {
    let base = scene_text("verify/sod.toml");
    let o = format!("scene.title=[{}]", "1,".repeat(50_000));
    let shown = match Simulation::from_text(&base, &[o]) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted"),
    };
    assert!(
        shown.len() < 1000,
        "{} bytes: {}",
        shown.len(),
        &shown[..300]
    );
}
