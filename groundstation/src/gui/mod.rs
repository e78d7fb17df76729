//! The operator's window (egui/eframe): the live fleet view during a flight and the
//! after-the-flight tab.
//!
//! - [`model`]: plain data built from protocol messages (fleet state, staleness, alerts,
//!   command/ack tracking); time is an argument, no egui, unit-tested.
//! - [`views`]: the map, per-MAV panels, commands, alerts, thumbnails, after the flight.
//! - [`link`]: the thin Zenoh shell (same keys and messages as the `aircap-gcs` CLI).
//! - [`app`]: one frame = pump the link into the model, then draw the views.
//!
//! Entry: [`run`].

pub mod app;
pub mod config;
pub mod fit_child;
pub mod link;
pub mod model;
pub mod results_loader;
pub mod screenshot;
pub mod views;

pub use app::GuiApp;
pub use config::GuiConfig;

use std::sync::Arc;

use aircap_protocol::keys::FleetKeys;

/// Open the window and run until it is closed.
pub fn run(config: GuiConfig) -> anyhow::Result<()> {
    let keys = FleetKeys::new(&config.fleet)?;
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title(format!("AirCap ground station — fleet {}", config.fleet))
            .with_inner_size(config.window_size),
        renderer: eframe::Renderer::Glow,
        // Dithering only hides banding in gradients, which the GUI has none of; it is the
        // costliest part of egui's fragment shader under software rendering.
        dithering: false,
        ..Default::default()
    };
    eframe::run_native(
        "aircap-gui",
        options,
        Box::new(move |cc| {
            let ctx = cc.egui_ctx.clone();
            let wake: link::Wake = Arc::new(move || ctx.request_repaint());
            let link = link::Link::start(config.zenoh.clone(), keys, wake)?;
            Ok(Box::new(GuiApp::new(config, Some(link))?))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the GUI window: {e}"))
}
