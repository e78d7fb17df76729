//! `aircap-companion`: the daemon on each MAV's onboard computer.
//!
//! Pure cores (no I/O, no clocks, no tokio): [`mission`], [`safety`], and the perception
//! loop core [`perception::loop_core`]; the CDT filter, the detectors and the box/3D geometry
//! are the `aircap-perception` crate's (re-exported as [`cdt`] and under [`perception`]).
//! Thin async shells: [`autopilot`], [`camera`], [`recording`], [`sharing`], [`thumbnail`], [`daemon`].

pub mod autopilot;
pub mod camera;
pub mod clock;
pub mod command_auth;
pub mod command_gate;
pub mod command_intake;
pub mod config;
pub mod control;
pub mod daemon;
pub mod formation;
pub mod mavlink_signing;
pub mod mission;
pub mod perception;
pub mod process_memory;
pub mod recording;
pub mod safety;
pub mod sharing;
pub mod thumbnail;

/// The CDT filter lives in `aircap-perception` (the offline job reuses it); re-exported so
/// that `crate::cdt::…` paths keep working.
pub use aircap_perception::cdt;
