//! The stress paths as data: per cell axis, what holds it during shear. A preset is a `Path`
//! name and its `preset` entry below (label and axes); a run may state its own axes in
//! `[shear.path]` (path `custom`). Every path drives x1 at `shear.strain_per_step`; the other two
//! axes are held at zero strain, at a stress (fixed, or tied to the others: constant b, constant
//! mean stress) or at constant volume. `PathDefinition::targets` turns the measured stresses into
//! the servo's targets of the next interval; the servo (`servo.rs`) holds them.

use crate::config::ShearConfig as Shear;
use crate::error::{Class, ResultExt};
use crate::servo::Axis;
use anyhow::{bail, Result};

crate::named! {
    /// Stress path of the shear phase (its axes: `preset`).
    pub enum Path("stress path") {
        /// Conventional triaxial compression: σ2 = σ3 = confining pressure.
        Ctc = "ctc",
        /// Plane-strain compression: ε2 = 0, σ3 = confining pressure.
        Psc = "psc",
        /// Conventional triaxial extension: x1 extended, σ2 = σ3 = confining pressure.
        Cte = "cte",
        /// Triaxial compression at constant mean stress: σ2 = σ3, p = confining pressure.
        TcP = "tc-p",
        /// True triaxial: constant b = `shear.b` (σ2 = σ3 + b(σ1 − σ3)) at constant mean stress.
        Tt = "tt",
        /// Constant volume (the dry twin of an undrained test): ε2 = ε3, V = V0.
        Cv = "cv",
        /// The axes of the config's `[shear.path]` table.
        Custom = "custom",
    }
}

crate::named! {
    /// What holds one axis of the cell during shear (`[shear.path]`'s values).
    pub enum Control("axis control") {
        /// Shortened at `shear.strain_per_step` (x1 only).
        Compress = "compress",
        /// Lengthened at `shear.strain_per_step` (x1 only).
        Extend = "extend",
        /// Held at zero strain.
        NoStrain = "zero-strain",
        /// Held by the servo at `shear.confining_pressure`.
        Confined = "confined",
        /// Held by the servo so that the mean stress is `shear.confining_pressure`; two `mean`
        /// axes are held equal.
        Mean = "mean",
        /// Held at σ = σm + b(σ1 − σm), b = `shear.b`, σm the stress of the third axis.
        B = "b",
        /// Strained so that the cell keeps its volume at the start of shear; two `volume` axes
        /// are strained alike.
        Volume = "volume",
    }
}

/// A stress path: the control of each cell axis, x1 first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathDefinition {
    pub x1: Control,
    pub x2: Control,
    pub x3: Control,
}

/// A preset's label (figures, reports) and axes.
pub struct Preset {
    pub label: &'static str,
    /// None for `custom`: the axes are the config's.
    pub axes: Option<PathDefinition>,
}

const fn axes(x1: Control, x2: Control, x3: Control) -> Option<PathDefinition> {
    Some(PathDefinition { x1, x2, x3 })
}

/// Every preset: a new path is a `Path` name above and an entry here.
pub fn preset(path: Path) -> Preset {
    use Control::*;
    let (label, axes) = match path {
        Path::Ctc => ("CTC", axes(Compress, Confined, Confined)),
        Path::Psc => ("PSC", axes(Compress, NoStrain, Confined)),
        Path::Cte => ("CTE", axes(Extend, Confined, Confined)),
        Path::TcP => ("TC-p", axes(Compress, Mean, Mean)),
        Path::Tt => ("TT", axes(Compress, B, Mean)),
        Path::Cv => ("CV", axes(Compress, Volume, Volume)),
        Path::Custom => ("custom", None),
    };
    Preset { label, axes }
}

impl Path {
    /// How figures and reports write it.
    pub fn label(self) -> &'static str {
        preset(self).label
    }

    /// The axes of this path under the `[shear]` settings `sh`, checked (exit 2 with the reason
    /// when they cannot be held).
    pub fn definition(self, sh: &Shear) -> Result<PathDefinition> {
        let def = match (preset(self).axes, sh.path) {
            (Some(d), _) => d,
            (None, Some(d)) => d,
            (None, None) => {
                return Err(anyhow::anyhow!(
                    "path custom needs a [shear.path] table (x1, x2, x3)"
                ))
                .class(Class::BadInput)
            }
        };
        def.check(self, sh).class(Class::BadInput)?;
        Ok(def)
    }
}

