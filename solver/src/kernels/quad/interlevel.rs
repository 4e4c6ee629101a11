//! Interlevel cell operators on quadrilaterals (paper eq. 16–21): the
//! refinement of one coarse cell into its r×r fine cells (van Leer-limited
//! slopes in each logical direction with the conservative bases of eq. 17–20)
//! and the coarsening of an r×r block of fine cells into its coarse cell
//! (eq. 21). Each sees the coarse patch and the fine patch it is handed and
//! nothing else; the level drivers (which cells, which patches, in what
//! order) are `amr::interlevel`.

use super::lagrange::volume::quad_volume;
use crate::material::Material;
use crate::mesh::patch::Patch;

/// The largest refinement ratio these operators hold: the r² fine cells of
/// a coarse cell are kept in fixed arrays (no allocation per cell).
pub const MAX_RATIO: usize = 9;

/// The most fine cells of one coarse cell, `MAX_RATIO`².
const MAX_FINE: usize = MAX_RATIO * MAX_RATIO;

/// Bilinear weights at (ξ, η) ∈ [0, 1]² for the corners SW, SE, NE, NW.
#[inline]
pub fn bilinear_weights(xi: f64, eta: f64) -> [f64; 4] {
    [
        (1.0 - xi) * (1.0 - eta),
        xi * (1.0 - eta),
        xi * eta,
        (1.0 - xi) * eta,
    ]
}

/// Van Leer's harmonic limited slope of three values (zero at an extremum).
#[inline]
pub fn van_leer(minus: f64, centre: f64, plus: f64) -> f64 {
    let a = centre - minus;
    let b = plus - centre;
    if a * b <= 0.0 {
        0.0
    } else {
        2.0 * a * b / (a + b)
    }
}

/// Sub-cell offsets of an r×r refinement in coarse-cell units, from −(r−1)/2r to
/// (r−1)/2r.
#[inline]
fn offset(a: i64, r: i64) -> f64 {
    (a as f64 + 0.5) / r as f64 - 0.5
}

