//! Where a config value came from, so that an error names it: a `--set`, a line of the config
//! file, or (for overrides a caller names itself, a study's entries) nothing more.

use std::path::Path;

/// The sources of one config: its TOML text (from a file or not) and the overrides on it.
pub(super) struct Origins<'a> {
    text: &'a str,
    file: Option<&'a Path>,
    /// (key, the override as written), in order: the last one of a key is in effect.
    sets: Vec<(String, &'a str)>,
    /// How an override is named: "--set " on the command line, "" where the caller's context
    /// already names it.
    set_label: &'static str,
}

impl<'a> Origins<'a> {
    pub fn new(text: &'a str, file: Option<&'a Path>, set_label: &'static str) -> Self {
        Origins {
            text,
            file,
            sets: Vec::new(),
            set_label,
        }
    }

    pub fn add_set(&mut self, key: &str, set: &'a str) {
        self.sets.push((key.to_string(), set));
    }

    /// A note for each key given more than once with other values (the last is in effect), on
    /// the command line ("--set "): a second `--set` of a key is taken, said, never unsaid.
    pub fn repeated(&self) -> Vec<String> {
        if self.set_label.is_empty() {
            return Vec::new();
        }
        let mut notes = Vec::new();
        for (i, (key, last)) in self.sets.iter().enumerate() {
            let earlier: Vec<&str> = self.sets[..i]
                .iter()
                .filter(|(k, s)| k == key && s != last)
                .map(|(_, s)| *s)
                .collect();
            let later = self.sets[i + 1..].iter().any(|(k, _)| k == key);
            if !earlier.is_empty() && !later {
                notes.push(format!(
                    "note: {key} is given more than once: the last, {}{last}, is taken (not {})",
                    self.set_label,
                    earlier.join(", ")
                ));
            }
        }
        notes
    }

    /// Where the value of `key` came from ("--set shear.x=1", "run.toml line 4"); None where the
    /// caller's own context says it.
    pub fn of(&self, key: &str) -> Option<String> {
        if let Some((_, set)) = self.sets.iter().rev().find(|(k, _)| k == key) {
            return (!self.set_label.is_empty()).then(|| format!("{}{set}", self.set_label));
        }
        let line = line_of(self.text, key);
        match (self.file, line) {
            (Some(f), Some(n)) => Some(format!("{} line {n}", f.display())),
            (Some(f), None) => Some(f.display().to_string()),
            (None, Some(n)) => Some(format!("config line {n}")),
            (None, None) => None,
        }
    }

    /// `e` with where `key`'s value came from as its context.
    pub fn wrap(&self, key: &str, e: anyhow::Error) -> anyhow::Error {
        match self.of(key) {
            Some(o) => e.context(o),
            None => e,
        }
    }
}

/// The line (from 1) of TOML `text` that sets dotted `key`, or opens it as a table.
fn line_of(text: &str, key: &str) -> Option<usize> {
    let bare = |s: &str| s.replace(['"', '\'', ' ', '\t'], "");
    let mut section = String::new();
    for (n, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.starts_with('#') {
            continue;
        }
        let name = if let Some(h) = l.strip_prefix('[') {
            section = bare(h.trim_start_matches('[').split(']').next().unwrap_or(""));
            section.clone()
        } else if let Some((k, _)) = l.split_once('=') {
            match section.as_str() {
                "" => bare(k),
                s => format!("{s}.{}", bare(k)),
            }
        } else {
            continue;
        };
        if name == key {
            return Some(n + 1);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_is_traced_to_its_set_or_its_line() {
        let text =
            "# run\n[sample]\nparticles = 8\n\n[shear.path]\nx1 = \"b\"\n[\"run\"]\n\"dt\" = 1\n";
        let mut o = Origins::new(text, Some(Path::new("run.toml")), "--set ");
        o.add_set("shear.b", "shear.b=2");
        assert_eq!(o.of("sample.particles").unwrap(), "run.toml line 3");
        assert_eq!(o.of("shear.path.x1").unwrap(), "run.toml line 6");
        assert_eq!(o.of("shear.path").unwrap(), "run.toml line 5");
        assert_eq!(o.of("run.dt").unwrap(), "run.toml line 8");
        assert_eq!(o.of("shear.b").unwrap(), "--set shear.b=2");
        assert_eq!(o.of("material.kn").unwrap(), "run.toml");
        let mut plain = Origins::new("", None, "");
        plain.add_set("shear.b", "shear.b=2");
        assert_eq!((plain.of("shear.b"), plain.of("run.dt")), (None, None));
    }

    #[test]
    fn a_key_set_twice_is_said_with_the_value_taken() {
        // Two --set of one key: the last was taken without a word.
        let mut o = Origins::new("", None, "--set ");
        for set in [
            "shear.b=0.2",
            "run.dt=1us",
            "shear.b=0.3",
            "run.dt=1us",
            "shear.b=0.4",
        ] {
            o.add_set(set.split_once('=').unwrap().0, set);
        }
        assert_eq!(
            o.repeated(),
            ["note: shear.b is given more than once: the last, --set shear.b=0.4, is taken (not \
              shear.b=0.2, shear.b=0.3)"]
        );
        let mut plain = Origins::new("", None, "");
        plain.add_set("shear.b", "shear.b=2");
        plain.add_set("shear.b", "shear.b=3");
        assert!(
            plain.repeated().is_empty(),
            "a caller's overrides say their own"
        );
    }
}
