//! Range and consistency checks of a scene, each naming the key it is about.
//! Capabilities that are not in this build yet are refused here with a clear
//! reason rather than silently ignored.

use super::quantity::{Length, Q};
use super::schema::*;
use crate::error::SolverError;
use std::collections::HashSet;

type R = Result<(), SolverError>;

/// The largest refinement ratio the interlevel operators hold.
pub const MAX_RATIO: u32 = crate::kernels::quad::interlevel::MAX_RATIO as u32;

fn err(key: impl Into<String>, reason: impl Into<String>) -> R {
    Err(SolverError::scene(key, reason))
}

/// What follows "no X \"given\"" in a message: the nearest of the table's
/// names as "; did you mean ...?", or else the list of them (`what`).
fn name_hint<T>(given: &str, table: &[(&str, T)], what: &str) -> String {
    let names: Vec<String> = table.iter().map(|(n, _)| n.to_string()).collect();
    super::nearest(given, &names)
        .map(|n| format!("; did you mean \"{n}\"?"))
        .unwrap_or_else(|| format!("; {what}: {}", names.join(", ")))
}

fn positive(key: &str, v: f64) -> R {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        err(key, format!("must be > 0 (got {v})"))
    }
}

fn non_negative(key: &str, v: f64) -> R {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        err(key, format!("must be >= 0 (got {v})"))
    }
}

/// The speed of light (cm/µs): no velocity in a scene reaches it.
pub const LIGHT: f64 = 2.997_924_58e4;

/// A velocity component: finite and below the speed of light (a kinetic
/// energy of ½ m u² with u = 1e300 is not a number).
fn speed(key: &str, v: f64) -> R {
    if v.is_finite() && v.abs() < LIGHT {
        Ok(())
    } else {
        err(
            key,
            format!(
                "{v} cm/us is not a velocity this solver models (|v| must be below the speed of light, {LIGHT:.0} cm/us)"
            ),
        )
    }
}

fn dims(key: &str, n: usize, want: usize) -> R {
    if n == want {
        Ok(())
    } else {
        err(
            key,
            format!("needs {want} components in this geometry (got {n})"),
        )
    }
}

/// The largest magnitude of any number of a scene in internal units (cm,
/// µs, g, Mbar, K): products of the dozen factors a kernel multiplies stay
/// far inside double precision.
pub const MAGNITUDE_MAX: f64 = 1e30;

/// Every number of the resolved scene finite and at most
/// [`MAGNITUDE_MAX`] in magnitude, naming the first that is not.
fn magnitudes(s: &Scene) -> R {
    fn walk(v: &toml::Value, at: &mut String) -> Option<(String, f64)> {
        match v {
            toml::Value::Float(x) if !(x.abs() <= MAGNITUDE_MAX) => Some((at.clone(), *x)),
            toml::Value::Table(t) => t.iter().find_map(|(k, x)| {
                let len = at.len();
                if !at.is_empty() {
                    at.push('.');
                }
                at.push_str(k);
                let r = walk(x, at);
                at.truncate(len);
                r
            }),
            toml::Value::Array(a) => a.iter().enumerate().find_map(|(k, x)| {
                let len = at.len();
                at.push_str(&format!("[{k}]"));
                let r = walk(x, at);
                at.truncate(len);
                r
            }),
            _ => None,
        }
    }
    let Ok(v) = toml::Value::try_from(s) else {
        return Ok(());
    };
    match walk(&v, &mut String::new()) {
        Some((key, x)) => err(
            key,
            format!(
                "{x} is beyond what this solver computes with: every number must be finite and at most {MAGNITUDE_MAX:e} in internal units (cm, us, g, Mbar, K)"
            ),
        ),
        None => Ok(()),
    }
}

