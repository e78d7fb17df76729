//! Sharing over Zenoh: [`TeamLink`] (async shell) publishes this MAV's detections, state,
//! estimate, plan and calibration and yields teammates'; [`TeamTable`] (pure) tracks who is on
//! the team, dropping a teammate after a silence and taking it back when it returns.

pub mod own_state;
pub mod team_link;
pub mod team_table;

pub use own_state::{MAX_OWN_STATE_AGE_S, state_to_share};
pub use team_link::{LinkCounters, TeamLink, TeamLinkOptions, TeamMessage, TeamUpdate};
pub use team_table::{TeamEvent, TeamTable, TeammateView};