/// Refine cell (`ci`, `cj`) of the coarse patch `cp` (level index `cg`) into
/// its r×r cells of `fine`, whose node positions are in place (eq. 16–20):
/// density and the history variables by volume, energy by mass, with limited
/// slopes, zero across a material boundary, εp and D kept non-negative, and
/// failure recomputed from the damage (eq. 11).
#[allow(clippy::too_many_arguments)]
pub fn refine_cell(
    cp: &Patch,
    ci: isize,
    cj: isize,
    r: i64,
    cg: [i64; 2],
    materials: &[Material],
    rz: bool,
    fine: &mut Patch,
) {
    let ce = cp.ext;
    let cc = ce.cell(ci, cj);
    let mat = cp.cell.material[cc];
    let m_c = cp.cell.mass[cc];
    // Limited slope of a coarse field in each logical direction, zero across a
    // material boundary.
    let slope = |f: &[f64]| -> [f64; 2] {
        let same = |i: isize, j: isize| cp.cell.material[ce.cell(i, j)] == mat;
        let mut s = [0.0; 2];
        for (d, (di, dj)) in [(1isize, 0isize), (0, 1)].into_iter().enumerate() {
            if same(ci - di, cj - dj) && same(ci + di, cj + dj) {
                s[d] = van_leer(
                    f[ce.cell(ci - di, cj - dj)],
                    f[cc],
                    f[ce.cell(ci + di, cj + dj)],
                );
            }
        }
        s
    };
    let fe = fine.ext;
    let n = (r * r) as usize;
    let mut vol = [0.0f64; MAX_FINE];
    let mut off = [[0.0f64; 2]; MAX_FINE];
    let mut idx = [0usize; MAX_FINE];
    debug_assert!(n <= MAX_FINE, "ratio up to MAX_RATIO");
    let mut k = 0;
    for b in 0..r {
        for a in 0..r {
            let g = [cg[0] * r + a, cg[1] * r + b];
            let (i, j) = fine.local(g);
            let c = fe.cell(i, j);
            let nd = fe.cell_nodes(i, j);
            let xs = nd.map(|q| fine.node.x_0[q]);
            let ys = nd.map(|q| fine.node.y_0[q]);
            vol[k] = if rz {
                quad_volume::<true>(&xs, &ys)
            } else {
                quad_volume::<false>(&xs, &ys)
            };
            off[k] = [offset(a, r), offset(b, r)];
            idx[k] = c;
            k += 1;
        }
    }
    let vsum: f64 = vol[..n].iter().sum();
    // Basis-weighted mean offsets (volume, then mass).
    let mean = |w: &[f64]| -> [f64; 2] {
        let ws: f64 = w[..n].iter().sum();
        let mut m = [0.0; 2];
        for q in 0..n {
            m[0] += w[q] * off[q][0] / ws;
            m[1] += w[q] * off[q][1] / ws;
        }
        m
    };
    let mv = mean(&vol);
    // Density by volume, then masses rescaled to the coarse mass exactly.
    let sr = slope(&cp.cell.density_0);
    let rho_c = cp.cell.density_0[cc];
    let mut mass = [0.0f64; MAX_FINE];
    for q in 0..n {
        let rho = rho_c + sr[0] * (off[q][0] - mv[0]) + sr[1] * (off[q][1] - mv[1]);
        mass[q] = rho.max(0.0) * vol[q];
    }
    let msum: f64 = mass[..n].iter().sum();
    for q in 0..n {
        mass[q] = if msum > 0.0 {
            mass[q] * m_c / msum
        } else {
            m_c * vol[q] / vsum
        };
    }
    // Energy by mass.
    let mm = mean(&mass);
    let se = slope(&cp.cell.energy_0);
    let e_c = cp.cell.energy_0[cc];
    // Kinetic energy the bilinear velocities lose, per coarse cell, with the
    // corner-mass definition of kinetic energy (m/4 per corner).
    // History variables by volume.
    let strength = cp.cell.strength.as_ref().map(|s| {
        let sxx = slope(&s.stress_xx_0);
        let syy = slope(&s.stress_yy_0);
        let sxy = slope(&s.stress_xy_0);
        // Positivity of εp and damage: shrink the slope until the lowest
        // sub-cell value is ≥ 0.
        let positive = |value: f64, sl: [f64; 2]| {
            let mut lowest = 0.0f64;
            for q in 0..n {
                lowest = lowest.min(sl[0] * (off[q][0] - mv[0]) + sl[1] * (off[q][1] - mv[1]));
            }
            if value + lowest < 0.0 && lowest < 0.0 {
                let f = (value / -lowest).clamp(0.0, 1.0);
                [sl[0] * f, sl[1] * f]
            } else {
                sl
            }
        };
        let ep = s.eps_p_0[cc];
        let sep = positive(ep, slope(&s.eps_p_0));
        let dc = s.damage(cc);
        let sd = if s.has_damage() {
            positive(dc, slope(&s.damage_0))
        } else {
            [0.0; 2]
        };
        (
            [
                s.stress_xx_0[cc],
                s.stress_yy_0[cc],
                s.stress_xy_0[cc],
                ep,
                dc,
            ],
            [sxx, syy, sxy, sep, sd],
            s.failure_scale(cc),
        )
    });
    let m = &materials[mat as usize];
    for q in 0..n {
        let c = idx[q];
        let rho = mass[q] / vol[q];
        let e = e_c + se[0] * (off[q][0] - mm[0]) + se[1] * (off[q][1] - mm[1]);
        fine.cell.material[c] = mat;
        fine.cell.mass[c] = mass[q];
        fine.cell.volume_0[c] = vol[q];
        fine.cell.density_0[c] = rho;
        fine.cell.energy_0[c] = e;
        if let (Some((base, sl, scale)), Some(fs)) = (strength, fine.cell.strength.as_mut()) {
            let d = [off[q][0] - mv[0], off[q][1] - mv[1]];
            let v = |k: usize| base[k] + sl[k][0] * d[0] + sl[k][1] * d[1];
            fs.stress_xx_0[c] = v(0);
            fs.stress_yy_0[c] = v(1);
            fs.stress_xy_0[c] = v(2);
            fs.eps_p_0[c] = v(3).max(0.0);
            fs.hardening_0[c] = m.strength.hardening(fs.eps_p_0[c]);
            fs.set_damage(c, v(4).max(0.0));
            // The scatter factor is the level-0 ancestor's: inject it.
            fs.set_failure_scale(c, scale);
        }
        // Failure from the interpolated damage (eq. 11), as the paper does.
        let st = m.eos.state(rho, e);
        crate::material::failure::set_pressure_with_failure(
            &mut fine.cell,
            c,
            m.failure.as_ref(),
            st.pressure,
        );
        fine.cell.sound_speed_0[c] = m.longitudinal_c2(rho, e).max(0.0).sqrt();
    }
}