/// Check every range and cross-reference of the scene.
pub fn validate(s: &Scene) -> R {
    magnitudes(s)?;
    let geom = s.scene.geometry;
    let three = geom == Geometry::ThreeD;
    if three {
        validate_3d_scope(s)?;
    }
    let nd = if three { 3usize } else { 2 };
    // [time]
    let t = &s.time;
    positive("time.t_end", t.t_end.get())?;
    if !(t.cfl > 0.0 && t.cfl <= 1.0) {
        return err(
            "time.cfl",
            format!("must satisfy 0 < cfl <= 1 (got {})", t.cfl),
        );
    }
    if let Some(d) = t.dt_initial {
        positive("time.dt_initial", d.get())?;
    }
    if let Some(d) = t.dt_max {
        positive("time.dt_max", d.get())?;
    }
    if let Some(d) = t.dt_min {
        positive("time.dt_min", d.get())?;
        if d.get() >= t.t_end.get() {
            return err("time.dt_min", "must be smaller than t_end");
        }
    }
    if !(t.dt_growth >= 1.0 && t.dt_growth <= 10.0) {
        return err(
            "time.dt_growth",
            format!("must be in [1, 10] (got {})", t.dt_growth),
        );
    }
    if t.max_cycles == Some(0) {
        return err("time.max_cycles", "must be >= 1");
    }

    // [[material]]
    if s.material.is_empty() {
        return err("material", "the scene defines no [[material]]");
    }
    let mut names = HashSet::new();
    for (k, m) in s.material.iter().enumerate() {
        let key = |f: &str| format!("material[{k}].{f}");
        if m.name.trim().is_empty() {
            return err(key("name"), "must not be empty");
        }
        if !names.insert(m.name.as_str()) {
            return err(
                key("name"),
                format!("material \"{}\" is defined twice", m.name),
            );
        }
        positive(&key("rho0"), m.rho0.get())?;
        match &m.eos {
            EosSpec::Linear { k } => positive(&key("eos.k"), k.get())?,
            EosSpec::MieGruneisen { c0, s, gamma0 } => {
                positive(&key("eos.c0"), c0.get())?;
                non_negative(&key("eos.s"), s.get())?;
                non_negative(&key("eos.gamma0"), gamma0.get())?;
            }
            EosSpec::IdealGas { gamma } => {
                if !(gamma.get() > 1.0) {
                    return err(
                        key("eos.gamma"),
                        format!("must be > 1 (got {})", gamma.get()),
                    );
                }
            }
        }
        if let Some(st) = &m.strength {
            match st {
                StrengthSpec::Elastic { g } => positive(&key("strength.g"), g.get())?,
                StrengthSpec::PerfectPlastic { g, y0 } => {
                    positive(&key("strength.g"), g.get())?;
                    positive(&key("strength.y0"), y0.get())?;
                }
                StrengthSpec::PowerLaw { g, a, b, c } => {
                    positive(&key("strength.g"), g.get())?;
                    positive(&key("strength.a"), a.get())?;
                    non_negative(&key("strength.b"), b.get())?;
                    non_negative(&key("strength.c"), c.get())?;
                    if b.get() == 0.0 && c.get() > 0.0 {
                        return err(
                            key("strength.b"),
                            "b = 0 with c > 0 gives zero initial yield; use b > 0",
                        );
                    }
                }
                StrengthSpec::JohnsonCook {
                    g,
                    a,
                    b,
                    n,
                    c,
                    m: mm,
                    eps_dot0,
                } => {
                    positive(&key("strength.g"), g.get())?;
                    positive(&key("strength.a"), a.get())?;
                    non_negative(&key("strength.b"), b.get())?;
                    positive(&key("strength.n"), n.get())?;
                    non_negative(&key("strength.c"), c.get())?;
                    positive(&key("strength.m"), mm.get())?;
                    positive(&key("strength.eps_dot0"), eps_dot0.get())?;
                }
            }
        }
        if let Some(FailureSpec::JohnsonCook {
            d1,
            d2,
            d3,
            d4,
            d5,
            eps_dot0,
            scatter,
            ..
        }) = &m.failure
        {
            for (name, v) in [("d1", d1), ("d2", d2), ("d3", d3), ("d4", d4), ("d5", d5)] {
                if !v.get().is_finite() {
                    return err(key(&format!("failure.{name}")), "must be a finite number");
                }
            }
            positive(&key("failure.eps_dot0"), eps_dot0.get())?;
            jc_failure_strain_positive(
                &key("failure"),
                [d1.get(), d2.get(), d3.get(), d4.get(), d5.get()],
                m.t_melt.is_some(),
            )?;
            let plastic = matches!(
                m.strength,
                Some(
                    StrengthSpec::PerfectPlastic { .. }
                        | StrengthSpec::PowerLaw { .. }
                        | StrengthSpec::JohnsonCook { .. }
                )
            );
            if !plastic {
                return err(
                    key("failure"),
                    "damage grows with plastic strain (eq. 9): the material needs a strength model that yields (perfect_plastic, power_law or johnson_cook)",
                );
            }
            if let Some(sc) = scatter {
                match sc.kind {
                    ScatterKind::Uniform => {
                        let w = sc.width.unwrap_or(f64::NAN);
                        if !(w > 0.0 && w < 1.0) {
                            return err(
                                key("failure.scatter.width"),
                                "a uniform scatter needs `width`, the relative half-width of the failure strain, in (0, 1)",
                            );
                        }
                        if sc.modulus.is_some() {
                            return err(
                                key("failure.scatter.modulus"),
                                "`modulus` is for kind = \"weibull\"",
                            );
                        }
                    }
                    ScatterKind::Weibull => {
                        let m = sc.modulus.unwrap_or(f64::NAN);
                        if !(m > 0.0 && m.is_finite()) {
                            return err(
                                key("failure.scatter.modulus"),
                                "a Weibull scatter needs `modulus` > 0 (larger: narrower)",
                            );
                        }
                        if sc.width.is_some() {
                            return err(
                                key("failure.scatter.width"),
                                "`width` is for kind = \"uniform\"",
                            );
                        }
                    }
                }
            }
        }
        if let Some(cv) = m.cv {
            positive(&key("cv"), cv.get())?;
        }
        // Absolute temperatures (K).
        if let Some(t) = m.t_room {
            positive(&key("t_room"), t.get())?;
        }
        if let Some(t) = m.t_melt {
            positive(&key("t_melt"), t.get())?;
        }
        if let (Some(a), Some(b)) = (m.t_room, m.t_melt)
            && !(b.get() > a.get())
        {
            return err(key("t_melt"), "must be above t_room");
        }
    }

    // [mesh]
    match &s.mesh {
        MeshSpec::Box {
            lo,
            hi,
            cells,
            max_patch,
        } => {
            dims("mesh.lo", lo.len(), nd)?;
            dims("mesh.hi", hi.len(), nd)?;
            dims("mesh.cells", cells.len(), nd)?;
            for d in 0..nd {
                if !(hi[d].get() > lo[d].get()) {
                    return err("mesh.hi", format!("hi[{d}] must be greater than lo[{d}]"));
                }
                if cells[d] < 1 {
                    return err(
                        "mesh.cells",
                        format!("cells[{d}] must be >= 1 (got {})", cells[d]),
                    );
                }
            }
            let total: i64 = cells.iter().product();
            if total > 200_000_000 {
                return err(
                    "mesh.cells",
                    format!("{total} cells is more than this build allows (2e8)"),
                );
            }
            if geom == Geometry::Axisymmetric && lo[0].get() < 0.0 {
                return err(
                    "mesh.lo",
                    "in axisymmetric geometry x is the radius: lo[0] must be >= 0",
                );
            }
            if let Some(m) = max_patch
                && *m < 2
            {
                return err("mesh.max_patch", "must be >= 2");
            }
        }
        MeshSpec::Annulus {
            r_inner,
            r_outer,
            cells,
            z,
            max_patch,
        } => {
            if geom == Geometry::Axisymmetric {
                return err(
                    "mesh.kind",
                    "an annulus is an in-plane mesh: use geometry = \"planar\"",
                );
            }
            if z.is_some() {
                return err("mesh.z", "z applies to 3D annuli only");
            }
            non_negative("mesh.r_inner", r_inner.get())?;
            if !(r_outer.get() > r_inner.get()) {
                return err("mesh.r_outer", "must be greater than r_inner");
            }
            dims("mesh.cells", cells.len(), nd)?;
            if cells[0] < 1 {
                return err("mesh.cells", "n_r must be >= 1");
            }
            if cells[1] < 3 {
                return err("mesh.cells", "n_theta must be >= 3");
            }
            if r_inner.get() == 0.0 {
                return err(
                    "mesh.r_inner",
                    "must be > 0 (a full disc has no logically rectangular mesh)",
                );
            }
            if let Some(m) = max_patch
                && *m < 2
            {
                return err("mesh.max_patch", "must be >= 2");
            }
        }
    }
    let annulus = matches!(s.mesh, MeshSpec::Annulus { .. });

    // [[region]]
    if s.region.is_empty() {
        return err(
            "region",
            "the scene defines no [[region]]: every cell needs a material",
        );
    }
    for (k, r) in s.region.iter().enumerate() {
        let key = |f: &str| format!("region[{k}].{f}");
        if !s.material.iter().any(|m| m.name == r.material) {
            let names: Vec<String> = s.material.iter().map(|m| m.name.clone()).collect();
            let hint = super::nearest(&r.material, &names)
                .map(|n| format!("; did you mean \"{n}\"?"))
                .unwrap_or_default();
            return err(
                key("material"),
                format!("no material named \"{}\"{hint}", r.material),
            );
        }
        if let Some(v) = &r.velocity {
            dims(&key("velocity"), v.len(), nd)?;
            for (d, c) in v.iter().enumerate() {
                speed(&key(&format!("velocity[{d}]")), c.get())?;
            }
            if r.radial_velocity.is_some() {
                return err(
                    key("radial_velocity"),
                    "give either velocity or radial_velocity, not both",
                );
            }
        }
        if let Some(vr) = r.radial_velocity {
            speed(&key("radial_velocity"), vr.get())?;
        }
        if let Some(d) = r.density {
            positive(&key("density"), d.get())?;
        }
        if r.energy.is_some() && r.pressure.is_some() {
            return err(key("pressure"), "give either energy or pressure, not both");
        }
        if let Some(e) = r.energy_deposit {
            positive(&key("energy_deposit"), e.get())?;
            if r.energy.is_some() || r.pressure.is_some() {
                return err(
                    key("energy_deposit"),
                    "cannot be combined with energy or pressure",
                );
            }
        }
        if let Some(w) = &r.region {
            match w {
                WhereSpec::Box { lo, hi } => {
                    dims(&key("where.box.lo"), lo.len(), nd)?;
                    dims(&key("where.box.hi"), hi.len(), nd)?;
                    for d in 0..nd {
                        if !(hi[d].get() >= lo[d].get()) {
                            return err(
                                key("where.box.hi"),
                                format!("hi[{d}] must not be below lo[{d}]"),
                            );
                        }
                    }
                }
                WhereSpec::Circle { center, radius } => {
                    if three {
                        return err(
                            key("where.circle"),
                            "a circle selects cells in 2D scenes; use sphere (or box) in 3D",
                        );
                    }
                    dims(&key("where.circle.center"), center.len(), nd)?;
                    positive(&key("where.circle.radius"), radius.get())?;
                }
                WhereSpec::Sphere { center, radius } => {
                    if !three {
                        return err(
                            key("where.sphere"),
                            "spheres select cells in 3D scenes; use circle in 2D",
                        );
                    }
                    dims(&key("where.sphere.center"), center.len(), nd)?;
                    positive(&key("where.sphere.radius"), radius.get())?;
                }
                WhereSpec::Point(p) => dims(&key("where.point"), p.len(), nd)?,
            }
        }
    }

    // [[boundary]]
    let mut sides = HashSet::new();
    for (k, b) in s.boundary.iter().enumerate() {
        let key = |f: &str| format!("boundary[{k}].{f}");
        let valid: &[Side] = if annulus {
            &[Side::RLo, Side::RHi]
        } else if three {
            &[
                Side::XLo,
                Side::XHi,
                Side::YLo,
                Side::YHi,
                Side::ZLo,
                Side::ZHi,
            ]
        } else {
            &[Side::XLo, Side::XHi, Side::YLo, Side::YHi]
        };
        if !valid.contains(&b.side) {
            let names: Vec<&str> = valid.iter().map(|s| s.name()).collect();
            return err(
                key("side"),
                format!(
                    "\"{}\" is not a side of this mesh (sides: {})",
                    b.side.name(),
                    names.join(", ")
                ),
            );
        }
        if !sides.insert(b.side) {
            return err(
                key("side"),
                format!("side \"{}\" has two boundary conditions", b.side.name()),
            );
        }
        let eulerian = s.ale.enabled && s.ale.mode == Some(AleMode::Eulerian);
        match b.kind {
            BoundaryKind::Outflow | BoundaryKind::Inflow => {
                if !eulerian {
                    return err(
                        key("kind"),
                        "an open face (inflow, outflow) lets material cross the mesh, which only the Eulerian mode does: set ale.enabled = true and ale.mode = \"eulerian\"",
                    );
                }
                if geom != Geometry::Planar || annulus {
                    return err(
                        key("kind"),
                        "inflow and outflow faces are for planar box meshes in this build",
                    );
                }
                if b.table.is_some() || b.grip {
                    return err(
                        key(if b.grip { "grip" } else { "table" }),
                        "only velocity boundaries take a table or a grip",
                    );
                }
                if b.component != Component::Normal || b.after != After::Hold {
                    return err(
                        key(if b.after != After::Hold {
                            "after"
                        } else {
                            "component"
                        }),
                        "only velocity boundaries take a component or an after",
                    );
                }
            }
            BoundaryKind::Velocity if eulerian => {
                return err(
                    key("kind"),
                    "in the Eulerian mode the mesh returns to its initial position after every remap, so a velocity-driven face cannot move; let material in with kind = \"inflow\" (density, velocity, pressure or energy), or use ale.mode = \"relax\"",
                );
            }
            BoundaryKind::Velocity => {
                let Some(tab) = &b.table else {
                    return err(
                        key("table"),
                        "a velocity boundary needs table = [[t, v], ...]",
                    );
                };
                if tab.is_empty() {
                    return err(key("table"), "must have at least one [t, v] point");
                }
                for w in tab.windows(2) {
                    if !(w[1].0.get() > w[0].0.get()) {
                        return err(key("table"), "times must increase strictly");
                    }
                }
                if tab[0].0.get() < 0.0 {
                    return err(key("table"), "times must be >= 0");
                }
                for (n, (t, v)) in tab.iter().enumerate() {
                    if !t.get().is_finite() {
                        return err(key("table"), format!("time {n} is not finite"));
                    }
                    speed(&key(&format!("table[{n}]")), v.get())?;
                }
                if b.component == Component::Z && !three {
                    return err(key("component"), "z does not exist in 2D");
                }
                if annulus && matches!(b.component, Component::X | Component::Y) {
                    return err(
                        key("component"),
                        "on an annulus drive the radial (\"normal\") component",
                    );
                }
                if annulus && b.grip {
                    return err(
                        key("grip"),
                        "a grip holds the tangential component of a box face; an annulus face has none fixed",
                    );
                }
            }
            _ => {
                if b.table.is_some() {
                    return err(key("table"), "only velocity boundaries take a table");
                }
                if b.grip {
                    return err(key("grip"), "only velocity boundaries take a grip");
                }
            }
        }
        if b.kind == BoundaryKind::Inflow {
            let Some(v) = &b.velocity else {
                return err(
                    key("velocity"),
                    "an inflow face needs the velocity [u, v] the material enters with",
                );
            };
            dims(&key("velocity"), v.len(), 2)?;
            for (d, c) in v.iter().enumerate() {
                speed(&key(&format!("velocity[{d}]")), c.get())?;
            }
            // Into the mesh (or along the face): the inward normal of the side.
            let (d, inward) = match b.side {
                Side::XLo => (0, 1.0),
                Side::XHi => (0, -1.0),
                Side::YLo => (1, 1.0),
                _ => (1, -1.0),
            };
            if v[d].get() * inward < 0.0 {
                return err(
                    key("velocity"),
                    "an inflow's velocity points out of the mesh here; material leaves through kind = \"outflow\"",
                );
            }
            if let Some(d) = b.density {
                positive(&key("density"), d.get())?;
            }
            if b.pressure.is_some() && b.energy.is_some() {
                return err(
                    key("pressure"),
                    "give the inflow's pressure or its energy, not both",
                );
            }
            if let Some(p) = b.pressure {
                non_negative(&key("pressure"), p.get())?;
            }
            if let Some(e) = b.energy {
                non_negative(&key("energy"), e.get())?;
            }
            if let Some(m) = &b.material
                && !s.material.iter().any(|x| &x.name == m)
            {
                return err(key("material"), format!("no material named {m:?}"));
            }
        } else {
            if let Some(p) = b.pressure
                && b.kind == BoundaryKind::Outflow
            {
                non_negative(&key("pressure"), p.get())?;
            }
            for (f, given) in [
                ("density", b.density.is_some()),
                ("velocity", b.velocity.is_some()),
                (
                    "pressure",
                    b.pressure.is_some() && b.kind != BoundaryKind::Outflow,
                ),
                ("energy", b.energy.is_some()),
                ("material", b.material.is_some()),
            ] {
                if given {
                    return err(
                        key(f),
                        "only inflow boundaries take a state (and outflow ones a back pressure)",
                    );
                }
            }
        }
        if geom == Geometry::Axisymmetric
            && b.side == Side::XLo
            && let MeshSpec::Box { lo, .. } = &s.mesh
            && lo[0].get() == 0.0
            && b.kind != BoundaryKind::Wall
        {
            return err(
                key("kind"),
                "x- lies on the symmetry axis r = 0, where only \"wall\" (zero radial velocity) is valid",
            );
        }
    }

    // [[load]]
    for (k, l) in s.load.iter().enumerate() {
        let key = |f: &str| format!("load[{k}].{f}");
        dims(&key("node"), l.node.len(), nd)?;
        dims(&key("velocity"), l.velocity.len(), nd)?;
        for (d, c) in l.velocity.iter().enumerate() {
            speed(&key(&format!("velocity[{d}]")), c.get())?;
        }
        positive(&key("until"), l.until.get())?;
    }

    non_negative("viscosity.linear", s.viscosity.linear)?;
    non_negative("viscosity.quadratic", s.viscosity.quadratic)?;
    non_negative("hourglass.kappa", s.hourglass.kappa)?;
    if s.hourglass.kappa > 1.0 {
        return err("hourglass.kappa", "must be <= 1");
    }

    if s.ale.enabled {
        if s.amr.max_levels > 1
            && s.ale.mode == Some(AleMode::Eulerian)
            && s.ale.every.is_some_and(|n| n > 1)
        {
            return err(
                "ale.every",
                "an Eulerian run on an AMR hierarchy remaps every cycle (a regrid builds the finer levels' initial mesh from the returned coarse one): leave ale.every out or set it to 1",
            );
        }
        if let Some(n) = s.ale.every
            && n == 0
        {
            return err("ale.every", "must be >= 1 (cycles between remaps)");
        }
        if let Some(d) = s.ale.distortion
            && !(d > 0.0 && d < 1.0)
        {
            return err(
                "ale.distortion",
                format!("must be in (0, 1): 1 - the smallest corner sine of a cell (got {d})"),
            );
        }
        if let Some(n) = s.ale.iterations
            && !(1..=100).contains(&n)
        {
            return err("ale.iterations", format!("must be in 1..=100 (got {n})"));
        }
        let mode = s.ale.mode.unwrap_or(AleMode::Relax);
        if mode == AleMode::Eulerian && s.material.len() > 1 {
            return err(
                "ale.mode",
                "an Eulerian mesh needs mixed cells when several materials meet, and this build has none: use mode = \"relax\" (material interfaces stay Lagrangian) or one material",
            );
        }
        if mode == AleMode::Eulerian && s.ale.distortion.is_some() {
            return err(
                "ale.distortion",
                "an Eulerian mesh returns to the initial mesh every `every` cycles; the distortion trigger is for mode = \"relax\"",
            );
        }
    }

    let a = &s.amr;
    if !(3..=MAX_RATIO).contains(&a.ratio) || a.ratio.is_multiple_of(2) {
        return err(
            "amr.ratio",
            format!(
                "must be 3, 5, 7 or 9: odd, so coarse nodes coincide with fine nodes, and at most {MAX_RATIO}, the largest the interlevel operators hold (got {})",
                a.ratio
            ),
        );
    }
    if a.max_levels == 0 {
        return err("amr.max_levels", "must be >= 1");
    }
    if a.max_levels > 8 {
        return err(
            "amr.max_levels",
            format!("must be at most 8 (got {})", a.max_levels),
        );
    }
    if a.regrid_interval == Some(0) {
        return err("amr.regrid_interval", "must be >= 1");
    }
    if let Some(e) = a.efficiency
        && !(e > 0.0 && e <= 1.0)
    {
        return err("amr.efficiency", format!("must be in (0, 1] (got {e})"));
    }
    if a.min_patch == Some(0) {
        return err("amr.min_patch", "must be >= 1");
    }
    if let (Some(lo), Some(hi)) = (a.min_patch, a.max_patch)
        && hi < lo
    {
        return err("amr.max_patch", "must not be below min_patch");
    }
    if let Some(m) = a.max_patch
        && i64::from(m) < i64::from(a.ratio)
    {
        return err("amr.max_patch", "must be at least the refinement ratio");
    }
    for (k, ind) in a.indicator.iter().enumerate() {
        let key = |f: &str| format!("amr.indicator[{k}].{f}");
        use crate::amr::tag::{Detector, TagField};
        if TagField::from_name(&ind.field).is_none() {
            let hint = name_hint(&ind.field, &TagField::ALL, "fields");
            return err(
                key("field"),
                format!("no indicator field \"{}\"{hint}", ind.field),
            );
        }
        let detector = match &ind.detector {
            None => Detector::default(),
            Some(d) => match Detector::from_name(d) {
                Some(det) => det,
                None => {
                    let hint = name_hint(d, &Detector::ALL, "detectors");
                    return err(key("detector"), format!("no detector \"{d}\"{hint}"));
                }
            },
        };
        // A threshold of 0 tags every cell whose indicator is not exactly 0.
        positive(&key("threshold"), ind.threshold)?;
        if detector == Detector::Lohner && ind.threshold >= 1.0 {
            return err(
                key("threshold"),
                format!(
                    "Löhner's indicator lies in [0, 1): a threshold of {} never tags",
                    ind.threshold
                ),
            );
        }
        if let Some(e) = ind.epsilon {
            positive(&key("epsilon"), e)?;
        }
        if let Some(f) = ind.level_factor {
            positive(&key("level_factor"), f)?;
        }
    }
    for (k, st) in a.static_boxes.iter().enumerate() {
        let key = |f: &str| format!("amr.static[{k}].{f}");
        if st.level == 0 || st.level >= a.max_levels {
            return err(
                key("level"),
                format!(
                    "must be between 1 and max_levels - 1 = {}",
                    a.max_levels.saturating_sub(1)
                ),
            );
        }
        dims(&key("box.lo"), st.region.lo.len(), nd)?;
        dims(&key("box.hi"), st.region.hi.len(), nd)?;
    }

    let o = &s.output;
    if o.history_every == 0 {
        return err("output.history_every", "must be >= 1");
    }
    for (name, v) in [
        ("output.fields_every", &o.fields_every),
        ("output.checkpoint_every", &o.checkpoint_every),
        ("output.rerun_every", &o.rerun_every),
    ] {
        if let Some(q) = v
            && !(q.get() > 0.0 && q.get().is_finite())
        {
            return err(name, "must be a positive time (us between files)");
        }
    }
    let mut probes = HashSet::new();
    for (k, p) in o.probe.iter().enumerate() {
        let key = |f: &str| format!("output.probe[{k}].{f}");
        if p.name.trim().is_empty() || p.name.contains(',') {
            return err(key("name"), "must be non-empty and contain no comma");
        }
        if !probes.insert(p.name.as_str()) {
            return err(
                key("name"),
                format!("probe \"{}\" is defined twice", p.name),
            );
        }
        match (&p.node, &p.cell) {
            (Some(v), None) => dims(&key("node"), v.len(), nd)?,
            (None, Some(v)) => dims(&key("cell"), v.len(), nd)?,
            _ => return err(key("node"), "give exactly one of node or cell"),
        }
    }
    study(s, nd)
}

