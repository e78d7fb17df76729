//! Reliability harnesses.
//!
//! [`inputs`]: one pure entry point per untrusted input the system parses (wire messages,
//! MAVLink frames, MCAP files, configs, model descriptions). The `cargo fuzz` targets in
//! `fuzz/` call them, and `tests/fuzz_corpus.rs` replays the committed corpora and every
//! crasher through the same functions on the stable toolchain, in the normal test suite.
//!
//! [`faults`]: the seeded fault campaign (`fault-campaign` binary): the hil world and the
//! companions' pure cores for 3 MAVs, one drawn fault per seed, invariants at every step.

#[cfg(feature = "campaign")]
pub mod faults;
pub mod inputs;
