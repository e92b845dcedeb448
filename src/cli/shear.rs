//! `triax shear`: one run of a saved sample along a stress path.

use super::common::{config_file, Common, Rerun, VtkFlags};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use triax::records;
use triax::run::{shear_config, shear_path, shear_runs_to, Resume, RunTarget, ShearConfig};
use triax::sample;

const EXAMPLES: &str = "Examples:
  triax shear --sample tests/data/sample1000.bin --path ctc --out out/ctc
  triax shear --sample out/paper/sample.bin --path psc --out out/psc --set shear.max_axial_strain=5%
  triax shear --sample tests/data/sample1000.bin --path tt --set shear.b=0.5 --out out/tt
  triax shear --sample tests/data/sample1000.bin --path ctc --out out/ctc --resume
  triax shear --sample tests/data/sample1000.bin --path ctc --out out/ctc --extend --set shear.max_axial_strain=20%
  triax shear --config configs/programs/k0.toml --sample tests/data/sample1000.bin --out out/k0";

#[derive(Args)]
#[command(after_help = EXAMPLES)]
pub struct ShearArgs {
    /// Config file for the material, run and shear (default: the config embedded in the
    /// sample); the [sample] and [prepare] sections are always the sample's own.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Deprecated: the config file as the first argument; use --config.
    #[arg(value_name = "CONFIG", hide = true, conflicts_with = "config")]
    config_arg: Option<PathBuf>,
    /// The sample to shear (written by `triax prepare` or `triax paper`).
    #[arg(long)]
    sample: PathBuf,
    /// The stress path (left out with a config of a [program]: its stages name their paths).
    #[arg(long, value_enum)]
    path: Option<records::StressPath>,
    /// The run directory: series.csv, summary.json, identity.json, config.toml (and vtk/).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    vtk: VtkFlags,
    #[command(flatten)]
    rerun: Rerun,
    /// Continue the finished run in --out to a larger shear.max_axial_strain (given with --set)
    /// from the state it kept at its end (OUT/end.checkpoint), its series appended, as if it had
    /// been run there straight; every other setting, the sample and the engine must be the
    /// run's own. A run of this same identity is kept or resumed as with --resume.
    #[arg(long, conflicts_with = "overwrite")]
    extend: bool,
    #[command(flatten)]
    common: Common,
}

impl ShearArgs {
    /// The run with `--config` (default: the sample's own) and `--set`, on the sample's own
    /// [sample] and [prepare].
    pub fn run(self) -> Result<()> {
        let config = config_file(self.config, self.config_arg);
        let mut earlier = self.rerun.earlier();
        earlier.can_extend = true;
        if self.extend {
            if !records::holds_run(&self.out) {
                return Err(triax::error::tag(
                    anyhow::anyhow!(
                        "--extend: {} holds no run to extend (leave out --extend to run this one \
                         afresh)",
                        self.out.display()
                    ),
                    triax::error::Class::BadInput,
                ));
            }
            earlier.resume = Resume::Extend;
        }
        let sets = &self.common.sets;
        let loaded = sample::load(&self.sample)?;
        let source = match &config {
            Some(p) => ShearConfig::File(Some(p)),
            None => ShearConfig::Sample,
        };
        let cfg = shear_config(source, sets, &loaded)?;
        let vtk = self.vtk.args(&cfg)?;
        let path = shear_path(&cfg, self.path, "--path")?;
        let target = RunTarget {
            cfg: &cfg,
            sample: &loaded,
            path,
            out: self.out,
        };
        shear_runs_to(&self.common.spec()?, &[target], vtk, earlier).map(|_| ())
    }
}
