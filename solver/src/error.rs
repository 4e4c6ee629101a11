//! The solver's one error type.
//!
//! Two families: a scene that cannot be run (names the key and the reason, with
//! the byte span in the scene text when known), and a numerical failure during a
//! run (names the level, patch, cell, time and the offending values). A numerical
//! failure never leaves a half-updated state behind: the step that failed is
//! discarded and the simulation still holds the last good state.

use std::fmt;

/// Where in the hierarchy a cell lives, and where it is in space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellLoc {
    /// Refinement level (0 = coarsest).
    pub level: usize,
    /// Patch number within the level.
    pub patch: usize,
    /// Cell index in the level's index space.
    pub cell: [i64; 2],
    /// Cell centroid at the last good state (cm); NaN when the hierarchy
    /// no longer has the cell (a regrid removed it).
    pub centroid: [f64; 2],
}

impl fmt::Display for CellLoc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.centroid.iter().any(|c| c.is_nan()) {
            return write!(f, "a cell a regrid has since removed");
        }
        write!(
            f,
            "level {}, patch {}, cell ({}, {}) near ({:.6e}, {:.6e})",
            self.level, self.patch, self.cell[0], self.cell[1], self.centroid[0], self.centroid[1]
        )
    }
}

/// Where a cell of a 3D block is: its index and centroid (cm) at the last
/// good state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellLoc3 {
    /// Cell index (i, j, k).
    pub cell: [i64; 3],
    /// Centroid.
    pub centroid: [f64; 3],
}

impl fmt::Display for CellLoc3 {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (c, x) = (self.cell, self.centroid);
        write!(
            f,
            "cell ({}, {}, {}) near ({:.6e}, {:.6e}, {:.6e})",
            c[0], c[1], c[2], x[0], x[1], x[2]
        )
    }
}

/// `s` as it may appear in a message: at most `max` bytes (cut at a
/// character boundary), a longer text ending in `…` and its length, so that
/// a 100 KB value is not echoed back whole.
pub fn clip(s: &str, max: usize) -> String {
    if s.len() <= max {
        return s.to_string();
    }
    let mut end = max;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}… ({} bytes)", &s[..end], s.len())
}

/// `s` with every word (a run without spaces) longer than `max` bytes
/// clipped by [`clip`]: a reason that quotes a 100 KB value keeps its words
/// and loses the value's bulk.
pub fn clip_words(s: &str, max: usize) -> String {
    if s.len() <= max {
        return s.to_string();
    }
    s.split(' ')
        .map(|w| clip(w, max))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The longest key or `--set` override a message quotes in full.
pub const QUOTE_MAX: usize = 200;

/// A problem in a scene: which key, why, and where in the text.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneIssue {
    /// Dotted path of the key, e.g. `material[0].eos.k` (empty for the whole file).
    pub key: String,
    /// What is wrong, in words a user can act on.
    pub reason: String,
    /// Byte range in the scene text, when the key appears in the file.
    pub span: Option<(usize, usize)>,
    /// The `--set` override the value came from, when it did not come from the file.
    pub from_override: Option<String>,
}

impl fmt::Display for SceneIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}", clip_words(&self.reason, QUOTE_MAX))?;
        } else {
            write!(
                f,
                "`{}`: {}",
                clip(&self.key, QUOTE_MAX),
                clip_words(&self.reason, QUOTE_MAX)
            )?;
        }
        if let Some(o) = &self.from_override {
            write!(f, " (from --set {})", clip(o, QUOTE_MAX))?;
        }
        Ok(())
    }
}

