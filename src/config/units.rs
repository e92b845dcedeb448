//! Values with a unit: `100kPa`, `10%`, `1us`, `3mm`, accepted wherever a config number is. The
//! config stores and prints the canonical unit of each key (SI, or what the key table names);
//! a unit is only a way of writing the number.

use std::fmt;

/// What kind of quantity a key holds, and so which units its values may carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// Pa.
    Pressure,
    /// m.
    Length,
    /// s.
    Time,
    /// Wall time in minutes (the one key not in SI: `run.checkpoint_minutes`).
    Minutes,
    /// N/m.
    Stiffness,
    /// kg/m³.
    Density,
    /// A strain or a fraction of something (–): `10%` is 0.1.
    Fraction,
    /// A friction coefficient μ = tan φ (–): no unit, and a hint where an angle was meant.
    Coefficient,
    /// A plain number, a count or a multiple (no unit).
    Number,
}

/// How a unit's value becomes the canonical one.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Scale {
    /// × 10^k, applied to the decimal text, so that `100kPa` is the same double as `100000`.
    Pow10(i32),
    /// × a factor that is no power of ten (minutes and hours).
    Factor(f64),
}

use Scale::{Factor, Pow10};

impl Quantity {
    /// Every unit a value of this quantity may be written in, the canonical one first.
    fn units(self) -> &'static [(&'static str, Scale)] {
        match self {
            Quantity::Pressure => &[
                ("Pa", Pow10(0)),
                ("kPa", Pow10(3)),
                ("MPa", Pow10(6)),
                ("GPa", Pow10(9)),
            ],
            Quantity::Length => &[
                ("m", Pow10(0)),
                ("cm", Pow10(-2)),
                ("mm", Pow10(-3)),
                ("um", Pow10(-6)),
                ("µm", Pow10(-6)),
                ("μm", Pow10(-6)),
            ],
            Quantity::Time => &[
                ("s", Pow10(0)),
                ("ms", Pow10(-3)),
                ("us", Pow10(-6)),
                ("µs", Pow10(-6)),
                ("μs", Pow10(-6)),
                ("ns", Pow10(-9)),
            ],
            Quantity::Minutes => &[
                ("min", Pow10(0)),
                ("s", Factor(1.0 / 60.0)),
                ("h", Factor(60.0)),
            ],
            Quantity::Stiffness => &[
                ("N/m", Pow10(0)),
                ("kN/m", Pow10(3)),
                ("MN/m", Pow10(6)),
                ("GN/m", Pow10(9)),
            ],
            Quantity::Density => &[
                ("kg/m3", Pow10(0)),
                ("kg/m³", Pow10(0)),
                ("g/cm3", Pow10(3)),
                ("g/cm³", Pow10(3)),
            ],
            Quantity::Fraction => &[("%", Pow10(-2))],
            Quantity::Coefficient | Quantity::Number => &[],
        }
    }

    /// The quantity in words, for messages.
    pub fn what(self) -> &'static str {
        match self {
            Quantity::Pressure => "a pressure",
            Quantity::Length => "a length",
            Quantity::Time => "a time",
            Quantity::Minutes => "a wall time",
            Quantity::Stiffness => "a stiffness",
            Quantity::Density => "a density",
            Quantity::Fraction => "a fraction",
            Quantity::Coefficient => "a coefficient",
            Quantity::Number => "a plain number",
        }
    }

    /// The canonical unit values are stored in ("–" for a strain, a fraction or a number).
    pub fn canonical(self) -> &'static str {
        match self {
            Quantity::Fraction | Quantity::Coefficient | Quantity::Number => "–",
            q => q.units()[0].0,
        }
    }

    /// The units a value may carry, as a list for messages and docs ("" where none).
    pub fn accepted(self) -> String {
        let names: Vec<&str> = self.units().iter().map(|(u, _)| *u).collect();
        names.join(", ")
    }
}

/// Why a text is no value of a quantity.
#[derive(Clone, Debug, PartialEq)]
pub enum UnitError {
    /// Not a number, with or without a unit.
    NotANumber,
    /// A unit of another quantity (`100mm` for a pressure): the unit and what it measures.
    WrongUnit(&'static str, Quantity),
    /// One of the quantity's units in another case (`100 kpa`): as written, and the unit.
    Case(String, &'static str),
}

impl fmt::Display for UnitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UnitError::NotANumber => f.write_str("not a number"),
            UnitError::WrongUnit(u, q) => write!(f, "{u} is a unit of {}", &q.what()[2..]),
            UnitError::Case(written, u) => {
                write!(f, "{written} is written {u} (units are case-sensitive)")
            }
        }
    }
}

/// Every quantity with units, to name the one a wrong unit belongs to.
const ALL: [Quantity; 7] = [
    Quantity::Pressure,
    Quantity::Length,
    Quantity::Time,
    Quantity::Minutes,
    Quantity::Stiffness,
    Quantity::Density,
    Quantity::Fraction,
];

/// The unit that `text` ends with among `units`, the longest match (`ms` before `s`).
fn suffix_in(text: &str, units: &'static [(&'static str, Scale)]) -> Option<(&'static str, Scale)> {
    units
        .iter()
        .filter(|(u, _)| text.ends_with(u))
        .max_by_key(|(u, _)| u.len())
        .copied()
}

