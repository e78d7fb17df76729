//! `aircap-companion`: the daemon on each MAV's onboard computer.
//!
//! Pure cores (no I/O, no clocks, no tokio): [`mission`], [`safety`], [`cdt`], and the
//! geometry in [`perception::projection`]. Thin async shells: [`autopilot`], [`camera`],
//! [`recording`], [`sharing`], [`thumbnail`], [`daemon`].

pub mod autopilot;
pub mod camera;
pub mod cdt;
pub mod config;
pub mod daemon;
pub mod formation;
pub mod mission;
pub mod perception;
pub mod recording;
pub mod safety;
pub mod sharing;
pub mod thumbnail;
