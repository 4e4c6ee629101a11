//! Where a fine patch takes its values on the coarser level (paper §4.3),
//! and the copy that brings them: the coarse cell and bilinear weights of
//! each interface node and of each ghost node no patch of the fine level
//! covers, and the coarse cell of each such ghost cell ([`CoarseLinks`],
//! built by `interlevel::coarse_links` at every regrid from the boxes
//! alone, so every rank can build every patch's). The coarse nodes and cells
//! they read are listed once each; `interlevel::refresh` copies their values
//! into the fine patch's [`CoarseHalo`] — from the coarse patches this rank
//! owns directly, from the others' through messages — and the
//! interpolations read the halo, never a coarse patch.

/// A value interpolated from a coarse cell's four nodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoarseSource {
    /// The coarse cell's nodes (SW, SE, NE, NW), as entries of
    /// [`CoarseLinks::nodes`] (and of the halo's nodes).
    pub nodes: [u32; 4],
    /// Bilinear weights.
    pub w: [f64; 4],
}

/// The coarse sources of a fine patch: of its interface nodes (whose motion
/// the coarse level prescribes), and of its ghost nodes and ghost cells that no
/// patch of the fine level covers but that lie in the domain.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoarseLinks {
    /// The source of each interface node, in the order of the patch's
    /// [`crate::bc::Interface::nodes`].
    pub interface: Vec<CoarseSource>,
    /// Ghost node storage index and its source.
    pub ghost_nodes: Vec<(usize, CoarseSource)>,
    /// Ghost cell storage index and its coarse cell (an entry of `cells`).
    pub ghost_cells: Vec<(usize, u32)>,
    /// The coarse nodes the sources read: (coarse patch, storage index),
    /// ascending, each once.
    pub nodes: Vec<(u32, u32)>,
    /// The coarse cells the ghost cells take: (coarse patch, storage index),
    /// ascending, each once.
    pub cells: Vec<(u32, u32)>,
}

/// Number of values the halo keeps per coarse node: x, y, u, v at the coarse
/// level's previous time level (its `_1` arrays after a commit) and current
/// one, in that order per field.
pub const NODE_VALUES: usize = 8;
/// Offsets of x, y, u, v in a halo node (the previous time level; the
/// current one follows).
pub const X: usize = 0;
/// See [`X`].
pub const Y: usize = 2;
/// See [`X`].
pub const U: usize = 4;
/// See [`X`].
pub const V: usize = 6;
/// Number of values the halo keeps per coarse cell: density, pressure, sound
/// speed, energy, material, and (zero without strength) s_xx, s_yy, s_xy,
/// εp, damage, at the current time level.
pub const CELL_VALUES: usize = 10;

/// The coarse values a fine patch reads, in the order of its links'
/// `nodes` and `cells`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoarseHalo {
    /// Per coarse node: see [`NODE_VALUES`].
    pub nodes: Vec<[f64; NODE_VALUES]>,
    /// Per coarse cell: see [`CELL_VALUES`].
    pub cells: Vec<[f64; CELL_VALUES]>,
}

impl CoarseHalo {
    /// Node field `f` ([`X`], [`Y`], [`U`], [`V`]) interpolated at `s`,
    /// (1 − θ)·previous + θ·current at each corner.
    #[inline]
    pub fn interp(&self, s: &CoarseSource, f: usize, theta: f64) -> f64 {
        self.interp_levels(s, f, f + 1, theta)
    }

    /// Node field `f` at the coarse level's current time level, interpolated
    /// at `s` (the arithmetic of [`CoarseHalo::interp`] with θ = 1 and the
    /// current level for both).
    #[inline]
    pub fn interp_current(&self, s: &CoarseSource, f: usize) -> f64 {
        self.interp_levels(s, f + 1, f + 1, 1.0)
    }

    /// (1 − θ)·value `old` + θ·value `new` of each corner, weighted.
    #[inline]
    fn interp_levels(&self, s: &CoarseSource, old: usize, new: usize, theta: f64) -> f64 {
        let mut v = 0.0;
        for k in 0..4 {
            let e = &self.nodes[s.nodes[k] as usize];
            v += s.w[k] * ((1.0 - theta) * e[old] + theta * e[new]);
        }
        v
    }
}

