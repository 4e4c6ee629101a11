//! The quantities of interest of `spall study`: metric names, parsed
//! against a scene (its probes), and checked at validation.

use super::schema::{Geometry, Scene};

/// What a study metric measures, parsed from its name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MetricKind {
    /// A figure of `summary.json`: `max_eps_p`, `max_damage`,
    /// `max_pressure`, `max_density`, `failed_cells`, `fragments`,
    /// `first_failure_time`.
    Summary(&'static str, &'static str),
    /// A probe column's value at the end (`tip.y`).
    ProbeFinal(String),
    /// A probe column's largest value over the history (`max(tip.y)`).
    ProbeMax(String),
    /// A probe column's smallest value over the history (`min(tip.y)`).
    ProbeMin(String),
    /// The L1 norm of a cell field's difference from the reference
    /// (`l1_rho`, `l1_p`, `l1_e`, `l1_eps_p`, `l1_damage`): the volume-weighted
    /// mean of |f − f_ref|.
    L1(&'static str),
}

/// The `summary.json` figures a metric can name: (metric, section, key).
pub const SUMMARY_METRICS: [(&str, &str, &str); 7] = [
    ("max_eps_p", "max", "eps_p"),
    ("max_damage", "max", "damage"),
    ("max_pressure", "max", "pressure"),
    ("max_density", "max", "density"),
    ("failed_cells", "failure", "failed_cells"),
    ("fragments", "failure", "fragments"),
    ("first_failure_time", "failure", "first_failure_time"),
];

/// The cell fields an `l1_` metric can name (the columns of `cells.csv`).
pub const L1_FIELDS: [&str; 5] = ["rho", "p", "e", "eps_p", "damage"];

/// The probe columns of the scene (`<name>.x`, ... as in `history.csv`).
pub fn probe_columns(scene: &Scene) -> Vec<String> {
    let three = scene.scene.geometry == Geometry::ThreeD;
    let mut cols = Vec::new();
    for p in &scene.output.probe {
        let qs: &[&str] = match (p.node.is_some(), three) {
            (true, false) => &["x", "y", "u", "v"],
            (true, true) => &["x", "y", "z", "u", "v", "w"],
            (false, _) => &["p", "rho", "eps_p", "damage"],
        };
        cols.extend(qs.iter().map(|q| format!("{}.{q}", p.name)));
    }
    cols
}

/// Parse a metric name against the scene's probe columns, or say why it is
/// not one.
pub fn metric_kind(name: &str, probes: &[String]) -> Result<MetricKind, String> {
    if let Some(&(_, section, key)) = SUMMARY_METRICS.iter().find(|m| m.0 == name) {
        return Ok(MetricKind::Summary(section, key));
    }
    if let Some(field) = name.strip_prefix("l1_") {
        // The fields' long names too (`l1_density` is `l1_rho`).
        let field = match field {
            "density" => "rho",
            "pressure" => "p",
            "energy" | "internal_energy" => "e",
            other => other,
        };
        return L1_FIELDS
            .iter()
            .find(|f| **f == field)
            .map(|f| MetricKind::L1(f))
            .ok_or_else(|| {
                format!(
                    "unknown field `{field}` of `l1_`: one of {}",
                    L1_FIELDS.join(", ")
                )
            });
    }
    let (inner, wrap): (&str, fn(String) -> MetricKind) =
        if let Some(x) = name.strip_prefix("max(").and_then(|x| x.strip_suffix(')')) {
            (x, MetricKind::ProbeMax)
        } else if let Some(x) = name.strip_prefix("min(").and_then(|x| x.strip_suffix(')')) {
            (x, MetricKind::ProbeMin)
        } else {
            (name, MetricKind::ProbeFinal)
        };
    if probes.iter().any(|p| p == inner) {
        return Ok(wrap(inner.to_string()));
    }
    let summary: Vec<&str> = SUMMARY_METRICS.iter().map(|m| m.0).collect();
    Err(format!(
        "unknown metric `{name}`: one of {}, l1_<{}>, or a probe column{}{}",
        summary.join(", "),
        L1_FIELDS.join("|"),
        if probes.is_empty() {
            " (the scene has no probes)"
        } else {
            ": "
        },
        probes.join(", ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metric_names_parse_and_bad_ones_say_why() {
        let probes = vec!["tip.y".to_string()];
        assert_eq!(
            metric_kind("max_eps_p", &probes),
            Ok(MetricKind::Summary("max", "eps_p"))
        );
        assert_eq!(metric_kind("l1_rho", &probes), Ok(MetricKind::L1("rho")));
        assert_eq!(
            metric_kind("l1_density", &probes),
            Ok(MetricKind::L1("rho"))
        );
        assert_eq!(metric_kind("l1_pressure", &probes), Ok(MetricKind::L1("p")));
        assert_eq!(
            metric_kind("max(tip.y)", &probes),
            Ok(MetricKind::ProbeMax("tip.y".into()))
        );
        assert_eq!(
            metric_kind("tip.y", &probes),
            Ok(MetricKind::ProbeFinal("tip.y".into()))
        );
        assert!(metric_kind("l1_speed", &probes).is_err());
        let e = metric_kind("tip.x", &probes).expect_err("no such probe column");
        assert!(e.contains("tip.y"), "{e}");
    }
}
