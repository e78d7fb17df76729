//! The window's parts; each draws from the model and returns what the operator asked for.

pub mod after_flight;
pub mod alerts;
pub mod camera_overlay;
pub mod commands;
pub mod map;
pub mod mav_panel;
pub mod plots;
pub mod scene3d;
pub mod style;
pub mod thumbnails;