/// The values of coarse node `n` of patch `p` for the halo.
pub fn node_values(p: &crate::mesh::patch::Patch, n: usize) -> [f64; NODE_VALUES] {
    let q = &p.node;
    [
        q.x_1[n], q.x_0[n], q.y_1[n], q.y_0[n], q.u_1[n], q.u_0[n], q.v_1[n], q.v_0[n],
    ]
}

/// The values of coarse cell `c` of patch `p` for the halo.
pub fn cell_values(p: &crate::mesh::patch::Patch, c: usize) -> [f64; CELL_VALUES] {
    let q = &p.cell;
    let mut v = [0.0; CELL_VALUES];
    v[..5].copy_from_slice(&[
        q.density_0[c],
        q.pressure_0[c],
        q.sound_speed_0[c],
        q.energy_0[c],
        f64::from(q.material[c]),
    ]);
    if let Some(s) = q.strength.as_ref() {
        v[5..].copy_from_slice(&[
            s.stress_xx_0[c],
            s.stress_yy_0[c],
            s.stress_xy_0[c],
            s.eps_p_0[c],
            s.damage(c),
        ]);
    }
    v
}

#[cfg(test)]
mod tests {
    use crate::Simulation;
    use crate::comm::threads::ThreadComm;
    use std::sync::Arc;

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// A two-level impact of several patches per level after a few steps;
    /// with `c`, both levels spread over its ranks by cell count, each rank
    /// keeping the fields of the patches it owns only (so a value read from
    /// another directly, not through a message, is out of bounds).
    fn two_levels(c: Option<&ThreadComm>) -> Simulation {
        let text = include_str!("../../../inputs/paper/impact_2d.toml");
        let set: Vec<String> = [
            "amr.max_levels=2",
            "mesh.cells=[8,24]",
            "mesh.max_patch=4",
            "amr.max_patch=9",
        ]
        .map(String::from)
        .to_vec();
        let mut sim = Simulation::from_text(text, &set).expect("scene");
        for _ in 0..5 {
            sim.step().expect("step");
        }
        let levels = &mut sim.hierarchy.levels;
        assert_eq!(levels.len(), 2);
        assert!(levels[0].patches.len() > 4 && levels[1].patches.len() > 2);
        if let Some(c) = c {
            for l in levels.iter_mut() {
                l.distribute(Arc::new(c.clone()));
                for (k, p) in l.patches.iter().enumerate() {
                    assert_eq!(p.holds_fields(), l.owns(k));
                }
            }
        }
        sim
    }

    /// The fine ghosts and interface targets of a two-level impact, from the
    /// halos emptied and refreshed over 1 to 4 ranks: on every fine patch a
    /// rank owns, the bits of one process.
    #[test]
    fn the_halo_brings_the_coarse_values_across_ranks() {
        let run = |c: Option<&ThreadComm>| {
            let mut sim = two_levels(c);
            let (c, f) = sim.hierarchy.levels.split_at_mut(1);
            let fine = &mut f[0];
            // What the steps left in the halos goes: all must come anew.
            for w in &mut fine.work {
                w.halo = super::CoarseHalo::default();
            }
            crate::amr::interlevel::refresh(&c[0], fine);
            let mut out = Vec::new();
            for k in 0..fine.patches.len() {
                if !fine.owns(k) {
                    continue;
                }
                let w = &fine.work[k];
                let p = &mut fine.patches[k];
                p.node.x_0.fill(0.0);
                p.cell.density_0.fill(0.0);
                crate::amr::interlevel::fill_ghosts_from_coarse(0.4, &w.links, &w.halo, p);
                let mut targets = Vec::new();
                crate::amr::interlevel::interface_targets(0.7, &w.links, &w.halo, &mut targets);
                let t: Vec<f64> = targets.iter().flatten().copied().collect();
                out.push((
                    k,
                    bits(&p.node.x_0),
                    bits(&p.node.u_0),
                    bits(&p.cell.density_0),
                    bits(&t),
                ));
            }
            out
        };
        let one = run(None);
        assert!(
            one.iter().any(|(_, _, _, _, t)| !t.is_empty()),
            "interface nodes"
        );
        for ranks in 1..=4 {
            let per_rank = ThreadComm::run(ranks, |c| run(Some(c)));
            let mut seen = 0;
            for patches in &per_rank {
                for got in patches {
                    let want = &one[got.0];
                    assert!(got == want, "{ranks} ranks: fine patch {} differs", got.0);
                    seen += 1;
                }
            }
            assert_eq!(seen, one.len(), "{ranks} ranks");
        }
    }

