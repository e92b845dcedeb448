//! Loading programs: a test as a list of stages (`[[program.stage]]`, or a built-in program
//! that expands to them), each a path, its rate and stresses, and where it stops; run as one
//! shear session driven stage by stage (`protocol::Session`). Its rooms: `until` (the stop
//! conditions), `stages` (expanding and checking `[program]`), `builtins` (the built-in
//! programs), `probes` (strain probes from one state) and `run` (the driver and the summary's stage sections). docs/programs.md is the
//! user's page.

mod builtins;
mod probes;
mod run;
mod stages;
mod until;

pub use run::{first_loading, holds_a_stress, run_name, run_program, summaries};
pub use stages::{max_steps, stages, Stage, MAX_STEPS};
pub use until::{signed_q, Bound, Quantity, Until, UntilSpec};
