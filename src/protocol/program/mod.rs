//! Loading programs: a test as a list of stages (`[[program.stage]]`), each a path, its rate
//! and stresses, and where it stops. Its rooms: `until` (the stop conditions).

mod until;

pub use until::{Bound, Quantity, Until, UntilSpec};
