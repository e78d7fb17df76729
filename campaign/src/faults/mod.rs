//! The seeded fault campaign (issue 16): the hil world and, per MAV, the companion's pure
//! cores (mission, safety filter, offset planner, perception core with CDT and the sim
//! detector) in lock-step on the virtual clock; one fault drawn per seed; invariants checked
//! at every 20 Hz control step.
//!
//! * [`schedule`]: the fault kinds and how a seed draws one (time, MAV, size).
//! * [`fleet`]: one companion's cores and the thin shell around them (what `daemon.rs` does
//!   with real I/O), built from `companion/config/hil-mav<N>.toml`.
//! * [`run`]: one seed's run, its invariants and its recovery times.
//! * [`recording`]: each MAV's recorder in the loop (crash-point copies, disk full).
//! * [`report`]: the per-fault table.
//!
//! The shell here mirrors `daemon.rs`'s control loop as of this branch; when that loop becomes
//! a synchronous `ControlLoop::tick`, [`fleet::Companion::tick`] should call it instead.

pub mod fleet;
pub mod recording;
pub mod report;
pub mod run;
pub mod schedule;

pub use report::{Report, render_table};
pub use run::{RunOptions, RunResult, Violation, run_seed, run_seed_with};
pub use schedule::{Fault, FaultKind, draw};
