//! The shell half of the sim clock: the hil's `SimClock` messages into a [`SimClockFeed`],
//! and a wall-clock watchdog that names a stalled sim clock.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{Alert, Severity, SimClock};
use aircap_transport::TypedSubscriber;

use super::{Clock, SimClockFeed};

/// The watchdog checks this often (wall time) and repeats its warning at most this often.
const WATCHDOG_PERIOD: Duration = Duration::from_secs(1);
const REPEAT_WARNING: Duration = Duration::from_secs(10);

/// Subscribes to the hil's sim clock and feeds `feed` until the session closes.
pub async fn spawn_feed(session: &zenoh::Session, keys: &FleetKeys, feed: SimClockFeed) -> anyhow::Result<String> {
    let key = keys.key(Node::Simulator, Topic::SimClock);
    // Only the newest time matters; a small queue is enough.
    let mut sub = TypedSubscriber::<SimClock>::with_capacity(session, key.clone(), 64).await?;
    tokio::spawn(async move {
        while let Some(r) = sub.recv().await {
            feed.advance(r.msg.sim_time);
        }
    });
    Ok(key)
}

/// What the watchdog concludes from the wall time since the sim clock was last heard.
#[derive(Debug, Clone, PartialEq)]
pub enum StallCheck {
    Running,
    /// Silent for longer than the threshold: warn (at most every [`REPEAT_WARNING`]).
    Stalled {
        silent_s: f64,
    },
    NeverHeard {
        waited_s: f64,
    },
}

/// Pure: the watchdog's verdict.
pub fn check_stall(silence: Option<Duration>, waited: Duration, threshold_s: f64) -> StallCheck {
    match silence {
        Some(s) if s.as_secs_f64() > threshold_s => StallCheck::Stalled {
            silent_s: s.as_secs_f64(),
        },
        Some(_) => StallCheck::Running,
        None if waited.as_secs_f64() > threshold_s => StallCheck::NeverHeard {
            waited_s: waited.as_secs_f64(),
        },
        None => StallCheck::Running,
    }
}

/// A wall-clock task that logs a warning and leaves an alert in `alerts` (the daemon puts it
/// in its next heartbeat) while the sim clock is silent. It never panics or spins: it wakes
/// once per [`WATCHDOG_PERIOD`] of wall time.
pub fn spawn_watchdog(clock: Clock, key: String, threshold_s: f64, alerts: Arc<Mutex<Vec<Alert>>>) {
    tokio::spawn(async move {
        let started = std::time::Instant::now();
        let mut last_warned: Option<std::time::Instant> = None;
        let mut tick = tokio::time::interval(WATCHDOG_PERIOD);
        loop {
            tick.tick().await;
            let text = match check_stall(clock.sim_silence(), started.elapsed(), threshold_s) {
                StallCheck::Running => {
                    last_warned = None;
                    continue;
                }
                StallCheck::Stalled { silent_s } => format!(
                    "sim clock {key} silent for {silent_s:.1} s (wall): everything on it waits (is aircap-hil --clock sim running?)"
                ),
                StallCheck::NeverHeard { waited_s } => format!(
                    "no sim clock on {key} after {waited_s:.1} s (wall): start aircap-hil --clock sim, or set [clock] source = \"wall\""
                ),
            };
            if last_warned.is_none_or(|t| t.elapsed() >= REPEAT_WARNING) {
                tracing::warn!(code = "clock.sim_stalled", "{text}");
                last_warned = Some(std::time::Instant::now());
                alerts.lock().unwrap_or_else(|p| p.into_inner()).push(Alert {
                    severity: Severity::Warning,
                    code: "clock.sim_stalled".into(),
                    text,
                });
            }
        }
    });
}

/// The companion's clock from its config: the wall clock, or the sim clock fed from `session`
/// with its stall watchdog (alerts land in the returned slot). A sim clock is returned once
/// the first sim time was heard (the watchdog warns while waiting).
pub async fn clock_from_config(
    cfg: &super::ClockConfig,
    session: &zenoh::Session,
    keys: &FleetKeys,
) -> anyhow::Result<(Clock, Arc<Mutex<Vec<Alert>>>)> {
    let alerts = Arc::new(Mutex::new(Vec::new()));
    if cfg.source == super::ClockSource::Wall {
        return Ok((Clock::wall(), alerts));
    }
    let (clock, feed) = Clock::sim();
    let key = spawn_feed(session, keys, feed).await?;
    spawn_watchdog(clock.clone(), key.clone(), cfg.stall_alert_s, alerts.clone());
    tracing::info!(%key, "waiting for the sim clock");
    clock.started().await;
    tracing::info!(%key, now = %clock.now(), "on the sim clock");
    Ok((clock, alerts))
}
