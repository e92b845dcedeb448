//! What several commands share: the engine flags, what to do with an earlier run in the output,
//! the config a command loads and the warnings it says.

use anyhow::Result;
use clap::Args;
use std::path::{Path, PathBuf};
use triax::config::Config;
use triax::engine::{BackendChoice, EngineRequest, EngineSpec, GpuPrecision};
use triax::run::{log, Earlier, Resume, VtkArgs};

/// The engine flags of a command; `T` its `--threads` (one count, or `triax bench`'s list).
#[derive(Args, Clone)]
pub struct Common<T: Args = Threads> {
    /// Engine: cpu (f64 reference), gpu (wgpu), auto (a real GPU if there is one, else cpu).
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: BackendChoice,
    #[command(flatten)]
    pub threads: T,
    /// GPU adapter whose name contains this text (also TRIAX_ADAPTER), e.g. llvmpipe.
    #[arg(long)]
    pub adapter: Option<String>,
    /// GPU arithmetic of the positions and pair geometry (also TRIAX_GPU_PRECISION; default
    /// df): f64 (native, adapters with SHADER_F64), df (double-float, any adapter), auto (f64
    /// where the adapter has it). `triax devices` lists what each adapter can run.
    #[arg(long, value_enum)]
    pub gpu_precision: Option<GpuPrecision>,
    /// Override a config key by its dotted TOML path, e.g. --set sample.particles=1000 or
    /// --set shear.confining_pressure=200kPa (repeatable; `triax config` lists the keys).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// `--threads` of a command that runs its engines at one thread count.
#[derive(Args, Clone, Copy)]
pub struct Threads {
    /// CPU threads (0 = all cores). Results do not depend on it.
    #[arg(long = "threads", default_value_t = 0)]
    pub count: usize,
}

/// `triax bench`'s `--threads`: a bench at each count.
#[derive(Args, Clone)]
pub struct ThreadCounts {
    /// CPU threads, comma-separated (0 = all cores): a bench at each count and, for several, a
    /// scaling table (speed-up and parallel efficiency against the first count).
    #[arg(long = "threads", value_delimiter = ',', default_value = "0")]
    pub counts: Vec<usize>,
}

impl<T: Args> Common<T> {
    /// What the flags ask for, at `threads` threads.
    fn request(&self, threads: usize) -> Result<EngineRequest> {
        Ok(EngineRequest {
            backend: self.backend,
            threads,
            adapter: self.adapter.clone(),
            gpu_precision: self.gpu_precision()?,
        })
    }

    /// `--gpu-precision`, else TRIAX_GPU_PRECISION, else df; an unknown value in the
    /// environment is bad input (exit 2) naming the variable and the choices.
    pub fn gpu_precision(&self) -> Result<GpuPrecision> {
        GpuPrecision::given_or_env(self.gpu_precision)
    }
}

/// `--threads count` capped at the cores there are (said where it is).
fn capped(count: usize) -> usize {
    let cores = triax::engine::cpu::cores();
    let (threads, cut) = triax::engine::cpu::capped_threads(count, cores);
    if let Some(warning) = cut {
        log(&format!("warning: {warning}"));
    }
    threads
}

impl Common<ThreadCounts> {
    /// The engine of the command at each of the thread counts, `auto` decided once (and said).
    pub fn specs(&self) -> Result<impl Iterator<Item = EngineSpec> + '_> {
        let decided = self.request(0)?.resolve(&log);
        Ok(self.threads.counts.iter().map(move |&count| EngineSpec {
            threads: capped(count),
            ..decided.clone()
        }))
    }
}

impl Common {
    /// The engine every phase of the command uses: `auto` decided here, and said. A command
    /// calls it once and passes the result on (its study's children get `--backend cpu|gpu`).
    pub fn spec(&self) -> Result<EngineSpec> {
        Ok(self.engine_request()?.resolve(&log))
    }

    /// What the flags ask for, not yet decided (a Slurm study decides at submission, for nodes
    /// that are not this machine).
    pub fn engine_request(&self) -> Result<EngineRequest> {
        self.request(capped(self.threads.count))
    }
}

