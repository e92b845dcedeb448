//! The triax command line: parse, dispatch to the command's room (`cli`), map an error to its
//! exit code (`triax::error`).

mod cli;

use anyhow::Result;
use clap::{Parser, Subcommand};
use cli::{bench, config, paper, prepare, report, shear, study, sweep};

#[derive(Parser)]
#[command(
    name = "triax",
    version,
    about = "DEM element tests (CTC, PSC) on periodic sphere packings"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Also print the lines for developers (where each phase's step time went).
    #[arg(long, global = true)]
    verbose: bool,
}

#[derive(Subcommand)]
enum Command {
    /// The paper: prepare the sample, then CTC and PSC from that same sample, with all outputs.
    Paper(paper::PaperArgs),
    /// Build and isotropically compress a sample, and save it (checkpoints to OUT.checkpoint).
    Prepare(prepare::PrepareArgs),
    /// Shear a saved sample along a stress path.
    Shear(shear::ShearArgs),
    /// Throughput of the shear phase on a dense frictional packing.
    Bench(bench::BenchArgs),
    /// Speed against accuracy: CTC of a saved sample at several time steps on each engine, against
    /// the CPU at the finest, and the precision of stored positions under the affine increment.
    Sweep(sweep::SweepArgs),
    /// report.md and figures from run directories: figures 2–12 and the paper's checks for one
    /// CTC and one PSC run; the states along each path and four figures for any other set.
    Report(report::ReportArgs),
    /// List the GPU adapters wgpu sees.
    #[command(after_help = "Example:\n  triax devices")]
    Devices,
    /// The config keys: every key with its default, unit, range and meaning; one key (or a
    /// section) explained; or a commented default config file.
    Config(config::ConfigArgs),
    /// A study: the element tests of a study file (configs/studies/), run here or on Slurm.
    /// Re-running it skips finished tasks and resumes unfinished ones.
    #[command(args_conflicts_with_subcommands = true)]
    Study(study::StudyArgs),
}

impl Command {
    /// Whether the command runs work that a signal should stop at a checkpoint (`triax::stop`),
    /// rather than at once.
    fn checkpoints(&self) -> bool {
        match self {
            Command::Paper(_) | Command::Prepare(_) | Command::Shear(_) => true,
            Command::Sweep(_) => true,
            // `study collect` too: it finishes its files, then exits 5 (`study::collect_here`).
            Command::Study(_) => true,
            Command::Bench(_) | Command::Report(_) | Command::Devices => false,
            Command::Config(_) => false,
        }
    }

    fn run(self) -> Result<()> {
        match self {
            Command::Paper(a) => a.run(),
            Command::Prepare(a) => a.run(),
            Command::Shear(a) => a.run(),
            Command::Bench(a) => a.run(),
            Command::Sweep(a) => a.run(),
            Command::Report(a) => a.run(),
            Command::Devices => cli::devices::run(),
            Command::Config(a) => a.run(),
            Command::Study(a) => a.run(),
        }
    }
}

fn main() {
    let runtime = private_runtime_dir();
    let cli = Cli::parse();
    triax::console::set_verbose(cli.verbose);
    if cli.command.checkpoints() {
        triax::stop::install();
    }
    let code = match cli.command.run() {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("triax: error: {e:#}");
            triax::error::class_of(&e).exit_code()
        }
    };
    // Not left behind in /tmp: a study or a Slurm array runs triax thousands of times.
    if let Some(dir) = runtime {
        let _ = std::fs::remove_dir_all(dir);
    }
    std::process::exit(code);
}

/// Mesa's Vulkan drivers complain on stderr when probed without a runtime directory, although
/// nothing is wrong: without XDG_RUNTIME_DIR, a private one for this process (and its study
/// children, which inherit it), removed at its end.
fn private_runtime_dir() -> Option<std::path::PathBuf> {
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return None;
    }
    let dir = std::env::temp_dir().join(format!("triax-runtime-{}", std::process::id()));
    std::fs::create_dir_all(&dir).ok()?;
    std::env::set_var("XDG_RUNTIME_DIR", &dir);
    Some(dir)
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// `path` and the help-less arguments of `cmd` and its visible subcommands.
    fn undocumented(cmd: &clap::Command, path: &str, found: &mut Vec<String>) {
        for arg in cmd.get_arguments() {
            let generated = matches!(arg.get_id().as_str(), "help" | "version");
            if !arg.is_hide_set() && !generated && arg.get_help().is_none() {
                found.push(format!("triax{path} {}", arg.get_id()));
            }
        }
        for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
            undocumented(sub, &format!("{path} {}", sub.get_name()), found);
        }
    }

    /// Every flag and argument a user sees in `--help` says what it is: a bare
    /// `--out <OUT> [default: out/paper]` leaves a newcomer to guess it is a directory.
    #[test]
    fn every_visible_argument_has_a_help_line() {
        let mut found = Vec::new();
        undocumented(&Cli::command(), "", &mut found);
        assert!(found.is_empty(), "arguments without a help line: {found:?}");
    }
}
