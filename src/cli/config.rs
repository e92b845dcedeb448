//! `triax config [KEY] [--toml | --markdown]`: the config keys explained.

use anyhow::Result;
use clap::Args;

const EXAMPLES: &str = "Examples:
  triax config                                every key: default, unit, range, meaning
  triax config shear.confining_pressure       one key explained
  triax config shear                          the keys of a section
  triax config --toml > my.toml               a commented default config file
  triax config --check --config my.toml       check a file; list what it changes
Values may carry a unit wherever a number is due: --set shear.confining_pressure=100kPa,
--set shear.max_axial_strain=10%, --set run.dt=1us, --set sample.d_min=3mm.";

#[derive(Args)]
#[command(after_help = EXAMPLES)]
pub struct ConfigArgs {
    /// A key (shear.confining_pressure) or a section (shear) to explain.
    key: Option<String>,
    /// Write a commented default config file (configs/paper.toml) to stdout.
    #[arg(long, conflicts_with_all = ["key", "markdown"])]
    toml: bool,
    /// Write the config reference (docs/config.md) to stdout.
    #[arg(long, conflicts_with = "key")]
    markdown: bool,
    /// Check a config (the built-in one, or --config FILE, with the --set overrides) as a run
    /// would load it: exit 2 naming the first bad value, else the keys that differ from the
    /// paper's defaults, with their units.
    #[arg(long, conflicts_with_all = ["key", "toml", "markdown"])]
    check: bool,
    /// With --check: the config file to check.
    #[arg(long, requires = "check")]
    config: Option<std::path::PathBuf>,
    /// With --check: override a key by its dotted TOML path (repeatable), as a run's --set.
    #[arg(long = "set", value_name = "KEY=VALUE", requires = "check")]
    sets: Vec<String>,
}

impl ConfigArgs {
    pub fn run(self) -> Result<()> {
        use triax::config::docs;
        use triax::error::{Class, ResultExt};
        if self.check {
            let cfg = super::common::load_config(self.config.as_deref(), &self.sets)?;
            print!("{}", docs::differences(&cfg));
            return Ok(());
        }
        let text = match (self.key.as_deref(), self.toml, self.markdown) {
            (_, true, _) => docs::toml(),
            (_, _, true) => docs::markdown(),
            (Some(k), _, _) => docs::explain(k).class(Class::BadInput)?,
            (None, _, _) => docs::list(),
        };
        print!("{text}");
        Ok(())
    }
}
