//! Ghost fill beyond the physical faces by mirror reflection (paper §3:
//! "ghost cells are created by a mirror reflection across the boundary").
//! Mirror values feed only stencils (the viscosity limiter, gradients); they
//! never act as forces (see `Patch::active`).

use super::FaceFill;
use crate::boxes::Domain;
use crate::mesh::fields::CellField;
use crate::mesh::patch::Patch;

/// Mirror-fill the ghost cells and nodes of `p` that lie beyond the physical
/// faces of `domain` (faces ordered x−, x+, y−, y+). X-faces first over all
/// rows, then y-faces over all columns, so corner regions come out mirrored
/// twice. Cell fields are copied evenly; node positions are point-reflected
/// through the boundary node, x_g = 2 x_b − x_m. Does not allocate.
pub fn fill_physical(
    p: &mut Patch,
    domain: &Domain<2>,
    faces: &[FaceFill; 4],
    cell_slots: &[CellField],
) {
    let ng = p.ext.ng as isize;
    for d in 0..2 {
        if domain.periodic[d] {
            continue;
        }
        for side in 0..2 {
            let face = faces[2 * d + side];
            let touches = if side == 0 {
                p.cells.lo[d] == domain.cells.lo[d]
            } else {
                p.cells.hi[d] == domain.cells.hi[d]
            };
            if !touches || face == FaceFill::Periodic {
                continue;
            }
            mirror(p, d, side, face, domain, ng, cell_slots);
        }
    }
}

/// The mirror image of boundary node b's neighbour m across b: position
/// point-reflected, velocity by the face's rule.
#[inline(always)]
fn ghost_node(
    face: FaceFill,
    (xb, yb): (f64, f64),
    (xm, ym): (f64, f64),
    (ub, vb): (f64, f64),
    (um, vm): (f64, f64),
) -> [f64; 4] {
    let (ug, vg) = match face {
        FaceFill::Free | FaceFill::Periodic => (um, vm),
        FaceFill::Inflow(s) => (s.velocity[0], s.velocity[1]),
        FaceFill::Clamp => (2.0 * ub - um, 2.0 * vb - vm),
        FaceFill::Reflect => {
            let (nx, ny) = (xb - xm, yb - ym);
            let l = (nx * nx + ny * ny).sqrt();
            if l > 0.0 {
                let (nx, ny) = (nx / l, ny / l);
                let rel = (um - ub) * nx + (vm - vb) * ny;
                (um - 2.0 * rel * nx, vm - 2.0 * rel * ny)
            } else {
                (um, vm)
            }
        }
    };
    [2.0 * xb - xm, 2.0 * yb - ym, ug, vg]
}

/// Set the ghost layer that starts at `g0` to `v`: `len` cells of a row
/// (y-faces, `d` = 1) or the same column position in every row of stride
/// `cs` (x-faces).
fn set_layer(arr: &mut [f64], d: usize, g0: usize, len: usize, cs: usize, v: f64) {
    if d == 1 {
        arr[g0..g0 + len].fill(v);
    } else {
        for row in arr.chunks_exact_mut(cs) {
            row[g0] = v;
        }
    }
}

/// Row `g` of `arr` (length `len`, mutable) beside rows `a` and `b` (read),
/// all three disjoint and `g` either before or after both.
fn rows3(
    arr: &mut [f64],
    g: usize,
    a: usize,
    b: usize,
    len: usize,
) -> (&mut [f64], &[f64], &[f64]) {
    let base = a.min(b);
    if g < base {
        let (lo, hi) = arr.split_at_mut(base);
        let hi: &[f64] = hi;
        (
            &mut lo[g..g + len],
            &hi[a - base..a - base + len],
            &hi[b - base..b - base + len],
        )
    } else {
        let (lo, hi) = arr.split_at_mut(g);
        let lo: &[f64] = lo;
        (&mut hi[..len], &lo[a..a + len], &lo[b..b + len])
    }
}