/// `[study]`: metric names the scene can answer, at most once each; an
/// exact solution with a gas it can describe.
fn study(s: &Scene, nd: usize) -> R {
    let st = &s.study;
    let probes = super::study::probe_columns(s);
    let mut seen = HashSet::new();
    for (k, m) in st.metrics.iter().enumerate() {
        let key = format!("study.metrics[{k}]");
        if let Err(r) = super::study::metric_kind(m, &probes) {
            return err(key, r);
        }
        if !seen.insert(m.as_str()) {
            return err(key, format!("metric `{m}` is listed twice"));
        }
    }
    if st.reference == Some(StudyReference::Exact) && st.exact.is_none() {
        return err(
            "study.reference",
            "is \"exact\" but the scene has no [study.exact] solution",
        );
    }
    let Some(ex) = &st.exact else {
        return Ok(());
    };
    let gas = |g: f64| {
        if g > 1.0 && g.is_finite() {
            Ok(())
        } else {
            err("study.exact.gamma", format!("must be > 1 (got {g})"))
        }
    };
    let origin = |o: &Vec<Q<Length>>| {
        if o.is_empty() {
            Ok(())
        } else {
            dims("study.exact.origin", o.len(), nd)
        }
    };
    let axis = |a: Axis| {
        if a == Axis::Z && nd == 2 {
            err("study.exact.direction", "is z in a 2D scene")
        } else {
            Ok(())
        }
    };
    let spherical = |sym: Symmetry| {
        if sym == Symmetry::Spherical && s.scene.geometry == Geometry::Planar {
            err(
                "study.exact.symmetry",
                "spherical needs an axisymmetric or 3D scene (in plane strain a point is a line: cylindrical)",
            )
        } else {
            Ok(())
        }
    };
    match ex {
        ExactSpec::Riemann {
            gamma,
            left,
            right,
            direction,
            ..
        } => {
            gas(*gamma)?;
            axis(*direction)?;
            for (side, g) in [("left", left), ("right", right)] {
                positive(&format!("study.exact.{side}.density"), g.density.get())?;
                positive(&format!("study.exact.{side}.pressure"), g.pressure.get())?;
            }
            Ok(())
        }
        ExactSpec::Noh {
            symmetry,
            gamma,
            rho0,
            speed,
            origin: o,
            direction,
        } => {
            gas(*gamma)?;
            spherical(*symmetry)?;
            positive("study.exact.rho0", rho0.get())?;
            positive("study.exact.speed", speed.get())?;
            origin(o)?;
            axis(*direction)
        }
        ExactSpec::Sedov {
            symmetry,
            gamma,
            rho0,
            energy,
            origin: o,
            direction,
        } => {
            gas(*gamma)?;
            spherical(*symmetry)?;
            if *symmetry == Symmetry::Spherical && *gamma >= 7.0 {
                return err(
                    "study.exact.gamma",
                    "must be < 7 for the spherical Sedov solution",
                );
            }
            positive("study.exact.rho0", rho0.get())?;
            positive("study.exact.energy", *energy)?;
            origin(o)?;
            axis(*direction)
        }
    }
}

