//! The companion's control loop as synchronous code (quinn-proto style): the daemon moves
//! bytes and time in and out, every decision is made here, testable without processes.
//!
//! [`inbox`] (operator commands queued by priority: Land/Abort/RTL first, never dropped
//! for ordinary commands),
//! [`silent_teammates`] (what ends a hold on a silent teammate: forget, escalation),
//! [`watch`] (who was heard when: the ground station apart from teammates), [`control_loop`]
//! (mission → safety → setpoint, formation planning, command dispatch), [`health`]
//! (budgets and the companion's health figures).

pub mod control_loop;
pub mod health;
pub mod inbox;
pub mod silent_teammates;
pub mod watch;

pub use control_loop::{ControlLoop, DaemonAction, LoopInput, LoopOutput};
pub use health::{HealthBudgets, HealthMonitor};
pub use inbox::CommandInbox;
pub use watch::LinkWatch;