/// The canonical value of `text`, a number with or without one of `q`'s units.
pub fn parse(q: Quantity, text: &str) -> Result<f64, UnitError> {
    let text = text.trim();
    if let Ok(v) = text.parse::<f64>() {
        return Ok(v);
    }
    let Some((unit, scale)) = suffix_in(text, q.units()) else {
        return Err(match wrong_unit(text) {
            UnitError::NotANumber => miscased(q, text).unwrap_or(UnitError::NotANumber),
            e => e,
        });
    };
    let number = text[..text.len() - unit.len()].trim();
    let v: f64 = number.parse().map_err(|_| UnitError::NotANumber)?;
    Ok(match scale {
        Pow10(k) if v.is_finite() => shift_decimal(number, k),
        Pow10(_) => v,
        Factor(f) => v * f,
    })
}

/// Why `text` (no number of the key's quantity) is refused: a unit of another quantity, or no
/// number at all.
fn wrong_unit(text: &str) -> UnitError {
    ALL.iter()
        .filter_map(|&q| suffix_in(text, q.units()).map(|(u, _)| (u, q)))
        .filter(|(u, _)| text[..text.len() - u.len()].trim().parse::<f64>().is_ok())
        .max_by_key(|(u, _)| u.len())
        .map_or(UnitError::NotANumber, |(u, q)| UnitError::WrongUnit(u, q))
}

/// `text` as a number and one of `q`'s units in another case (`100 kpa`, `3MM`), the longest.
fn miscased(q: Quantity, text: &str) -> Option<UnitError> {
    q.units()
        .iter()
        .filter_map(|&(u, _)| {
            let at = text.len().checked_sub(u.len())?;
            let written = text.get(at..)?;
            let number_before = text[..at].trim().parse::<f64>().is_ok();
            (written.eq_ignore_ascii_case(u) && number_before).then_some((written, u))
        })
        .max_by_key(|(_, u)| u.len())
        .map(|(written, u)| UnitError::Case(written.to_string(), u))
}

/// The decimal number `number` × 10^k, rounded once: its exponent moved by k.
fn shift_decimal(number: &str, k: i32) -> f64 {
    let (mantissa, exponent) = match number.find(['e', 'E']) {
        Some(at) => (&number[..at], number[at + 1..].parse::<i32>().unwrap_or(0)),
        None => (number, 0),
    };
    format!("{mantissa}e{}", exponent + k)
        .parse()
        .expect("a number with its exponent moved is a number")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_unit_gives_the_same_bits_as_the_number_in_the_canonical_unit() {
        use Quantity::*;
        for (q, text, si) in [
            (Pressure, "100kPa", "100000"),
            (Pressure, "100 kPa", "100000"),
            (Pressure, "0.1MPa", "100000"),
            (Pressure, "12.3kPa", "12300"),
            (Pressure, "1.5e2kPa", "150000"),
            (Fraction, "10%", "0.1"),
            (Fraction, "0.00002%", "2e-7"),
            (Fraction, "0.3 %", "0.003"),
            (Time, "1us", "1e-6"),
            (Time, "1µs", "1e-6"),
            (Time, "1μs", "1e-6"),
            (Time, "2.5us", "2.5e-6"),
            (Time, "0.25us", "2.5e-7"),
            (Time, "3ms", "0.003"),
            (Time, "1e-6", "1e-6"),
            (Length, "3mm", "0.003"),
            (Length, "4.5mm", "0.0045"),
            (Stiffness, "1MN/m", "1e6"),
            (Density, "2.65g/cm3", "2650"),
            (Density, "2650kg/m³", "2650"),
        ] {
            let want: f64 = si.parse().unwrap();
            assert_eq!(parse(q, text).unwrap().to_bits(), want.to_bits(), "{text}");
        }
        assert_eq!(parse(Quantity::Minutes, "30s").unwrap(), 0.5);
        assert_eq!(parse(Quantity::Minutes, "2h").unwrap(), 120.0);
        assert!(parse(Quantity::Pressure, "infkPa").unwrap().is_infinite());
        assert!(parse(Quantity::Pressure, "nan").unwrap().is_nan());
    }

    #[test]
    fn a_unit_of_another_quantity_is_named_and_text_is_no_number() {
        use Quantity::*;
        assert_eq!(
            parse(Pressure, "100mm"),
            Err(UnitError::WrongUnit("mm", Length))
        );
        assert_eq!(
            parse(Pressure, "100mm").unwrap_err().to_string(),
            "mm is a unit of length"
        );
        assert_eq!(parse(Length, "1us"), Err(UnitError::WrongUnit("us", Time)));
        assert_eq!(
            parse(Number, "10%"),
            Err(UnitError::WrongUnit("%", Fraction))
        );
        assert_eq!(
            parse(Time, "5min"),
            Err(UnitError::WrongUnit("min", Minutes))
        );
        // A unit of its own in another case is named as it is written.
        assert_eq!(
            parse(Pressure, "100 kpa").unwrap_err().to_string(),
            "kpa is written kPa (units are case-sensitive)"
        );
        assert_eq!(
            parse(Pressure, "0.1mpa"),
            Err(UnitError::Case("mpa".into(), "MPa"))
        );
        assert_eq!(
            parse(Length, "3MM"),
            Err(UnitError::Case("MM".into(), "mm"))
        );
        for text in ["", "abc", "kPa", "1..2kPa", "1 2", "1e", "kpa"] {
            assert_eq!(parse(Pressure, text), Err(UnitError::NotANumber), "{text}");
        }
        assert_eq!(Pressure.accepted(), "Pa, kPa, MPa, GPa");
        assert_eq!(Number.accepted(), "");
    }
}