/// The triaxialities σ* = σ_m/σ̄ over which a Johnson–Cook failure strain
/// must be positive: uniaxial compression (−1/3) through plane-strain and
/// equibiaxial tension (2/3) to 1. Beyond (a spall plane's σ* of several) a
/// fit may reach zero, and a cell there fails at once, as it physically
/// does.
pub const JC_TRIAXIALITY: [f64; 2] = [-1.0 / 3.0, 1.0];

/// The largest plastic strain rate over the reference rate the rate term
/// of a Johnson–Cook failure strain must stay positive to (1e8: 1e8 /s
/// against the usual reference of 1 /s).
pub const JC_RATE_MAX: f64 = 1e8;

/// Whether the Johnson–Cook failure strain (eq. 10) of `d` is positive
/// over [`JC_TRIAXIALITY`], strain rates up to [`JC_RATE_MAX`] times the
/// reference and, with a temperature model, homologous temperatures in
/// [0, 1]. Otherwise every plastic cell in that range fails at its first
/// plastic step (its damage jumps by Δεp / 1e-12).
fn jc_failure_strain_positive(key: &str, d: [f64; 5], thermal: bool) -> R {
    let [d1, d2, d3, d4, d5] = d;
    // d1 + d2 exp(d3 σ*) is monotonic in σ*: its ends bound it.
    for s in JC_TRIAXIALITY {
        let f = d1 + d2 * (d3 * s).exp();
        if !(f > 0.0) {
            return err(
                format!("{key}.d1"),
                format!(
                    "the failure strain d1 + d2 exp(d3 σ*) is {f:.4} at triaxiality σ* = {s:.3}: it must be > 0 for σ* in [-1/3, 1], or every plastic cell there fails at once"
                ),
            );
        }
    }
    let rate = 1.0 + d4 * JC_RATE_MAX.ln();
    if !(rate > 0.0) {
        return err(
            format!("{key}.d4"),
            format!(
                "the rate factor 1 + d4 ln(rate/eps_dot0) is {rate:.4} at 1e8 times the reference rate: d4 must be > {:.4}",
                -1.0 / JC_RATE_MAX.ln()
            ),
        );
    }
    if thermal && !(1.0 + d5 > 0.0) {
        return err(
            format!("{key}.d5"),
            format!(
                "the temperature factor 1 + d5 T* is {:.4} at the melt temperature: d5 must be > -1",
                1.0 + d5
            ),
        );
    }
    Ok(())
}

