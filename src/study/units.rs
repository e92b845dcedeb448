//! How a config key reads on a figure: its name, the unit its values are shown in, and the scale
//! of its axis. The one table of them, for the study's charts and `triax sweep`'s.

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

    /// A value of the key as written in a config (its TOML text), in `symbol`; text that is no
    /// number ("gpu") as it is.
    pub fn value(&self, text: &str) -> String {
        match text.parse::<f64>() {
            Ok(v) => format_number(v * self.factor),
            Err(_) => text.trim_matches('"').to_string(),
        }
    }
}

fn unit(name: &str, symbol: &'static str, factor: f64, scale: Scale) -> Unit {
    Unit {
        name: name.to_string(),
        symbol,
        factor,
        scale,
    }
}

/// How `key` (a config key as overrides name it, or `backend`) reads on a figure; a key not in the
/// table reads as itself, unscaled, on a linear axis.
pub fn unit_of(key: &str) -> Unit {
    use Scale::{Linear, Log10};
    match key {
        "sample.particles" => unit("particles", "count", 1.0, Log10),
        "sample.seed" => unit("seed", "", 1.0, Linear),
        "sample.d_min" => unit("smallest diameter", "mm", 1e3, Linear),
        "sample.d_max" => unit("largest diameter", "mm", 1e3, Linear),
        "sample.classes" => unit("size classes", "count", 1.0, Linear),
        "material.kn" => unit("normal stiffness kₙ", "N/m", 1.0, Log10),
        "material.kt" => unit("tangential stiffness kₜ", "N/m", 1.0, Log10),
        "material.density" => unit("density ρ", "kg/m³", 1.0, Linear),
        "material.friction" => unit("μ", "–", 1.0, Linear),
        "material.damping" => unit("damping", "–", 1.0, Linear),
        "run.dt" => unit("dt", "µs", 1e6, Linear),
        "run.servo_interval" => unit("servo interval", "steps", 1.0, Log10),
        "run.skin" => unit("Verlet skin", "× d_min", 1.0, Linear),
        "run.shear_skin" => unit("shear's Verlet skin", "× d_min", 1.0, Linear),
        "run.rebuild_check_every" => unit("rebuild check", "steps", 1.0, Linear),
        "prepare.pressure" => unit("preparation pressure p₀", "kPa", 1e-3, Linear),
        "prepare.compression_rate" => unit("compression rate", "per step", 1.0, Log10),
        "prepare.quench_void_ratio" => unit("quench void ratio", "–", 1.0, Linear),
        "prepare.overshoot" => unit("overshoot", "× p₀", 1.0, Linear),
        "prepare.fire_time_step" => unit("FIRE time step", "µs", 1e6, Linear),
        "prepare.damping" => unit("preparation damping", "–", 1.0, Linear),
        "shear.confining_pressure" => unit("confining pressure σ₃", "kPa", 1e-3, Linear),
        "shear.strain_per_step" => unit("strain rate", "per step", 1.0, Log10),
        "shear.max_axial_strain" => unit("strain limit ε₁", "%", 100.0, Linear),
        "shear.output_interval" => unit("output interval Δε₁", "%", 100.0, Linear),
        "shear.di_half_window" => unit("DI half window Δε₁", "%", 100.0, Linear),
        "shear.b" => unit("intermediate stress ratio b", "–", 1.0, Linear),
        "backend" => unit("engine", "", 1.0, Linear),
        _ => unit(key, "", 1.0, Linear),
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
    }

    #[test]
    fn an_unknown_key_reads_as_itself_on_a_linear_axis() {
        let u = unit_of("shear.new_knob");
        assert_eq!(u.axis(), Axis::linear("shear.new_knob"));
        assert_eq!((u.factor, u.value("2.5")), (1.0, "2.5".to_string()));
    }
}