/// What to do with a different run in the output (a run's identity: README).
#[derive(Args, Clone, Copy)]
pub struct Replace {
    /// Replace the run the output holds, whatever it is (its files are removed first), instead of
    /// refusing one of another identity.
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// With --resume: keep or continue a run begun on another engine (its summary then names
    /// both), instead of refusing it.
    #[arg(long)]
    pub allow_engine_change: bool,
}

/// `--resume` and [`Replace`] of a command that makes one thing (`prepare`, `shear`).
#[derive(Args, Clone, Copy)]
pub struct Rerun {
    /// Continue a killed run from its checkpoint (a preparation's: its sample file's name and
    /// .checkpoint; a shear's: OUT/shear.checkpoint); a finished one is kept where it is this run
    /// (the same identity).
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    replace: Replace,
}

impl Rerun {
    /// What is done with an earlier run in the output: resumed (one must be there) with
    /// --resume, else none resumed.
    pub fn earlier(self) -> Earlier {
        let resume = if self.resume {
            Resume::Required
        } else {
            Resume::No
        };
        self.replace.earlier(resume)
    }
}

impl Replace {
    pub fn earlier(self, resume: Resume) -> Earlier {
        Earlier {
            resume,
            overwrite: self.overwrite,
            engine_change: self.allow_engine_change,
            can_extend: false,
        }
    }
}

/// A flag's strain or fraction as `--set` reads one: a bare number (0.01) or a percentage (1%).
pub fn fraction(text: &str) -> Result<f64, String> {
    use triax::config::units::{parse, Quantity};
    parse(Quantity::Fraction, text)
        .map_err(|e| format!("{e}: a strain is a fraction (0.01) or a percentage (1%)"))
}

/// `--vtk-every N | --vtk-every-strain E [--vtk-contacts]` of a command that shears (the
/// snapshots go into the run's vtk/: OUT/vtk for `shear`, OUT/ctc/vtk and OUT/psc/vtk for
/// `paper`); the config, and so its series rows, may be known only later.
#[derive(Clone, Copy, clap::Args)]
pub struct VtkFlags {
    /// ParaView snapshots every N series rows into the run's vtk/ (.vtu + .pvd).
    #[arg(long = "vtk-every", id = "vtk_every", value_name = "N",
          value_parser = clap::value_parser!(u64).range(1..))]
    pub every: Option<u64>,
    /// ParaView snapshots every E of axial strain (a fraction: 0.01 is 1 %), instead of
    /// --vtk-every.
    #[arg(
        long = "vtk-every-strain",
        value_name = "E",
        conflicts_with = "vtk_every",
        value_parser = fraction
    )]
    pub every_strain: Option<f64>,
    /// With --vtk-every or --vtk-every-strain: the contact force network too (line cells).
    #[arg(long = "vtk-contacts")]
    pub contacts: bool,
}

impl VtkFlags {
    /// The snapshots in series rows of `cfg`'s shear (known only once the config is).
    pub fn args(&self, cfg: &Config) -> Result<Option<VtkArgs>> {
        let every =
            triax::vtk::every_rows(self.every, self.every_strain, cfg.shear.output_interval)?;
        Ok(VtkArgs::new(every, self.contacts))
    }
}

/// `--config F`, or the deprecated positional CONFIG (said so on stderr).
pub fn config_file(flag: Option<PathBuf>, positional: Option<PathBuf>) -> Option<PathBuf> {
    if let Some(p) = &positional {
        log(&format!(
            "note: a config file as the first argument is deprecated; write --config {} (the positional form goes in the next release)",
            p.display()
        ));
    }
    flag.or(positional)
}

/// A config file (or the built-in paper config) with `--set`, its warnings logged.
pub fn load_config(path: Option<&Path>, sets: &[String]) -> Result<Config> {
    let cfg = Config::load(path, sets)?;
    log_warnings(&cfg);
    Ok(cfg)
}

pub fn log_warnings(cfg: &Config) {
    triax::run::log_warnings("", cfg);
}
