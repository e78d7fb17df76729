//! `aircap-hil`: the simulated world (multirotors with ArduCopter-like autopilots, a person,
//! cameras, wind, GPS error, faults) and the MAVLink/Zenoh shell that serves it to companions.
//!
//! - [`world`]: the pure, deterministic, lock-step core (`World::step`).
//! - [`render`]: the CPU rasteriser producing camera frames and their ground truth.
//! - [`mavlink`]: pure translation between MAVLink messages and the world (ArduCopter dialect),
//!   and the per-link stream scheduler.
//! - [`scenario`], [`endpoints`]: configuration.
//! - The `aircap-hil` binary (`src/main.rs`, `shell/`) is the thin real-time shell.

pub mod endpoints;
pub mod mavlink;
pub mod render;
pub mod scenario;
pub mod world;
