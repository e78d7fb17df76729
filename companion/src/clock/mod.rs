//! The companion's clock: the wall clock (real deployments, the default) or the hil's
//! simulation clock (`[clock] source = "sim"`, like ROS `use_sim_time`).
//!
//! Every timestamp, timeout and rate that concerns the physical world goes through one
//! [`Clock`]: image and self-pose stamps, the control tick, mission and failsafe timers, the
//! autopilot link's silence/heartbeat/ACK waits, teammate and person ages, health windows.
//! With the sim clock, a slow machine runs the whole loop slower than real time (the hil
//! waits for its renderers) and nothing is dropped or timed out for lack of CPU.
//!
//! Not on this clock: the command gate's freshness/replay window and MAVLink signing
//! timestamps (they are about real time: an attacker's replay is measured in wall seconds),
//! CPU-time measurements (loop overruns, detector latency) and disk flush intervals.
//!
//! A sim clock's `now()` is the newest sim time heard (monotone); sleeps and intervals wait
//! until sim time passes their deadline (a `tokio::sync::watch` channel: no polling). The pure
//! cores never see a clock: the shells pass `clock.now()` in.

mod config;
mod interval;
pub mod sim_source;

pub use config::{ClockConfig, ClockSource};
pub use interval::ClockInterval;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use aircap_protocol::Timestamp;
use tokio::sync::watch;

/// A point on a [`Clock`], for measuring elapsed time (replaces `std::time::Instant` in the
/// shells): on the wall clock monotonic nanoseconds since process start, on the sim clock
/// sim time. Only compare marks from the same clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Mark(i64);

impl Mark {
    /// The mark in seconds on its clock's own timeline (monotonic; only differences mean
    /// something on the wall clock).
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }
}

/// Shared between the clock handles and the feed that advances the sim time.
struct SimShared {
    time: watch::Sender<Timestamp>,
    /// Wall time of the newest sim clock message (stall detection).
    last_heard: Mutex<Option<Instant>>,
}

/// The clock handle: cheap to clone, one per process, chosen by config.
#[derive(Clone)]
pub struct Clock {
    sim: Option<Arc<SimShared>>,
}

impl std::fmt::Debug for Clock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.sim {
            None => write!(f, "Clock::Wall"),
            Some(s) => write!(f, "Clock::Sim({})", *s.time.borrow()),
        }
    }
}

/// Advances a sim clock (held by the task that receives the hil's `SimClock` messages).
#[derive(Clone)]
pub struct SimClockFeed {
    sh: Arc<SimShared>,
}

impl SimClockFeed {
    /// A sim time was heard. Older or equal times are ignored: the clock never goes back.
    pub fn advance(&self, sim_time: Timestamp) {
        *self.sh.last_heard.lock().unwrap_or_else(|p| p.into_inner()) = Some(Instant::now());
        self.sh.time.send_if_modified(|t| {
            if sim_time > *t {
                *t = sim_time;
                true
            } else {
                false
            }
        });
    }
}

fn wall_unix_now() -> Timestamp {
    let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
    Timestamp::from_nanos(d.as_nanos() as i64)
}

/// Monotonic wall nanoseconds since the first call (the wall clock's [`Mark`]s).
fn wall_mono_ns() -> i64 {
    static BASE: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    BASE.get_or_init(Instant::now).elapsed().as_nanos() as i64
}

impl Clock {
    /// The wall clock (UNIX time from the system clock; marks from the monotonic clock).
    pub fn wall() -> Self {
        Clock { sim: None }
    }

    /// A sim clock at `Timestamp::ZERO` until its feed hears the first sim time.
    pub fn sim() -> (Self, SimClockFeed) {
        let (time, _) = watch::channel(Timestamp::ZERO);
        let sh = Arc::new(SimShared {
            time,
            last_heard: Mutex::new(None),
        });
        (Clock { sim: Some(sh.clone()) }, SimClockFeed { sh })
    }

    pub fn is_sim(&self) -> bool {
        self.sim.is_some()
    }

    /// Now, as UNIX time (sim: the newest sim time heard).
    pub fn now(&self) -> Timestamp {
        match &self.sim {
            None => wall_unix_now(),
            Some(s) => *s.time.borrow(),
        }
    }

    /// A mark to measure elapsed time from.
    pub fn mark(&self) -> Mark {
        match &self.sim {
            None => Mark(wall_mono_ns()),
            Some(s) => Mark(s.time.borrow().as_nanos()),
        }
    }

    /// Time since `m` on this clock (zero if `m` is in the future).
    pub fn since(&self, m: Mark) -> Duration {
        Duration::from_nanos((self.mark().0 - m.0).max(0) as u64)
    }

    /// Wall time since the sim clock was last heard (`None`: wall clock, or never heard).
    pub fn sim_silence(&self) -> Option<Duration> {
        let s = self.sim.as_ref()?;
        let heard = *s.last_heard.lock().unwrap_or_else(|p| p.into_inner());
        heard.map(|t| t.elapsed())
    }

    /// Waits until the sim clock has been heard at least once (wall: returns at once).
    pub async fn started(&self) {
        if let Some(s) = &self.sim {
            let mut rx = s.time.subscribe();
            let _ = rx.wait_for(|t| *t > Timestamp::ZERO).await;
        }
    }

    /// Waits until this clock reads `deadline` or later.
    pub async fn sleep_until(&self, deadline: Timestamp) {
        match &self.sim {
            None => {
                let left = deadline.seconds_since(wall_unix_now());
                if left > 0.0 {
                    tokio::time::sleep(Duration::from_secs_f64(left)).await;
                }
            }
            Some(s) => {
                let mut rx = s.time.subscribe();
                // The feed lives as long as the clock's shared state, so `wait_for` only
                // returns once the deadline is reached.
                let _ = rx.wait_for(|t| *t >= deadline).await;
            }
        }
    }

    /// Sleeps `d` on this clock.
    pub async fn sleep(&self, d: Duration) {
        match &self.sim {
            None => tokio::time::sleep(d).await,
            Some(_) => self.sleep_until(self.now().plus_nanos(d.as_nanos() as i64)).await,
        }
    }

    /// `fut`, or `Err(Elapsed)` once `d` has passed on this clock.
    pub async fn timeout<F: std::future::Future>(&self, d: Duration, fut: F) -> Result<F::Output, Elapsed> {
        match &self.sim {
            None => tokio::time::timeout(d, fut).await.map_err(|_| Elapsed),
            Some(_) => {
                tokio::select! {
                    v = fut => Ok(v),
                    _ = self.sleep(d) => Err(Elapsed),
                }
            }
        }
    }

    /// Ticks every `period` on this clock; the first tick is immediate. On the wall clock a
    /// tokio `Interval`; on the sim clock a late tick is not made up for (tokio's `Delay`).
    pub fn interval(&self, period: Duration) -> ClockInterval {
        ClockInterval::new(self.clone(), period)
    }
}

/// A [`Clock::timeout`] ran out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("timed out")]
pub struct Elapsed;

#[cfg(test)]
mod tests;