    /// Momentum reflux over 1 to 4 ranks, with impulses on every fine
    /// interface node: every owned coarse patch's and fine patch's
    /// velocities get the bits of one process.
    #[test]
    fn reflux_over_ranks_is_the_reflux_of_one_process() {
        let run = |c: Option<&ThreadComm>| {
            let mut sim = two_levels(c);
            let (c, f) = sim.hierarchy.levels.split_at_mut(1);
            let (coarse, fine) = (&mut c[0], &mut f[0]);
            for (k, w) in fine.work.iter_mut().enumerate() {
                for (q, imp) in w.bc.interface.impulse.iter_mut().enumerate() {
                    let a = (k * 31 + q) as f64;
                    *imp = [1e-6 * a.sin(), 1e-6 * a.cos()];
                }
            }
            crate::amr::interlevel::reflux(fine, 3, 0.01, &[], coarse);
            let mut out = Vec::new();
            for (l, level) in [&*coarse, &*fine].into_iter().enumerate() {
                for k in 0..level.patches.len() {
                    if level.owns(k) {
                        let n = &level.patches[k].node;
                        out.push(((l, k), bits(&n.u_0), bits(&n.v_0)));
                    }
                }
            }
            out
        };
        let one = run(None);
        for ranks in 1..=4 {
            let per_rank = ThreadComm::run(ranks, |c| run(Some(c)));
            let mut seen = 0;
            for patches in &per_rank {
                for got in patches {
                    let want = one.iter().find(|w| w.0 == got.0).expect("patch");
                    assert!(got == want, "{ranks} ranks: patch {:?} differs", got.0);
                    seen += 1;
                }
            }
            assert_eq!(seen, one.len(), "{ranks} ranks");
        }
    }

    /// Eq. 21 over 1 to 4 ranks: every owned coarse patch's nodes and cells
    /// get the bits of one process, the block nodes beyond a fine patch and
    /// the sums of fine patches on other ranks coming through messages.
    #[test]
    fn coarsening_over_ranks_is_the_coarsening_of_one_process() {
        let run = |c: Option<&ThreadComm>| {
            let mut sim = two_levels(c);
            let mats = sim.materials.clone();
            let (c, f) = sim.hierarchy.levels.split_at_mut(1);
            let (coarse, fine) = (&mut c[0], &f[0]);
            let updated = crate::amr::interlevel::coarsen_level(fine, 3, &mats, false, coarse);
            let mut out = Vec::new();
            for k in 0..coarse.patches.len() {
                if coarse.owns(k) {
                    let p = &coarse.patches[k];
                    let (n, q) = (&p.node, &p.cell);
                    out.push((
                        k,
                        [bits(&n.x_0), bits(&n.u_0), bits(&n.v_0)],
                        [
                            bits(&q.mass),
                            bits(&q.energy_0),
                            bits(&q.pressure_0),
                            bits(&q.volume_defect),
                        ],
                    ));
                }
            }
            (updated, out)
        };
        let (updated, one) = run(None);
        assert!(updated > 10, "{updated} coarse cells");
        for ranks in 1..=4 {
            let per_rank = ThreadComm::run(ranks, |c| run(Some(c)));
            let mut seen = 0;
            let mut total = 0;
            for (n, patches) in &per_rank {
                total += n;
                for got in patches {
                    let want = one.iter().find(|w| w.0 == got.0).expect("patch");
                    assert!(got == want, "{ranks} ranks: coarse patch {} differs", got.0);
                    seen += 1;
                }
            }
            assert_eq!((seen, total), (one.len(), updated), "{ranks} ranks");
        }
    }
}
