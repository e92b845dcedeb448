//! Error classes at the command-line boundary. The library works with `anyhow` inside; where an
//! error arises whose cause a script must be able to tell apart, it is tagged with a [`Class`]
//! (`tag`), and `main` maps the first tag in the error chain to the exit code. Untagged errors are
//! `Class::Other`.

use std::fmt;

/// What kind of failure, and the exit code it gives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// A bad config, argument, sample or checkpoint file, or an output directory that cannot be
    /// written: exit code 2.
    BadInput,
    /// `--backend gpu` (or a named adapter) and no usable GPU device: exit code 3.
    NoDevice,
    /// The run failed physically: a blow-up, a preparation that does not converge or is not at
    /// rest, a neighbour list that cannot be recovered: exit code 4.
    Physical,
    /// Stopped by SIGTERM, SIGINT or SIGUSR1 after writing its checkpoint: `--resume` continues
    /// it. Exit code 5.
    Interrupted,
    /// Anything else: exit code 1.
    Other,
}

impl Class {
    const ALL: [Class; 5] = [
        Class::BadInput,
        Class::NoDevice,
        Class::Physical,
        Class::Interrupted,
        Class::Other,
    ];

    pub fn exit_code(self) -> i32 {
        match self {
            Class::BadInput => 2,
            Class::NoDevice => 3,
            Class::Physical => 4,
            Class::Interrupted => 5,
            Class::Other => 1,
        }
    }

    /// The class whose exit code is `code` (`Other` for any code no class gives).
    pub fn of_exit_code(code: i32) -> Class {
        Class::ALL
            .into_iter()
            .find(|c| c.exit_code() == code)
            .unwrap_or(Class::Other)
    }
}

/// The tag carried in an error chain, above the error it classifies; its text names the class
/// ("bad input: …").
#[derive(Debug)]
struct Tagged {
    class: Class,
    source: Box<dyn std::error::Error + Send + Sync + 'static>,
}

impl std::error::Error for Tagged {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(self.source.as_ref())
    }
}

impl fmt::Display for Tagged {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self.class {
            Class::BadInput => "bad input",
            Class::NoDevice => "no usable GPU device",
            Class::Physical => "the run failed physically",
            Class::Interrupted => "interrupted",
            Class::Other => "error",
        })
    }
}

/// Tag `e` with `class` (the outermost tag wins). An error whose outermost tag is `class` already
/// is left as it is: a second tag would only repeat its name ("bad input: … bad input: …").
pub fn tag(e: anyhow::Error, class: Class) -> anyhow::Error {
    if e.chain()
        .find_map(|c| c.downcast_ref::<Tagged>())
        .map(|t| t.class)
        == Some(class)
    {
        return e;
    }
    anyhow::Error::new(Tagged {
        class,
        source: e.into(),
    })
}

/// The class of an error: its outermost tag, else `BadInput` for an unknown name anywhere in
/// the chain (a stress path, backend, … read from any file or argument), else `Other`.
pub fn class_of(e: &anyhow::Error) -> Class {
    e.chain()
        .find_map(|c| c.downcast_ref::<Tagged>().map(|t| t.class))
        .or_else(|| {
            e.chain()
                .any(|c| c.is::<crate::names::UnknownName>())
                .then_some(Class::BadInput)
        })
        .unwrap_or(Class::Other)
}

/// `Result` helpers: `.class(Class::BadInput)`.
pub trait ResultExt<T> {
    fn class(self, class: Class) -> anyhow::Result<T>;
}

impl<T> ResultExt<T> for anyhow::Result<T> {
    fn class(self, class: Class) -> anyhow::Result<T> {
        self.map_err(|e| tag(e, class))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_outermost_tag_gives_the_exit_code() {
        let e = anyhow::anyhow!("overlap 0.3");
        assert_eq!(class_of(&e), Class::Other);
        let e = tag(e, Class::Physical);
        assert_eq!(class_of(&e).exit_code(), 4);
        assert_eq!(format!("{e:#}"), "the run failed physically: overlap 0.3");
        let e = tag(e.context("shear ctc"), Class::BadInput);
        assert_eq!(class_of(&e).exit_code(), 2);
        assert_eq!(Class::NoDevice.exit_code(), 3);
        // The same class again, above a context, is said once.
        let e = tag(e.context("study s.toml"), Class::BadInput);
        assert_eq!(
            format!("{e:#}"),
            "study s.toml: bad input: shear ctc: the run failed physically: overlap 0.3"
        );
        assert_eq!(Class::Interrupted.exit_code(), 5);
        for c in Class::ALL {
            assert_eq!(Class::of_exit_code(c.exit_code()), c);
        }
        assert_eq!(Class::of_exit_code(137), Class::Other);
    }
}
