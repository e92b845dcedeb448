//! The stress paths' names and axes, as data: per cell axis, what holds it during shear. A preset
//! is a `StressPath` name and its `preset` entry below (label and axes) — a new path is exactly
//! that; a run may state its own axes in `[shear.path]` (path `custom`). Every path drives x1 at
//! `shear.strain_per_step`; the other two axes are held at zero strain, at a stress (fixed, or tied
//! to the others: constant b, constant mean stress) or at constant volume. What the servo holds
//! along them each interval is `protocol::paths`.

use crate::error::{Class, ResultExt};
use anyhow::{bail, Result};

crate::named! {
    /// Stress path of the shear phase (its axes: `preset`).
    pub enum StressPath("stress path") {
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
        /// Shortened at `shear.strain_per_step` (a stage's `rate`); on x2 and x3 too, for an
        /// isotropic or any strain-driven stage.
        Compress = "compress",
        /// Lengthened at `shear.strain_per_step` (a stage's `rate`), on any axis.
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
        /// Held by the servo at a stage's `stress` (Pa): x1 held at a stress for a hold or
        /// creep stage (the confining pressure outside a program).
        Held = "held",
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

/// Every preset: a new path is a `StressPath` name above and an entry here.
pub fn preset(path: StressPath) -> Preset {
    use Control::*;
    let (label, axes) = match path {
        StressPath::Ctc => ("CTC", axes(Compress, Confined, Confined)),
        StressPath::Psc => ("PSC", axes(Compress, NoStrain, Confined)),
        StressPath::Cte => ("CTE", axes(Extend, Confined, Confined)),
        StressPath::TcP => ("TC-p", axes(Compress, Mean, Mean)),
        StressPath::Tt => ("TT", axes(Compress, B, Mean)),
        StressPath::Cv => ("CV", axes(Compress, Volume, Volume)),
        StressPath::Custom => ("custom", None),
    };
    Preset { label, axes }
}

impl StressPath {
    /// How figures and reports write it.
    pub fn label(self) -> &'static str {
        preset(self).label
    }

    /// The axes of this path, checked (exit 2 with the reason when they cannot be held): a
    /// preset's, or for `custom` the config's `[shear.path]`; `b` is `shear.b`.
    pub fn definition(
        self,
        custom: Option<PathDefinition>,
        b: Option<f64>,
    ) -> Result<PathDefinition> {
        let def = match (preset(self).axes, custom) {
            (Some(d), _) => d,
            (None, Some(d)) => d,
            (None, None) => {
                return Err(anyhow::anyhow!(
                    "path custom needs a [shear.path] table (x1, x2, x3)"
                ))
                .class(Class::BadInput)
            }
        };
        def.check(self, b).class(Class::BadInput)?;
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

    /// Refuse axes that do not determine a path.
    fn check(&self, path: StressPath, b: Option<f64>) -> Result<()> {
        use Control::*;
        if !matches!(self.x1, Compress | Extend | Held) {
            bail!(
                "{path}: x1 is {}, but x1 is driven (compress, extend) or held at a stress (held): \
                 the lateral controls are tied to σ1",
                self.x1
            );
        }
        if self.x2 == B && self.x3 == B {
            bail!("{path}: x2 and x3 are both b: b ties one axis to the other two");
        }
        match b {
            _ if !self.holds_b() => {}
            None => bail!("{path} holds b: set shear.b, in [0, 1]"),
            Some(b) if !(0.0..=1.0).contains(&b) => {
                bail!("{path}: shear.b = {b} is outside [0, 1]")
            }
            Some(_) => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_that_cannot_be_held_are_refused_with_the_reason() {
        use Control::*;
        let refused =
            |custom: Option<PathDefinition>, b: Option<f64>, path: StressPath, says: &str| {
                let e = path.definition(custom, b).unwrap_err();
                assert_eq!(crate::error::class_of(&e), Class::BadInput);
                assert!(format!("{e:#}").contains(says), "{e:#}");
            };
        refused(
            None,
            Some(0.5),
            StressPath::Custom,
            "needs a [shear.path] table",
        );
        for (x, says) in [
            ([Confined, Compress, Confined], "x1 is confined"),
            ([Mean, Confined, Confined], "x1 is mean"),
            ([Compress, B, B], "both b"),
        ] {
            let d = PathDefinition {
                x1: x[0],
                x2: x[1],
                x3: x[2],
            };
            refused(Some(d), Some(0.5), StressPath::Custom, says);
        }
        refused(None, Some(1.5), StressPath::Tt, "outside [0, 1]");
        refused(None, Some(f64::NAN), StressPath::Tt, "outside [0, 1]");
        refused(None, None, StressPath::Tt, "set shear.b");
        // b does not matter to a path without a b axis.
        assert!(StressPath::Ctc.definition(None, Some(1.5)).is_ok());
        assert!(StressPath::Ctc.definition(None, None).is_ok());
    }

    #[test]
    fn every_preset_but_custom_has_axes_and_a_label() {
        for &path in StressPath::ALL {
            let p = preset(path);
            assert_eq!(p.axes.is_none(), path == StressPath::Custom, "{path}");
            assert!(!p.label.is_empty());
            if let Some(d) = p.axes {
                assert!(d.check(path, Some(0.5)).is_ok(), "{path}");
            }
        }
    }
}