/// What a 3D scene can ask for in this build: a box mesh; static AMR
/// levels without ALE or checkpoints; the Eulerian remap on one level with
/// closed faces (each refused with the key that asks for it).
fn validate_3d_scope(s: &Scene) -> R {
    if let MeshSpec::Annulus { .. } = s.mesh {
        return err(
            "mesh.kind",
            "3D annulus meshes are not in this build yet; a 3D scene is a box",
        );
    }
    if s.amr.max_levels > 1 {
        // 3D AMR is the static hierarchy (amr::hex_hierarchy) in this build.
        let why = "3D AMR in this build is static boxes ([[amr.static]], the hierarchy stays as built): tags, clustering and regrids on hexahedra are not yet";
        if !s.amr.indicator.is_empty() {
            return err("amr.indicator", why);
        }
        if s.ale.enabled {
            return err(
                "ale.enabled",
                "3D ALE runs on one level in this build (the remap of a 3D hierarchy is not yet): set amr.max_levels = 1 or ale.enabled = false",
            );
        }
        if s.output.checkpoint_every.is_some() {
            return err(
                "output.checkpoint_every",
                "checkpoints of 3D AMR runs are not in this build (a 3D hierarchy is not written yet)",
            );
        }
        for l in 1..s.amr.max_levels {
            if !s.amr.static_boxes.iter().any(|b| b.level == l) {
                return err(
                    "amr.static",
                    format!(
                        "level {l} has no box; {why} (amr.max_levels = {})",
                        s.amr.max_levels
                    ),
                );
            }
        }
    }
    if s.ale.enabled {
        if s.ale.mode != Some(AleMode::Eulerian) {
            return err(
                "ale.mode",
                "3D ALE is the Eulerian remap in this build (equipotential relaxation in 3D is not yet): set mode = \"eulerian\"",
            );
        }
        if s.ale.distortion.is_some() {
            return err(
                "ale.distortion",
                "a 3D Eulerian remap runs every ale.every cycles; the distortion trigger is 2D only",
            );
        }
        // A side without an entry is free.
        let open = "free faces are open in Eulerian mode, and 3D open faces are not in this build (material cannot flow in or out of a 3D block yet): use walls (symmetry planes), velocity or fixed faces, or run Lagrangian";
        let sides = [
            (Side::XLo, "x-"),
            (Side::XHi, "x+"),
            (Side::YLo, "y-"),
            (Side::YHi, "y+"),
            (Side::ZLo, "z-"),
            (Side::ZHi, "z+"),
        ];
        for (side, name) in sides {
            match s.boundary.iter().position(|b| b.side == side) {
                None => {
                    return err(
                        "boundary",
                        format!("side \"{name}\" has no entry, so it is free; {open}"),
                    );
                }
                Some(k) if s.boundary[k].kind == BoundaryKind::Free => {
                    return err(format!("boundary[{k}].kind"), open);
                }
                Some(_) => {}
            }
        }
    }
    Ok(())
}