impl PathDefinition {
    pub fn controls(&self) -> [Control; 3] {
        [self.x1, self.x2, self.x3]
    }

    fn uses(&self, c: Control) -> bool {
        self.controls().contains(&c)
    }

    /// Sign of x1's strain: +1 compressed, −1 extended.
    pub fn drive(&self) -> f64 {
        if self.x1 == Control::Extend {
            -1.0
        } else {
            1.0
        }
    }

    /// Whether the servo holds the mean stress (a `mean` axis).
    pub fn holds_mean(&self) -> bool {
        self.uses(Control::Mean)
    }

    /// Whether the servo holds b (a `b` axis).
    pub fn holds_b(&self) -> bool {
        self.uses(Control::B)
    }

    /// Whether the cell's volume is held (a `volume` axis).
    pub fn holds_volume(&self) -> bool {
        self.uses(Control::Volume)
    }

    /// The b its `b` axis holds, as measured from `sigma`: (σB − σm)/(σ1 − σm), m the third
    /// axis (NaN near isotropy, see `measure::b_value`); None without a `b` axis.
    pub fn measured_b(&self, sigma: [f64; 3]) -> Option<f64> {
        let k = match (self.x2, self.x3) {
            (Control::B, _) => 1,
            (_, Control::B) => 2,
            _ => return None,
        };
        Some(crate::measure::b_value([sigma[0], sigma[k], sigma[3 - k]]))
    }

    /// Refuse axes that do not determine a path.
    pub(crate) fn check(&self, path: Path, sh: &Shear) -> Result<()> {
        use Control::*;
        if !matches!(self.x1, Compress | Extend) {
            bail!(
                "{path}: x1 is {}, but x1 is the driven axis (compress or extend): ε1 is the run's strain",
                self.x1
            );
        }
        for (k, c) in [(2, self.x2), (3, self.x3)] {
            if matches!(c, Compress | Extend) {
                bail!("{path}: x{k} is {c}, but only x1 is driven");
            }
        }
        if self.x2 == B && self.x3 == B {
            bail!("{path}: x2 and x3 are both b: b ties one axis to the other two");
        }
        if self.holds_b() && !(0.0..=1.0).contains(&sh.b) {
            bail!("{path}: shear.b = {} is outside [0, 1]", sh.b);
        }
        Ok(())
    }

    /// The servo's targets for the next interval, from the measured principal stresses `sigma`
    /// (Pa) and the cell's volume at the start of shear `v0` (m³).
    pub fn targets(&self, sh: &Shear, sigma: [f64; 3], v0: f64) -> [Axis; 3] {
        use Control::*;
        let (c, p, b) = (sh.confining_pressure, sh.confining_pressure, sh.b);
        let lateral = [self.x2, self.x3];
        // The stress of each lateral axis that is not tied to the other: fixed or measured.
        let known = |k: usize| match lateral[k - 1] {
            Confined => c,
            _ => sigma[k],
        };
        let target = |k: usize| -> Axis {
            let other = 3 - k;
            match lateral[k - 1] {
                Compress | Extend => unreachable!("checked: only x1 is driven"),
                NoStrain => Axis::Strain(0.0),
                Confined => Axis::Stress(c),
                Volume => Axis::Volume(v0),
                // σk + σo = 3p − σ1, and σk = σo when both are mean; else σo is known.
                Mean if lateral[other - 1] == Mean => Axis::Stress((3.0 * p - sigma[0]) / 2.0),
                Mean if lateral[other - 1] == B => Axis::Stress(tt_minor(sigma[0], p, b)),
                Mean => Axis::Stress(3.0 * p - sigma[0] - known(other)),
                B if lateral[other - 1] == Mean => {
                    let minor = tt_minor(sigma[0], p, b);
                    Axis::Stress(minor + b * (sigma[0] - minor))
                }
                B => Axis::Stress(known(other) + b * (sigma[0] - known(other))),
            }
        };
        [
            Axis::Strain(self.drive() * sh.strain_per_step),
            target(1),
            target(2),
        ]
    }
}

