//! The stress paths as data: per cell axis, what holds it during shear. A new path is a
//! `records::Path` name and an entry here.

use crate::config::ShearConfig as Shear;
use crate::records::Path;
use crate::servo::Axis;

/// What holds one axis of the cell during shear.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Control {
    /// Shortened at `shear.strain_per_step`: the driven axial strain.
    Driven,
    /// Held at zero strain.
    NoStrain,
    /// Held by the servo at `shear.confining_pressure`.
    Confined,
}

/// A stress path: the control of each cell axis, x1 first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathDefinition {
    pub axes: [Control; 3],
}

/// Conventional triaxial compression: σ2 = σ3 = confining pressure.
const CTC: PathDefinition = PathDefinition {
    axes: [Control::Driven, Control::Confined, Control::Confined],
};

/// Plane-strain compression: ε2 = 0, σ3 = confining pressure.
const PSC: PathDefinition = PathDefinition {
    axes: [Control::Driven, Control::NoStrain, Control::Confined],
};

/// The definition of `path`.
pub fn definition(path: Path) -> &'static PathDefinition {
    match path {
        Path::Ctc => &CTC,
        Path::Psc => &PSC,
    }
}

impl PathDefinition {
    /// The servo's axes under the `[shear]` settings `sh`.
    pub fn servo_axes(&self, sh: &Shear) -> [Axis; 3] {
        self.axes.map(|c| match c {
            Control::Driven => Axis::Strain(sh.strain_per_step),
            Control::NoStrain => Axis::Strain(0.0),
            Control::Confined => Axis::Stress(sh.confining_pressure),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ctc_and_psc_drive_x1_and_confine_x3() {
        let sh = Shear::default();
        let (e, p) = (sh.strain_per_step, sh.confining_pressure);
        assert_eq!(
            definition(Path::Ctc).servo_axes(&sh),
            [Axis::Strain(e), Axis::Stress(p), Axis::Stress(p)]
        );
        assert_eq!(
            definition(Path::Psc).servo_axes(&sh),
            [Axis::Strain(e), Axis::Strain(0.0), Axis::Stress(p)]
        );
    }

    #[test]
    fn every_path_has_one_driven_axis() {
        for &path in Path::ALL {
            let driven = definition(path)
                .axes
                .iter()
                .filter(|&&c| c == Control::Driven);
            assert_eq!(driven.count(), 1, "{path}");
        }
    }
}