/// What eq. 21 sums over the r×r block of fine cells under one coarse cell:
/// mass, mass times specific energy, volume, the corner kinetic energy, the
/// volume-weighted history (s_xx, s_yy, s_xy, εp, damage), and the
/// heaviest material (the first of the heaviest, in order of appearance).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockSums {
    /// Σ m.
    pub mass: f64,
    /// Σ m e.
    pub mass_energy: f64,
    /// Σ V.
    pub volume: f64,
    /// Σ over corners of m |u|² / 8.
    pub kinetic: f64,
    /// Σ V s_xx, V s_yy, V s_xy, V εp, V D (zero without strength).
    pub hist: [f64; 5],
    /// The heaviest material.
    pub material: u16,
}

/// The sums of eq. 21 over the r×r block of fine cells of `p` under coarse
/// cell `cg` (the fine patch holds the whole block: it is a union of coarse
/// cells). `mat_mass` is the caller's buffer.
pub fn block_sums(p: &Patch, r: i64, cg: [i64; 2], mat_mass: &mut Vec<(u16, f64)>) -> BlockSums {
    let (mut m, mut me, mut v, mut ke_f) = (0.0, 0.0, 0.0, 0.0);
    let mut hist = [0.0f64; 5];
    // Mass per material in order of appearance (the first of the heaviest
    // wins); the caller's buffer, so no allocation per coarse cell.
    mat_mass.clear();
    // Row by row, each row's cells (and the node rows beside them) as slices.
    let ru = r as usize;
    let (fi0, fj0) = p.local([cg[0] * r, cg[1] * r]);
    let (fc, st) = (&p.cell, p.cell.strength.as_ref());
    for b in 0..r as isize {
        let c0 = p.ext.cell(fi0, fj0 + b);
        let cells = c0..c0 + ru;
        let (mass, vol, energy) = (
            &fc.mass[cells.clone()],
            &fc.volume_0[cells.clone()],
            &fc.energy_0[cells.clone()],
        );
        let material = &fc.material[cells.clone()];
        let corners = p.row_corners(fi0, fj0 + b, ru);
        for a in 0..ru {
            let mf = mass[a];
            let vf = vol[a];
            m += mf;
            me += mf * energy[a];
            v += vf;
            for (u, w) in corners.of(a) {
                ke_f += 0.125 * mf * (u.powi(2) + w.powi(2));
            }
            if let Some(s) = st {
                let c = c0 + a;
                hist[0] += vf * s.stress_xx_0[c];
                hist[1] += vf * s.stress_yy_0[c];
                hist[2] += vf * s.stress_xy_0[c];
                hist[3] += vf * s.eps_p_0[c];
                hist[4] += vf * s.damage(c);
            }
            let mat = material[a];
            match mat_mass.iter_mut().find(|x| x.0 == mat) {
                Some(x) => x.1 += mf,
                None => mat_mass.push((mat, mf)),
            }
        }
    }
    let material = mat_mass
        .iter()
        .fold((0u16, -1.0), |best, x| if x.1 > best.1 { *x } else { best })
        .0;
    BlockSums {
        mass: m,
        mass_energy: me,
        volume: v,
        kinetic: ke_f,
        hist,
        material,
    }
}