/// The minor stress of a constant-b, constant-p state with major stress `s1`: from
/// σ1 + σ2 + σ3 = 3p and σ2 = σ3 + b(σ1 − σ3).
fn tt_minor(s1: f64, p: f64, b: f64) -> f64 {
    (3.0 * p - (1.0 + b) * s1) / (2.0 - b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stress(a: Axis) -> f64 {
        match a {
            Axis::Stress(s) => s,
            other => panic!("{other:?} is not a stress target"),
        }
    }

    #[test]
    fn ctc_and_psc_drive_x1_and_confine_x3() {
        let sh = Shear::default();
        let (e, p) = (sh.strain_per_step, sh.confining_pressure);
        let t = |path: Path| {
            path.definition(&sh)
                .unwrap()
                .targets(&sh, [3e5, 1e5, 1e5], 1.0)
        };
        assert_eq!(
            t(Path::Ctc),
            [Axis::Strain(e), Axis::Stress(p), Axis::Stress(p)]
        );
        assert_eq!(
            t(Path::Psc),
            [Axis::Strain(e), Axis::Strain(0.0), Axis::Stress(p)]
        );
        assert_eq!(t(Path::Cte)[0], Axis::Strain(-e));
        assert_eq!(t(Path::Cv)[1..], [Axis::Volume(1.0); 2]);
    }

    #[test]
    fn tied_targets_hold_b_and_the_mean_stress() {
        let mut sh = Shear::default();
        let p = sh.confining_pressure;
        let s1 = 2.2e5;
        for b in [0.0, 0.3, 0.4, 1.0] {
            sh.b = b;
            let t = Path::Tt
                .definition(&sh)
                .unwrap()
                .targets(&sh, [s1, 0.0, 0.0], 1.0);
            let (s2, s3) = (stress(t[1]), stress(t[2]));
            assert!(((s1 + s2 + s3) / 3.0 - p).abs() < 1e-9 * p, "b = {b}");
            assert!(((s2 - s3) / (s1 - s3) - b).abs() < 1e-12, "b = {b}");
        }
        let t = Path::TcP
            .definition(&sh)
            .unwrap()
            .targets(&sh, [s1, 0.0, 0.0], 1.0);
        assert_eq!(stress(t[1]), stress(t[2]));
        assert!(((s1 + 2.0 * stress(t[1])) / 3.0 - p).abs() < 1e-9 * p);
        // b at fixed σ3 ties x2 to the measured σ1 and the confining pressure.
        sh.path = Some(PathDefinition {
            x1: Control::Compress,
            x2: Control::B,
            x3: Control::Confined,
        });
        sh.b = 0.5;
        let t = Path::Custom
            .definition(&sh)
            .unwrap()
            .targets(&sh, [s1, 0.0, 0.0], 1.0);
        assert_eq!(stress(t[1]), p + 0.5 * (s1 - p));
    }

    #[test]
    fn paths_that_cannot_be_held_are_refused_with_the_reason() {
        use Control::*;
        let mut sh = Shear::default();
        let refused = |sh: &Shear, path: Path, says: &str| {
            let e = path.definition(sh).unwrap_err();
            assert_eq!(crate::error::class_of(&e), Class::BadInput);
            assert!(format!("{e:#}").contains(says), "{e:#}");
        };
        refused(&sh, Path::Custom, "needs a [shear.path] table");
        for (x, says) in [
            ([Confined, Compress, Confined], "x1 is confined"),
            ([Compress, Extend, Confined], "only x1 is driven"),
            ([Compress, B, B], "both b"),
        ] {
            sh.path = Some(PathDefinition {
                x1: x[0],
                x2: x[1],
                x3: x[2],
            });
            refused(&sh, Path::Custom, says);
        }
        sh.b = 1.5;
        refused(&sh, Path::Tt, "outside [0, 1]");
        // b does not matter to a path without a b axis.
        assert!(Path::Ctc.definition(&sh).is_ok());
    }

    #[test]
    fn every_preset_but_custom_has_axes_and_a_label() {
        for &path in Path::ALL {
            let p = preset(path);
            assert_eq!(p.axes.is_none(), path == Path::Custom, "{path}");
            assert!(!p.label.is_empty());
        }
    }
}
