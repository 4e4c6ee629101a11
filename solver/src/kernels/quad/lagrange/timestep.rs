//! Stable time step (paper §3; Wilkins 1999 §3.6): the CFL limit with the
//! longitudinal sound speed and the artificial viscosity,
//! Δt ≤ cfl · L / √(c_L² + 2q/ρ), and a limit on the volume change per step,
//! Δt ≤ (cfl/3) / |V̇/V|. The corrector's cell stage evaluates it for every
//! cell as it goes; the driver adds the growth limit and the floor.

/// The step a patch allows and the cell that sets it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DtLimit {
    /// Largest stable step (µs); infinite when nothing limits it.
    pub dt: f64,
    /// Local cell that sets it.
    pub cell: (isize, isize),
    /// That cell's sound speed.
    pub sound_speed: f64,
    /// That cell's viscosity.
    pub viscosity: f64,
    /// That cell's length.
    pub length: f64,
}

impl DtLimit {
    /// No limit.
    pub const NONE: DtLimit = DtLimit {
        dt: f64::INFINITY,
        cell: (0, 0),
        sound_speed: 0.0,
        viscosity: 0.0,
        length: 0.0,
    };
}

/// The stable step of one cell: cfl · L / √(c² + 2q/ρ), limited to a volume
/// change of cfl/3 per step.
#[inline(always)]
pub fn cell_dt(
    cfl: f64,
    length: f64,
    sound_speed: f64,
    viscosity: f64,
    density: f64,
    vol_rate: f64,
) -> f64 {
    let cc = sound_speed * sound_speed + 2.0 * viscosity / density;
    let mut dt = if cc > 0.0 {
        cfl * length / cc.sqrt()
    } else {
        f64::INFINITY
    };
    let r = vol_rate.abs();
    if r > 0.0 {
        dt = dt.min(cfl / (3.0 * r));
    }
    dt
}

/// [`cell_dt`] as the cell stage evaluates it for every cell, with one
/// square root and two divisions (instead of three and five): from the
/// cell's area `area` and the square `median2` of its longer median (the
/// length is L = A/M), the squared sound speed `c2`, the viscosity, the
/// inverse density, and the volume change `dv` over the step `dt` against
/// the mid-step volume `vh` (so |V̇/V| = |dv| / (dt |vh|)):
/// min(cfl · A / √(M² (c² + 2q/ρ)), cfl · dt |vh| / (3 |dv|)).
/// No change of volume (dv = 0) sets no limit, as in [`cell_dt`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn stable_step(
    cfl: f64,
    area: f64,
    median2: f64,
    c2: f64,
    viscosity: f64,
    inv_density: f64,
    dt: f64,
    dv: f64,
    vh: f64,
) -> f64 {
    let cc = c2 + 2.0 * viscosity * inv_density;
    let sound = if cc > 0.0 {
        cfl * area / (median2 * cc).sqrt()
    } else {
        f64::INFINITY
    };
    // f64::min: a NaN volume limit (dv = vh = 0) sets none.
    sound.min(cfl * dt * vh.abs() / (3.0 * dv.abs()))
}

impl DtLimit {
    /// Keep the smaller of `self` and the step of a cell (the first one met wins
    /// ties, so the result does not depend on threading).
    #[inline(always)]
    pub fn offer(
        &mut self,
        dt: f64,
        cell: (isize, isize),
        sound_speed: f64,
        viscosity: f64,
        length: f64,
    ) {
        if dt < self.dt {
            *self = DtLimit {
                dt,
                cell,
                sound_speed,
                viscosity,
                length,
            };
        }
    }

    /// The smaller of two limits (`self` wins ties).
    #[inline]
    pub fn min(self, other: DtLimit) -> DtLimit {
        if other.dt < self.dt { other } else { self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sound_and_compression_limits() {
        // c = 2, L = 1, cfl 0.5: 0.25; a volume rate of 10 limits to 0.5/30.
        assert!((cell_dt(0.5, 1.0, 2.0, 0.0, 1.0, 0.0) - 0.25).abs() < 1e-15);
        assert!((cell_dt(0.5, 1.0, 2.0, 0.0, 1.0, -10.0) - 0.5 / 30.0).abs() < 1e-15);
        // Viscosity adds 2q/ρ to c².
        assert!((cell_dt(0.5, 1.0, 0.0, 2.0, 1.0, 0.0) - 0.25).abs() < 1e-15);
        assert_eq!(cell_dt(0.5, 1.0, 0.0, 0.0, 1.0, 0.0), f64::INFINITY);
        let mut l = DtLimit::NONE;
        l.offer(1.0, (3, 4), 0.0, 0.0, 1.0);
        l.offer(1.0, (5, 6), 0.0, 0.0, 1.0);
        assert_eq!(l.cell, (3, 4));
    }

    #[test]
    fn the_stage_form_of_the_step_is_the_cell_step() {
        // (area, median², c², q, ρ, dt, dv, vh): sound-limited, viscous,
        // volume-limited in compression and expansion, no volume change,
        // no sound speed, and neither limit.
        let cases: [[f64; 8]; 7] = [
            [1.0e-2, 1.3e-2, 0.37, 0.0, 2.7, 1e-3, 1e-9, 1e-2],
            [2.0e-4, 2.5e-4, 1.2e-3, 4.0e-2, 8.9, 3e-4, -2e-8, 2e-4],
            [1.0e-2, 1.0e-2, 0.1, 0.0, 1.0, 1e-2, -5e-4, 1e-2],
            [1.0e-2, 1.0e-2, 0.1, 0.0, 1.0, 1e-2, 5e-4, 1e-2],
            [3.0e-3, 3.1e-3, 2.0, 1e-3, 7.8, 1e-4, 0.0, 3e-3],
            [3.0e-3, 3.1e-3, 0.0, 0.0, 7.8, 1e-4, 1e-7, 3e-3],
            [3.0e-3, 3.1e-3, 0.0, 0.0, 7.8, 1e-4, 0.0, 3e-3],
        ];
        for [a, m2, c2, q, rho, dt, dv, vh] in cases {
            let want = cell_dt(0.5, a / m2.sqrt(), c2.sqrt(), q, rho, dv / (dt * vh));
            let got = stable_step(0.5, a, m2, c2, q, 1.0 / rho, dt, dv, vh);
            if want.is_infinite() {
                assert_eq!(got, want);
            } else {
                assert!((got - want).abs() <= 1e-14 * want, "{got} vs {want}");
            }
        }
    }
}