/// Cell (`ci`, `cj`) of the coarse patch `cp`, whose nodes are synchronised
/// already, from the sums `s` of its fine cells (eq. 21): their mass and
/// internal energy plus the kinetic energy the averaged velocities lose,
/// their volume-weighted history, the heaviest material, and their total
/// volume (the difference from the coarse quad kept as its volume defect).
pub fn finish_coarse_cell(
    s: &BlockSums,
    materials: &[Material],
    rz: bool,
    cp: &mut Patch,
    ci: isize,
    cj: isize,
) {
    let (m, me, v, ke_f, hist) = (s.mass, s.mass_energy, s.volume, s.kinetic, s.hist);
    let ext = cp.ext;
    let c = ext.cell(ci, cj);
    let nodes = ext.cell_nodes(ci, cj);
    let xs = nodes.map(|q| cp.node.x_0[q]);
    let ys = nodes.map(|q| cp.node.y_0[q]);
    let vol = if rz {
        quad_volume::<true>(&xs, &ys)
    } else {
        quad_volume::<false>(&xs, &ys)
    };
    let ke_c: f64 = nodes
        .iter()
        .map(|&q| 0.125 * m * (cp.node.u_0[q].powi(2) + cp.node.v_0[q].powi(2)))
        .sum();
    let mat = s.material;
    let e = (me + ke_f - ke_c) / m;
    // Volume consistency: the coarse cell stands for its fine cells, whose
    // edges bend where the quad's are straight, so it carries their total
    // volume, the difference held as its volume defect until the next
    // synchronisation; its density is then the fine cells' mean density.
    if cp.cell.volume_defect.is_empty() {
        cp.cell.volume_defect = vec![0.0; cp.cell.mass.len()];
    }
    cp.cell.volume_defect[c] = v - vol;
    let rho = m / v;
    cp.cell.material[c] = mat;
    cp.cell.mass[c] = m;
    cp.cell.volume_0[c] = v;
    cp.cell.density_0[c] = rho;
    cp.cell.energy_0[c] = e;
    let mt = &materials[mat as usize];
    if let Some(s) = cp.cell.strength.as_mut() {
        s.stress_xx_0[c] = hist[0] / v;
        s.stress_yy_0[c] = hist[1] / v;
        s.stress_xy_0[c] = hist[2] / v;
        s.eps_p_0[c] = hist[3] / v;
        s.hardening_0[c] = mt.strength.hardening(s.eps_p_0[c]);
        s.set_damage(c, hist[4] / v);
    }
    let st = mt.eos.state(rho, e);
    crate::material::failure::set_pressure_with_failure(
        &mut cp.cell,
        c,
        mt.failure.as_ref(),
        st.pressure,
    );
    cp.cell.sound_speed_0[c] = mt.longitudinal_c2(rho, e).max(0.0).sqrt();
}

/// Visit the (2h + 1)² block of fine nodes around fine node `fg` (level
/// index) of patch `p`, row by row: each with its storage index when it lies
/// in `p`'s node box, and its level index.
pub fn for_each_block_node(
    p: &Patch,
    fg: [i64; 2],
    h: i64,
    mut f: impl FnMut(Option<usize>, [i64; 2]),
) {
    let (fi, fj) = p.local(fg);
    let (fnx, fny) = (p.ext.nx as isize, p.ext.ny as isize);
    let h = h as isize;
    for b in -h..=h {
        for a in -h..=h {
            let (qi, qj) = (fi + a, fj + b);
            let inside = (0..=fnx).contains(&qi) && (0..=fny).contains(&qj);
            let g = [fg[0] + a as i64, fg[1] + b as i64];
            f(inside.then(|| p.ext.node(qi, qj)), g);
        }
    }
}

/// What eq. 21 takes from the fine level for one coarse node: the position
/// and velocity of the coincident fine node, and the nodal-mass sums of the
/// velocities of its (2h + 1)² block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeSums {
    /// Coincident fine node's x, y.
    pub x: [f64; 2],
    /// Coincident fine node's u, v.
    pub u: [f64; 2],
    /// Σ m u, Σ m v, Σ m over the block.
    pub sums: [f64; 3],
}

/// The sums of eq. 21 for the coarse node at fine node `fg` (level index)
/// of fine patch `p`, over the block of fine nodes within `h` of it: those
/// in `p`'s node box from its own arrays, the others as `outside` gives them
/// (the nodal mass, u and v of the node's owner, `None` where no fine patch
/// holds the node).
pub fn node_sums(
    p: &Patch,
    fg: [i64; 2],
    h: i64,
    mut outside: impl FnMut([i64; 2]) -> Option<[f64; 3]>,
) -> NodeSums {
    let (fi, fj) = p.local(fg);
    let fnode = p.ext.node(fi, fj);
    let (mut mu, mut mv, mut ms) = (0.0, 0.0, 0.0);
    for_each_block_node(p, fg, h, |inside, g| {
        let [m, u, v] = match inside {
            Some(qn) => [p.node.mass[qn], p.node.u_0[qn], p.node.v_0[qn]],
            None => match outside(g) {
                Some(q) => q,
                None => return,
            },
        };
        mu += m * u;
        mv += m * v;
        ms += m;
    });
    NodeSums {
        x: [p.node.x_0[fnode], p.node.y_0[fnode]],
        u: [p.node.u_0[fnode], p.node.v_0[fnode]],
        sums: [mu, mv, ms],
    }
}
