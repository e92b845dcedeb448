//! The periodic orthorhombic cell and reduced coordinates.
//!
//! A particle's position is stored as reduced coordinates `s ∈ [0,1)³` and the real position is
//! `x = L ⊙ s`. A homogeneous (affine) deformation of the cell changes only `L`, so the 2e-7 per-step
//! axial increment is applied exactly and never rounded into the particle positions; particles only
//! carry their *fluctuation* about the affine field (their peculiar velocity `v = L ⊙ ṡ`).

/// Lengths of the cell along x1, x2, x3 (m) and their rates (m/s).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Cell {
    pub length: [f64; 3],
}

impl Cell {
    pub fn volume(&self) -> f64 {
        self.length[0] * self.length[1] * self.length[2]
    }

    /// Minimum-image reduced difference: for `ds = s_j − s_i` of two coordinates in [0,1), the
    /// image difference in [−½, ½). Two compares and selects instead of `floor` (a libm call on
    /// baseline x86-64), so that the force pass vectorises it across pairs.
    #[inline(always)]
    pub fn min_image(ds: f64) -> f64 {
        let up = if ds < -0.5 { ds + 1.0 } else { ds };
        if ds >= 0.5 {
            ds - 1.0
        } else {
            up
        }
    }

    /// Real branch vector from `si` to `sj` (minimum image).
    #[inline(always)]
    pub fn branch(&self, si: &[f64; 3], sj: &[f64; 3]) -> ([f64; 3], [f64; 3]) {
        let mut ds = [0.0; 3];
        let mut dx = [0.0; 3];
        for k in 0..3 {
            ds[k] = Self::min_image(sj[k] - si[k]);
            dx[k] = ds[k] * self.length[k];
        }
        (ds, dx)
    }

    /// Refuse a cell shorter than `MIN_CELL_OVER_DMAX` largest diameters along any axis: a sphere
    /// could then touch two images of one neighbour. Both engines call this. A cell that gets
    /// there is a run that failed physically (exit 4); a config that starts there is refused
    /// earlier, by `Config::validate`.
    pub fn check_images(&self, max_radius: f64) -> anyhow::Result<()> {
        use crate::error::{Class, ResultExt};
        let dmax = 2.0 * max_radius;
        for k in 0..3 {
            if self.length[k] < MIN_CELL_OVER_DMAX * dmax {
                return Err(anyhow::anyhow!(
                    "cell length along x{} is {:.4e} m, shorter than {} × the largest diameter \
                     ({:.4e} m): the periodic images would interact; use more particles",
                    k + 1,
                    self.length[k],
                    MIN_CELL_OVER_DMAX,
                    dmax
                ))
                .class(Class::Physical);
            }
        }
        Ok(())
    }

    /// Wrap a reduced coordinate that has moved by less than one cell back into [0,1).
    #[inline(always)]
    pub fn wrap(s: f64) -> f64 {
        if s >= 1.0 {
            s - 1.0
        } else if s < 0.0 {
            // For a tiny negative s, s + 1 rounds to exactly 1.0, which is outside [0,1).
            let w = s + 1.0;
            if w >= 1.0 {
                0.0
            } else {
                w
            }
        } else {
            s
        }
    }
}

/// Smallest cell length allowed, in units of the largest diameter: below it a sphere could touch two
/// images of the same neighbour and the minimum-image convention (and the cell list) break down.
pub const MIN_CELL_OVER_DMAX: f64 = 2.2;

/// Largest Verlet skin, in units of the largest diameter: a pair within the listing distance
/// d_max + skin then has a single image in a cell of `MIN_CELL_OVER_DMAX` diameters.
pub const MAX_SKIN_OVER_DMAX: f64 = 0.1;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_shorter_than_two_images_is_a_physical_failure() {
        let r = 2.25e-3;
        let edge = MIN_CELL_OVER_DMAX * 2.0 * r;
        let fits = Cell {
            length: [edge, edge, edge],
        };
        assert!(fits.check_images(r).is_ok());
        let short = Cell {
            length: [edge, edge * (1.0 - 1e-9), edge],
        };
        let err = short.check_images(r).unwrap_err();
        assert!(format!("{err:#}").contains("along x2"), "{err:#}");
        assert_eq!(
            crate::error::class_of(&err).exit_code(),
            crate::error::Class::Physical.exit_code()
        );
    }
}