/// Settings of a valid scene that have no effect, each as (key, reason):
/// an indicator on a field the scene never changes (damage without a
/// failure model, εp where nothing yields), AMR settings on one level, ALE
/// settings with ALE off, a failure model on a material that never yields.
/// The app prints them as notes; none stops a run (`--set
/// amr.max_levels=1` or `--set ale.enabled=false` on a scene that has those
/// tables is how a uniform or a Lagrangian run is asked for).
pub fn inert(s: &Scene) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let yields = |m: &MaterialSpec| {
        matches!(
            m.strength,
            Some(
                StrengthSpec::PerfectPlastic { .. }
                    | StrengthSpec::PowerLaw { .. }
                    | StrengthSpec::JohnsonCook { .. }
            )
        )
    };
    for (k, m) in s.material.iter().enumerate() {
        if m.failure.is_some() && !yields(m) {
            out.push((
                format!("material[{k}].failure"),
                format!(
                    "damage grows with plastic strain and \"{}\" does not yield: it never fails",
                    m.name
                ),
            ));
        }
    }
    let a = &s.amr;
    let one_level = a.max_levels <= 1;
    for (k, ind) in a.indicator.iter().enumerate() {
        let key = format!("amr.indicator[{k}].field");
        if one_level {
            out.push((
                format!("amr.indicator[{k}]"),
                "has no effect on one level (amr.max_levels = 1)".into(),
            ));
        } else if ind.field == "damage" && s.material.iter().all(|m| m.failure.is_none()) {
            out.push((
                key,
                "watches damage, and no material has a failure model: it never tags".into(),
            ));
        } else if ind.field == "eps_p" && !s.material.iter().any(yields) {
            out.push((
                key,
                "watches eps_p, and no material yields: it never tags".into(),
            ));
        }
    }
    // The keys given (`Some`) among `keys`, as one note ending `why`.
    let mut unused = |keys: &[(&str, bool)], why: &str| {
        let set: Vec<&str> = keys.iter().filter(|k| k.1).map(|k| k.0).collect();
        if let Some(first) = set.first() {
            let verb = if set.len() == 1 { "has" } else { "have" };
            out.push((
                first.to_string(),
                format!("{} {verb} no effect{why}", set.join(", ")),
            ));
        }
    };
    if one_level {
        unused(
            &[
                ("amr.regrid_interval", a.regrid_interval.is_some()),
                ("amr.buffer", a.buffer.is_some()),
                ("amr.efficiency", a.efficiency.is_some()),
                ("amr.min_patch", a.min_patch.is_some()),
                ("amr.max_patch", a.max_patch.is_some()),
                ("amr.subcycle", a.subcycle.is_some()),
                ("amr.skip_covered", a.skip_covered.is_some()),
                ("amr.coarsen", a.coarsen.is_some()),
                ("amr.look_ahead", a.look_ahead.is_some()),
            ],
            " on one level (amr.max_levels = 1)",
        );
    }
    let e = &s.ale;
    if !e.enabled {
        unused(
            &[
                ("ale.mode", e.mode.is_some()),
                ("ale.every", e.every.is_some()),
                ("ale.distortion", e.distortion.is_some()),
                ("ale.iterations", e.iterations.is_some()),
                ("ale.return_kinetic", e.return_kinetic.is_some()),
            ],
            ": ale.enabled is false",
        );
    }
    // A lean run recomputes the viscous forces where a patch lends its
    // corner forces: never in axisymmetric geometry (the corrector replaces
    // the area weights at n) nor in 3D (one block, its own kernels).
    if s.memory.lean {
        match s.scene.geometry {
            Geometry::Axisymmetric => out.push((
                "memory.lean".into(),
                "has no effect in axisymmetric geometry (every patch keeps its corner forces)"
                    .into(),
            )),
            Geometry::ThreeD => out.push((
                "memory.lean".into(),
                "has no effect in 3D (only the 2D kernels recompute their viscous forces)".into(),
            )),
            Geometry::Planar => {}
        }
    }
    out
}

