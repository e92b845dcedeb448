//! `triax paper`: prepare the sample (or reuse one), CTC and PSC from it, the report.

use super::common::{load_config, Common, Replace, VtkFlags};
use anyhow::Result;
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Instant;
use triax::records;
use triax::run::Resume;

const EXAMPLES: &str = "Examples:
  triax paper --out out/paper                 the paper: 8000 spheres, CTC and PSC to 10 %
  triax paper --out out/quick --set sample.particles=1000 --set shear.max_axial_strain=2%
  triax paper --sample out/paper/sample.bin --out out/p200 --set shear.confining_pressure=200kPa
  triax paper --out out/paper --resume        continue a killed run
  triax paper --out out/paper --extend --set shear.max_axial_strain=20%   go on past its end
Config keys, units and ranges: triax config";

#[derive(Args)]
#[command(after_help = EXAMPLES)]
pub struct PaperArgs {
    /// Config file (default: the built-in paper config, equal to configs/paper.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory: the sample (sample.bin), the runs (ctc/, psc/), the figures and
    /// report.md.
    #[arg(long, default_value = "out/paper")]
    out: PathBuf,
    /// Reuse a sample saved by `triax prepare` (or an earlier `paper`) instead of preparing
    /// one; its own [sample] and [prepare] sections are the run's.
    #[arg(long)]
    sample: Option<PathBuf>,
    /// Continue a killed run in --out: reuse its finished sample, or resume its preparation
    /// from OUT/sample.bin.checkpoint; then keep finished shears and resume checkpointed ones
    /// (each only where it is this run: the same identity).
    #[arg(long)]
    resume: bool,
    /// Continue the finished paper in --out to a larger shear.max_axial_strain (given with
    /// --set): its sample kept, each shear extended from the state it kept at its end, as
    /// `triax shear --extend` does, and the report made again.
    #[arg(long, conflicts_with = "overwrite")]
    extend: bool,
    #[command(flatten)]
    replace: Replace,
    #[command(flatten)]
    vtk: VtkFlags,
    #[command(flatten)]
    common: Common,
}

impl PaperArgs {
    pub fn run(self) -> Result<()> {
        let cfg = load_config(self.config.as_deref(), &self.common.sets)?;
        let vtk = self.vtk.args(&cfg)?;
        let resume = match (self.extend, self.resume) {
            (true, _) => Resume::Extend,
            (false, true) => Resume::IfAny,
            (false, false) => Resume::No,
        };
        let mut earlier = self.replace.earlier(resume);
        earlier.can_extend = true;
        let out = &self.out;
        if self.extend
            && !triax::run::PAPER_PATHS
                .iter()
                .any(|p| records::holds_run(&out.join(p.name())))
        {
            return Err(triax::error::tag(
                anyhow::anyhow!(
                    "--extend: {} holds no paper's shears to extend (leave out --extend to run \
                     the paper afresh)",
                    out.display()
                ),
                triax::error::Class::BadInput,
            ));
        }
        let spec = self.common.spec()?;
        let start = Instant::now();
        let done = triax::run::paper(&cfg, &spec, out, self.sample.as_deref(), earlier, vtk)?;
        print_paper(done.info.as_ref(), &done.sample.state, &done.summaries);
        print_report(&done.report, out);
        println!(
            "  total wall time {:.1} s; outputs in {}",
            start.elapsed().as_secs_f64(),
            out.display()
        );
        Ok(())
    }
}

/// What the report of the paper in `out` says.
fn print_report(report: &triax::report::ReportSummary, out: &Path) {
    let holds = report.checks.iter().filter(|c| c.holds).count();
    let caveat = match &report.reduced {
        Some(why) => format!(" (reduced run: indicative, {why})"),
        None => String::new(),
    };
    println!(
        "  report: {} figures, {}/{} conclusion checks hold{caveat} -> {}",
        report.figures.len(),
        holds,
        report.checks.len(),
        out.join("report.md").display()
    );
}

fn print_paper(
    info: Option<&records::PrepareInfo>,
    state: &triax::engine::State,
    summaries: &[records::Summary],
) {
    // The device line is a shear's: the shears may run side by side on a share of the cores
    // each, while the preparation had them all.
    println!(
        "triax paper: {} spheres, {} backend (each shear: {})",
        summaries[0].particles, summaries[0].backend, summaries[0].device
    );
    match info {
        Some(info) => println!(
            "  after isotropic compression: e0 = {:.4} (paper 0.57), cn0 = {:.3} (paper 5.94)",
            info.e0, info.cn0
        ),
        None => println!(
            "  the sample: e0 = {:.4} (paper 0.57); cn0 not known without its sidecar",
            triax::measure::void_ratio(&state.cell, state.solid_volume())
        ),
    }
    for s in summaries {
        let (mean, max) = (s.servo_mean_dev_pa, s.servo_max_dev_pa);
        let servo = match mean.is_finite() && max.is_finite() {
            true => format!("servo dev mean {mean:.0} Pa max {max:.0} Pa"),
            // The paper's paths (CTC, PSC) hold σ3 at the confining pressure.
            false => triax::run::servo_text(mean, max, s.end.eps1, true),
        };
        println!(
            "  {}: peak σI/σIII {:.3} at ε1 {:.2} %, b at peak {:.3}, at end σI/σIII {:.3} b {:.3}; {}",
            s.path.name(), s.peak.ratio, 100.0 * s.peak.eps1, s.peak.b, s.end.ratio, s.end.b, servo
        );
    }
    println!("  paper: PSC b 0.396 at peak, 0.314 at 10 %; PSC peak above CTC");
}
