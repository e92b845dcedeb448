//! One name, one parser: every enum that appears in a file or on the command line (a stress path,
//! a backend, a runner, …) is declared with [`named!`], which writes its name table once and
//! derives from it `Display`, `FromStr`, serde and clap. An unknown name is an [`UnknownName`]
//! error that lists the choices; `error::class_of` maps it to exit code 2 wherever it is read.

use std::fmt;

/// A name that is not one of the choices of its kind.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownName {
    /// What kind of name was read ("stress path", "backend", …).
    pub what: &'static str,
    /// The text read.
    pub got: String,
    /// Every accepted name, in declaration order.
    pub choices: Vec<&'static str>,
}

impl fmt::Display for UnknownName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown {} \"{}\" (choices: {})",
            self.what,
            self.got,
            self.choices.join(", ")
        )
    }
}

impl std::error::Error for UnknownName {}

/// Whether `v` is its kind's default: serde's `skip_serializing_if` for a choice left out of a
/// config's TOML at its default (so that a config without it reads as it did before it existed).
pub fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// Declare an enum by its name table:
/// `named! { /// doc  pub enum Backend("backend") { /// doc  Cpu = "cpu", Gpu = "gpu" } }`.
/// Gives `ALL`, `name()`, `Display`, `FromStr` (error [`UnknownName`]), `Serialize`,
/// `Deserialize` and `clap::ValueEnum`, all through the one table.
#[macro_export]
macro_rules! named {
    (
        $(#[$meta:meta])*
        $vis:vis enum $T:ident ($what:literal) {
            $( $(#[$vmeta:meta])* $V:ident = $name:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        $vis enum $T {
            $( $(#[$vmeta])* $V ),+
        }

        impl $T {
            /// Every value, in declaration order.
            pub const ALL: &'static [$T] = &[$($T::$V),+];

            /// The name it is written and read as.
            pub fn name(self) -> &'static str {
                match self {
                    $($T::$V => $name),+
                }
            }

            /// Every value's name, in declaration order: the choices an error or a key lists.
            pub fn names() -> Vec<&'static str> {
                Self::ALL.iter().map(|v| v.name()).collect()
            }
        }

        impl ::std::fmt::Display for $T {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::std::str::FromStr for $T {
            type Err = $crate::names::UnknownName;

            fn from_str(s: &str) -> ::std::result::Result<Self, Self::Err> {
                Self::ALL
                    .iter()
                    .copied()
                    .find(|v| v.name() == s)
                    .ok_or_else(|| $crate::names::UnknownName {
                        what: $what,
                        got: s.to_string(),
                        choices: Self::names(),
                    })
            }
        }

        impl ::serde::Serialize for $T {
            fn serialize<S: ::serde::Serializer>(&self, s: S) -> ::std::result::Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl<'de> ::serde::Deserialize<'de> for $T {
            fn deserialize<D: ::serde::Deserializer<'de>>(d: D) -> ::std::result::Result<Self, D::Error> {
                let text = <String as ::serde::Deserialize>::deserialize(d)?;
                text.parse().map_err(<D::Error as ::serde::de::Error>::custom)
            }
        }

        impl ::clap::ValueEnum for $T {
            fn value_variants<'a>() -> &'a [Self] {
                Self::ALL
            }

            fn to_possible_value(&self) -> Option<::clap::builder::PossibleValue> {
                Some(::clap::builder::PossibleValue::new(self.name()))
            }
        }
    };
}

#[cfg(test)]
mod tests {
    crate::named! {
        /// A test kind.
        enum Fruit("fruit") {
            Apple = "apple",
            /// With a doc comment.
            Pear = "pear",
        }
    }

    #[test]
    fn every_name_prints_and_parses_back() {
        for &f in Fruit::ALL {
            assert_eq!(f.to_string().parse::<Fruit>(), Ok(f));
            let json = serde_json::to_string(&f).unwrap();
            assert_eq!(json, format!("\"{}\"", f.name()));
            assert_eq!(serde_json::from_str::<Fruit>(&json).unwrap(), f);
        }
    }

    #[test]
    fn an_unknown_name_lists_the_choices() {
        let e = "plum".parse::<Fruit>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown fruit \"plum\" (choices: apple, pear)"
        );
        let e = serde_json::from_str::<Fruit>("\"Apple\"").unwrap_err();
        assert!(e.to_string().contains("choices: apple, pear"), "{e}");
    }

    #[test]
    fn an_unknown_name_is_bad_input_wherever_it_is_read() {
        let e = anyhow::Error::new("tpu".parse::<Fruit>().unwrap_err()).context("tasks.csv row 3");
        assert_eq!(crate::error::class_of(&e), crate::error::Class::BadInput);
    }
}