/// The largest CFL number measured stable with the hourglass filter of
/// coefficient `kappa` (docs/verification.md, "Extremes"): in 2D the
/// paper's impact on 36×108 is stable at 0.9 and unstable at 0.93 with
/// κ = 0.1, stable at 0.96 and unstable at 0.98 with κ = 0.05, stable at
/// 1.0 with κ = 0 (so 1 − κ); in 3D (6×60×6) the max εp moves by 3–5%
/// at 0.7–0.8 and by 46% at 0.9 with κ = 0.1 (so 0.8 (1 − κ)/0.9).
pub fn stable_cfl(geometry: Geometry, kappa: f64) -> f64 {
    let two_d = (1.0 - kappa.max(0.0)).clamp(0.0, 1.0);
    if geometry == Geometry::ThreeD {
        if kappa > 0.0 { two_d * 0.8 / 0.9 } else { 0.8 }
    } else {
        two_d
    }
}

/// Settings of a valid scene that are not taken as given, each as (key,
/// reason): a CFL number above the stable limit measured for the
/// hourglass filter ([`stable_cfl`]), which the steps use instead (the
/// limit is measured on the paper's impact, not proved). Printed as notes.
pub fn risky(s: &Scene) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let limit = stable_cfl(s.scene.geometry, s.hourglass.kappa);
    if s.time.cfl > limit + 1e-12 {
        out.push((
            "time.cfl".to_string(),
            format!(
                "= {} is above {limit:.2}, the largest measured stable with the hourglass filter (κ = {}) in {}: the steps use {limit:.2} (above it the filter's damping makes the step unstable and spurious plastic strain grows){}",
                s.time.cfl,
                s.hourglass.kappa,
                if s.scene.geometry == Geometry::ThreeD { "3D" } else { "2D" },
                if s.hourglass.kappa > 0.0 { "; a smaller hourglass.kappa allows more" } else { "" }
            ),
        ));
    }
    out
}

