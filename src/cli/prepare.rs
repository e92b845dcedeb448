//! `triax prepare`: build and isotropically compress a sample, and save it.

use super::common::{config_file, load_config, Common, Rerun};
use anyhow::Result;
use clap::Args;
use std::path::{Path, PathBuf};
use triax::run::prepare_to;

const EXAMPLES: &str = "Examples:
  triax prepare --out out/s1000 --set sample.particles=1000      writes out/s1000/sample.bin
  triax prepare --config my.toml --out out/mine.bin
  triax prepare --out out/s1000 --set sample.particles=1000 --resume";

#[derive(Args)]
#[command(after_help = EXAMPLES)]
pub struct PrepareArgs {
    /// Config file (default: the built-in paper config).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Deprecated: the config file as the first argument; use --config.
    #[arg(value_name = "CONFIG", hide = true, conflicts_with = "config")]
    config_arg: Option<PathBuf>,
    /// Where to write the sample: a directory, which gets DIR/sample.bin (and its sidecar
    /// sample.bin.json); or, ending in .bin, the sample file itself.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    rerun: Rerun,
    #[command(flatten)]
    common: Common,
}

impl PrepareArgs {
    pub fn run(self) -> Result<()> {
        let config = config_file(self.config, self.config_arg);
        let cfg = load_config(config.as_deref(), &self.common.sets)?;
        let earlier = self.rerun.earlier();
        prepare_to(&cfg, &self.common.spec()?, &sample_file(&self.out), earlier).map(|_| ())
    }
}

/// The sample file of `prepare --out`: OUT itself where it ends in .bin, else OUT/sample.bin.
fn sample_file(out: &Path) -> PathBuf {
    if out.extension().is_some_and(|e| e == "bin") {
        out.to_path_buf()
    } else {
        out.join("sample.bin")
    }
}