/// Every error the solver reports.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SolverError {
    /// The scene is invalid or asks for something this build cannot do.
    #[error("invalid scene: {0}")]
    Scene(SceneIssue),

    /// A checkpoint does not fit the scene it is restored into.
    #[error("the checkpoint does not fit this scene: {0}")]
    Restart(String),

    /// A steering command the current run cannot honour (workbench).
    #[error("{0}")]
    Steering(String),

    /// What another rank of a distributed run failed with (every rank
    /// reports the same failure: the first in patch order).
    #[error("{message}")]
    OnRank {
        /// The rank that failed.
        rank: usize,
        /// Its error, as it reads.
        message: String,
        /// Whether it is a numerical failure ([`SolverError::is_numerical`]).
        numerical: bool,
    },

    /// The ALE relaxation and remap failed (the state before it is kept).
    #[error("in the ALE remap: {0}")]
    Remap(Box<SolverError>),

    /// A cell's volume became zero or negative: the mesh tangled.
    #[error("non-positive cell volume {volume:.6e} at t = {t:.6e} us, {loc}: the mesh tangled")]
    NegativeVolume {
        /// The cell.
        loc: CellLoc,
        /// Time of the failed step's end (us).
        t: f64,
        /// The volume reached (cm^3, or cm^2 per unit depth in 2D planar).
        volume: f64,
    },

    /// A field took a non-finite value (NaN or infinity).
    #[error("non-finite {field} = {value} at t = {t:.6e} us, {loc}")]
    NonFinite {
        /// The cell.
        loc: CellLoc,
        /// Time of the failed step's end (us).
        t: f64,
        /// The field that went bad.
        field: &'static str,
        /// Its value.
        value: f64,
    },

    /// The equation of state was asked for a state outside its range.
    #[error("{what} at t = {t:.6e} us, {loc} (density {density:.6e} g/cm^3)")]
    EosRange {
        /// The cell.
        loc: CellLoc,
        /// Time (us).
        t: f64,
        /// Density reached.
        density: f64,
        /// Which limit was crossed.
        what: &'static str,
    },

    /// A step of a 3D block failed at a cell (tangled mesh, inverted
    /// corner, non-finite state) and the retries with smaller steps did too.
    #[error("{what} at t = {t:.6e} us, {loc}")]
    Cell3 {
        /// The cell.
        loc: CellLoc3,
        /// Time of the failed step's end (us).
        t: f64,
        /// What went wrong, with the values.
        what: String,
    },

    /// The stable time step of a 3D block fell below the floor `dt_min`.
    #[error(
        "time step collapsed: dt = {dt:.6e} us < dt_min = {dt_min:.6e} us at t = {t:.6e} us, limited by {loc}"
    )]
    TimestepCollapse3 {
        /// The cell that limits the step.
        loc: CellLoc3,
        /// Current time (us).
        t: f64,
        /// The step that would be needed (us).
        dt: f64,
        /// The floor (us).
        dt_min: f64,
    },

    /// The stable time step fell below the floor `dt_min`.
    #[error(
        "time step collapsed: dt = {dt:.6e} us < dt_min = {dt_min:.6e} us at t = {t:.6e} us, limited by {loc} (sound speed {sound_speed:.6e} cm/us, viscosity {viscosity:.6e} Mbar, length {length:.6e} cm)"
    )]
    TimestepCollapse {
        /// The cell that limits the step.
        loc: CellLoc,
        /// Current time (us).
        t: f64,
        /// The step that would be needed (us).
        dt: f64,
        /// The floor (us).
        dt_min: f64,
        /// The limiting cell's sound speed.
        sound_speed: f64,
        /// The limiting cell's artificial viscosity.
        viscosity: f64,
        /// The limiting cell's length scale.
        length: f64,
    },
}

impl SolverError {
    /// A scene error for `key` with a reason and no span yet.
    pub fn scene(key: impl Into<String>, reason: impl Into<String>) -> Self {
        SolverError::Scene(SceneIssue {
            key: key.into(),
            reason: reason.into(),
            span: None,
            from_override: None,
        })
    }

    /// Whether the error is a numerical failure of a run (exit status 3) rather
    /// than a bad scene (exit status 2).
    pub fn is_numerical(&self) -> bool {
        match self {
            SolverError::OnRank { numerical, .. } => *numerical,
            _ => !matches!(
                self,
                SolverError::Scene(_) | SolverError::Steering(_) | SolverError::Restart(_)
            ),
        }
    }
}

/// Result alias for the solver.
pub type Result<T, E = SolverError> = std::result::Result<T, E>;