#[cfg(test)]
mod inert_tests {
    use super::*;

    fn scene(extra: &str) -> Scene {
        let text = format!(
            r#"
[time]
t_end = 1.0
[[material]]
name = "gas"
rho0 = 1.0
eos = {{ kind = "ideal_gas", gamma = 1.4 }}
[mesh]
kind = "box"
lo = [0.0, 0.0]
hi = [1.0, 1.0]
cells = [4, 4]
[[region]]
material = "gas"
energy = 1.0
{extra}
"#
        );
        crate::scene::load(&text, &[]).expect("a valid scene")
    }

    fn keys(s: &Scene) -> Vec<String> {
        inert(s).into_iter().map(|(k, _)| k).collect()
    }

    #[test]
    fn bad_indicator_names_and_lohner_thresholds_are_refused() {
        let base = "[time]\nt_end = 1.0\n[[material]]\nname = \"gas\"\nrho0 = 1.0\n\
            eos = { kind = \"ideal_gas\", gamma = 1.4 }\n[mesh]\nkind = \"box\"\n\
            lo = [0.0, 0.0]\nhi = [1.0, 1.0]\ncells = [4, 4]\n[[region]]\nmaterial = \"gas\"\n\
            energy = 1.0\n[amr]\nmax_levels = 2\n[[amr.indicator]]\n";
        let issue = |ind: &str| match crate::scene::load(&format!("{base}{ind}"), &[]) {
            Err(SolverError::Scene(i)) => (i.key, i.reason),
            other => panic!("{ind}: {other:?}"),
        };
        let (k, r) = issue("field = \"densty\"\nthreshold = 0.1");
        assert_eq!(k, "amr.indicator[0].field");
        assert!(r.contains("did you mean \"density\""), "{r}");
        let (k, r) = issue("field = \"density\"\nthreshold = 0.1\ndetector = \"lohnr\"");
        assert_eq!(k, "amr.indicator[0].detector");
        assert!(r.contains("did you mean \"lohner\""), "{r}");
        let (_, r) = issue("field = \"density\"\nthreshold = 0.1\ndetector = \"gradient\"");
        assert!(r.contains("detectors: second_difference, lohner"), "{r}");
        let (k, r) = issue("field = \"density\"\nthreshold = 1.0\ndetector = \"lohner\"");
        assert_eq!(k, "amr.indicator[0].threshold");
        assert!(r.contains("never tags"), "{r}");
        // The same threshold with eq. 22 is fine, and Löhner's below 1.
        for ok in [
            "field = \"density\"\nthreshold = 1.0",
            "field = \"density\"\nthreshold = 0.5\ndetector = \"lohner\"",
        ] {
            assert!(
                crate::scene::load(&format!("{base}{ok}"), &[]).is_ok(),
                "{ok}"
            );
        }
    }

    #[test]
    fn settings_without_effect_are_named() {
        assert!(keys(&scene("")).is_empty());
        let amr = "[amr]\nmax_levels = 2\nratio = 3\n[[amr.indicator]]\nfield = \"damage\"\nthreshold = 0.1\n[[amr.indicator]]\nfield = \"eps_p\"\nthreshold = 0.1\n[[amr.indicator]]\nfield = \"density\"\nthreshold = 0.1";
        assert_eq!(
            keys(&scene(amr)),
            ["amr.indicator[0].field", "amr.indicator[1].field"]
        );
        let one = "[amr]\nmax_levels = 1\nbuffer = 2\nsubcycle = true\n[[amr.indicator]]\nfield = \"density\"\nthreshold = 0.1";
        let notes = inert(&scene(one));
        assert_eq!(notes.len(), 2, "{notes:?}");
        assert!(
            notes[1]
                .1
                .contains("amr.buffer, amr.subcycle have no effect")
        );
        // CFL above the hourglass filter's measured limit: a risk, not an
        // inert setting.
        let text = "[time]\nt_end = 1.0\ncfl = 0.95\n[[material]]\nname = \"gas\"\n\
            rho0 = 1.0\neos = { kind = \"ideal_gas\", gamma = 1.4 }\n[mesh]\nkind = \"box\"\n\
            lo = [0.0, 0.0]\nhi = [1.0, 1.0]\ncells = [4, 4]\n[[region]]\nmaterial = \"gas\"\nenergy = 1.0";
        let fast = crate::scene::load(text, &[]).expect("valid");
        assert_eq!(risky(&fast).len(), 1);
        assert!(risky(&scene("")).is_empty());
        assert!((stable_cfl(Geometry::Planar, 0.1) - 0.9).abs() < 1e-12);
        assert!((stable_cfl(Geometry::ThreeD, 0.1) - 0.8).abs() < 1e-12);
        let ale = "[ale]\nenabled = false\nevery = 3";
        assert_eq!(keys(&scene(ale)), ["ale.every"]);
        assert!(keys(&scene("[ale]\nenabled = true\nevery = 3")).is_empty());
    }
}