fn mirror(
    p: &mut Patch,
    d: usize,
    side: usize,
    face: FaceFill,
    domain: &Domain<2>,
    ng: isize,
    cell_slots: &[CellField],
) {
    let ext = p.ext;
    let n_cells = [ext.nx as isize, ext.ny as isize];
    // Local index range of the other direction, ghosts included.
    let o = 1 - d;
    let (o0, o1_cells, o1_nodes) = (-ng, n_cells[o] + ng - 1, n_cells[o] + ng);
    // Cell layers: boundary cell b (local), inward step `inw`.
    let (bcell, inw): (isize, isize) = if side == 0 {
        (0, 1)
    } else {
        (n_cells[d] - 1, -1)
    };
    // The domain's extent in d in local cell indices, to clamp partners.
    let dom_lo = (domain.cells.lo[d] - p.cells.lo[d]) as isize;
    let dom_hi = (domain.cells.hi[d] - p.cells.lo[d]) as isize;
    let at = |a: isize, b: isize| if d == 0 { (a, b) } else { (b, a) };
    // A layer of ghost cells is a row (y-faces, contiguous) or a column
    // (x-faces: the same position in every row of the storage, since the
    // layer spans the ghost rows too).
    let len = (o1_cells - o0 + 1) as usize;
    let cs = ext.cell_stride();
    for &f in cell_slots {
        let Some(arr) = p.cell.get_mut(f) else {
            continue;
        };
        for k in 0..ng {
            let ghost = bcell - inw * (k + 1);
            let partner = (bcell + inw * k).clamp(dom_lo, dom_hi);
            let (gi, gj) = at(ghost, o0);
            let (pi, pj) = at(partner, o0);
            let (g0, p0) = (ext.cell(gi, gj), ext.cell(pi, pj));
            if d == 1 {
                arr.copy_within(p0..p0 + len, g0);
            } else {
                for row in arr.chunks_exact_mut(cs) {
                    row[g0] = row[p0];
                }
            }
            // Beyond an inflow face the cells hold the inflowing state (at
            // rest in stress, undamaged); their geometry is the mirror's.
            if let FaceFill::Inflow(st) = face {
                let value = match f {
                    CellField::Density => Some(st.density),
                    CellField::Energy => Some(st.energy),
                    CellField::Pressure => Some(st.pressure),
                    CellField::SoundSpeed => Some(st.sound_speed),
                    CellField::StressXx
                    | CellField::StressYy
                    | CellField::StressXy
                    | CellField::EpsP
                    | CellField::Damage => Some(0.0),
                    CellField::Mass | CellField::Volume => None,
                };
                if let Some(v) = value {
                    set_layer(arr, d, g0, len, cs, v);
                }
            }
        }
    }
    // The inflow ghosts' mass is their density times their (mirrored)
    // volume, so the remap's fluxes and nodal masses see the inflowing state.
    if let FaceFill::Inflow(st) = face
        && cell_slots.contains(&CellField::Mass)
    {
        for k in 0..ng {
            let ghost = bcell - inw * (k + 1);
            let (gi, gj) = at(ghost, o0);
            let g0 = ext.cell(gi, gj);
            let cells = &mut p.cell;
            let (first, step, count) = if d == 1 {
                (g0, 1, len)
            } else {
                (g0, cs, cells.mass.len() / cs)
            };
            for c in (first..).step_by(step).take(count) {
                cells.mass[c] = st.density * cells.volume_0[c];
            }
        }
    }
    // Node layers: boundary node b, ghosts b − inw·k, partners b + inw·k.
    let bnode = if side == 0 { 0 } else { n_cells[d] };
    let nd_lo = dom_lo;
    let nd_hi = dom_hi + 1;
    let nf = &mut p.node;
    let ns = ext.node_stride();
    let nlen = (o1_nodes - o0 + 1) as usize;
    for k in 1..=ng {
        let ghost = bnode - inw * k;
        let partner = (bnode + inw * k).clamp(nd_lo, nd_hi);
        let first = |a: isize| {
            let (i, j) = at(a, o0);
            ext.node(i, j)
        };
        let (g0, m0, b0) = (first(ghost), first(partner), first(bnode));
        if d == 0 {
            // Columns: the ghost, partner and boundary nodes of every row.
            let rows = nf
                .x_0
                .chunks_exact_mut(ns)
                .zip(nf.y_0.chunks_exact_mut(ns))
                .zip(nf.u_0.chunks_exact_mut(ns))
                .zip(nf.v_0.chunks_exact_mut(ns));
            for (((x, y), u), v) in rows {
                let n = ghost_node(
                    face,
                    (x[b0], y[b0]),
                    (x[m0], y[m0]),
                    (u[b0], v[b0]),
                    (u[m0], v[m0]),
                );
                (x[g0], y[g0], u[g0], v[g0]) = (n[0], n[1], n[2], n[3]);
            }
        } else {
            // Rows: the ghost row beyond the partner and boundary rows.
            let (xg, xm, xb) = rows3(&mut nf.x_0, g0, m0, b0, nlen);
            let (yg, ym, yb) = rows3(&mut nf.y_0, g0, m0, b0, nlen);
            let (ug, um, ub) = rows3(&mut nf.u_0, g0, m0, b0, nlen);
            let (vg, vm, vb) = rows3(&mut nf.v_0, g0, m0, b0, nlen);
            for t in 0..nlen {
                let n = ghost_node(
                    face,
                    (xb[t], yb[t]),
                    (xm[t], ym[t]),
                    (ub[t], vb[t]),
                    (um[t], vm[t]),
                );
                (xg[t], yg[t], ug[t], vg[t]) = (n[0], n[1], n[2], n[3]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::boxes::IBox;

    #[test]
    fn mirror_reflects_positions_through_the_boundary_node() {
        let dom = Domain {
            cells: IBox::new([0, 0], [3, 2]),
            periodic: [false, false],
        };
        let mut p = crate::mesh::patch::with_global_index(dom.cells);
        fill_physical(&mut p, &dom, &[FaceFill::Free; 4], &[CellField::Energy]);
        // x_g(−k) = −k, x_g(4 + k) = 4 + k: a straight mesh continues straight.
        assert_eq!(p.node.x_0[p.ext.node(-2, 1)], -2.0);
        assert_eq!(p.node.x_0[p.ext.node(6, 1)], 6.0);
        assert_eq!(p.node.y_0[p.ext.node(-2, -2)], -2.0);
        // Cells: ghost −1 copies cell 0, ghost −2 copies cell 1.
        assert_eq!(p.cell.energy_0[p.ext.cell(-1, 0)], 0.0);
        assert_eq!(p.cell.energy_0[p.ext.cell(-2, 0)], 1000.0);
        assert_eq!(p.cell.energy_0[p.ext.cell(-2, -2)], 1001.0);
    }
}
