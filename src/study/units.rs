//! How a config key reads on a figure: its name, the unit its values are shown in, and the scale
//! of its axis, all read from the config's key table (`config::keys`), for the study's charts and
//! `triax sweep`'s.

use crate::report::{format_number, Axis, Scale};

/// A config key on a figure.
#[derive(Clone, Debug, PartialEq)]
pub struct Unit {
    /// What the key is, in words ("confining pressure σ₃"); the key itself where the table has
    /// no entry.
    pub name: String,
    /// The unit shown ("kPa", "–" for a ratio, "" for what is no quantity, as the seed).
    pub symbol: &'static str,
    /// What a value in the config's own unit (SI) is multiplied by to read in `symbol`.
    pub factor: f64,
    /// Log10 for what is varied by decades.
    pub scale: Scale,
    /// What units a value of the key may be written in (`100kPa`), for a config key.
    pub quantity: Option<crate::config::units::Quantity>,
}

impl Unit {
    /// "name (symbol)", or the name alone where there is no unit.
    pub fn label(&self) -> String {
        if self.symbol.is_empty() {
            self.name.to_string()
        } else {
            format!("{} ({})", self.name, self.symbol)
        }
    }

    pub fn axis(&self) -> Axis {
        Axis {
            label: self.label(),
            scale: self.scale,
        }
    }

    /// A value of the key as written in a config (its TOML text, with a unit or not), in
    /// `symbol`; text that is no number ("gpu") as it is.
    pub fn value(&self, text: &str) -> String {
        let text = text.trim_matches('"');
        let number = match self.quantity {
            Some(q) => crate::config::units::parse(q, text).ok(),
            None => text.parse::<f64>().ok(),
        };
        match number {
            Some(v) => format_number(v * self.factor),
            None => text.to_string(),
        }
    }
}

/// How `key` (a config key as overrides name it, or `backend`) reads on a figure: its label and
/// unit from the config's key table; a key not in the table reads as itself, unscaled, on a
/// linear axis.
pub fn unit_of(key: &str) -> Unit {
    if key == "backend" {
        return Unit {
            name: "engine".into(),
            symbol: "",
            factor: 1.0,
            scale: Scale::Linear,
            quantity: None,
        };
    }
    match crate::config::keys::find(key) {
        Some(k) => Unit {
            name: k.label.to_string(),
            symbol: k.shown.symbol,
            factor: k.shown.factor,
            scale: if k.shown.log {
                Scale::Log10
            } else {
                Scale::Linear
            },
            quantity: Some(k.quantity),
        },
        None => Unit {
            name: key.to_string(),
            symbol: "",
            factor: 1.0,
            scale: Scale::Linear,
            quantity: None,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_keys_read_in_their_units() {
        let p = unit_of("shear.confining_pressure");
        assert_eq!(p.label(), "confining pressure σ₃ (kPa)");
        assert_eq!(p.value("50000.0"), "50");
        assert_eq!(p.axis(), Axis::linear("confining pressure σ₃ (kPa)"));
        assert_eq!(unit_of("prepare.pressure").factor, 1e-3);
        let dt = unit_of("run.dt");
        assert_eq!(
            (dt.label().as_str(), dt.value("5e-7")),
            ("dt (µs)", "0.5".into())
        );
        assert_eq!(
            unit_of("sample.particles").axis(),
            Axis::log("particles (count)")
        );
        assert_eq!(unit_of("shear.strain_per_step").value("4e-7"), "4×10⁻⁷");
        assert_eq!(unit_of("material.friction").label(), "μ (–)");
        assert_eq!(unit_of("shear.max_axial_strain").value("0.1"), "10");
        assert_eq!(unit_of("backend").value("\"gpu\""), "gpu");
        assert_eq!(unit_of("sample.seed").label(), "seed");
        // A value written with a unit reads as the same number.
        assert_eq!(p.value("\"50kPa\""), "50");
        assert_eq!(unit_of("shear.max_axial_strain").value("\"5%\""), "5");
        assert_eq!(
            unit_of("sample.grid_spacing").label(),
            "grid spacing (× d_max)"
        );
    }

    #[test]
    fn an_unknown_key_reads_as_itself_on_a_linear_axis() {
        let u = unit_of("shear.new_knob");
        assert_eq!(u.axis(), Axis::linear("shear.new_knob"));
        assert_eq!((u.factor, u.value("2.5")), (1.0, "2.5".to_string()));
    }
}
