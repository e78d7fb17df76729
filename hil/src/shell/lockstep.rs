//! Lockstep mode (`--clock sim`): the world never drops a capture; when the render workers
//! are behind, the world waits (sim time stops) and the simulation clock it publishes on
//! `aircap/<fleet>/hil/sim_clock` tells the companions (configured with
//! `[clock] source = "sim"`) to wait with it, like ROS `use_sim_time`.
//!
//! Pieces: [`Pacer`] (how far the world may step: at most `speed` × real time, never catching
//! up in a burst after a pause), [`Backlog`] (captures waiting for a render worker),
//! [`RateMeter`] (the real-time factor reached), and the clock publisher task.

use std::collections::VecDeque;
use std::sync::mpsc::{SyncSender, TrySendError};
use std::time::{Duration, Instant};

use aircap_hil::world::Capture;
use aircap_protocol::Timestamp;
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::messages::SimClock;
use aircap_transport::TypedPublisher;
use anyhow::Context;
use tokio::sync::watch;

/// Where the world's time comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockMode {
    /// Paced to the wall clock; captures are dropped when rendering cannot keep up.
    Wall,
    /// Lockstep: no capture is dropped, the world waits for rendering; sim time published.
    Sim,
}

/// The sim clock is republished at least this often in wall time (also while paused).
pub const CLOCK_PERIOD: Duration = Duration::from_millis(10);
/// After a pause, the world does not run further ahead of the paced target than this
/// (sim seconds): it resumes at `speed`, it does not catch up.
const MAX_CATCH_UP_S: f64 = 0.02;

/// Paces the world at most at `speed` × real time from a moving anchor.
pub struct Pacer {
    speed: f64,
    anchor: (Instant, f64),
}

impl Pacer {
    pub fn new(speed: f64, sim_s: f64) -> Self {
        Pacer {
            speed,
            anchor: (Instant::now(), sim_s),
        }
    }

    /// The sim time the world may step to now (`speed` 0: as fast as possible).
    pub fn target_s(&mut self, sim_s: f64) -> f64 {
        if self.speed <= 0.0 {
            return sim_s + 0.05;
        }
        let target = self.anchor.1 + self.anchor.0.elapsed().as_secs_f64() * self.speed;
        if target - sim_s > MAX_CATCH_UP_S {
            // Behind (paused, or a slow step): re-anchor instead of running to catch up.
            self.anchor = (Instant::now(), sim_s);
            return sim_s + MAX_CATCH_UP_S;
        }
        target
    }
}

/// Captures waiting for their render worker (one queue per worker, in capture order).
pub struct Backlog {
    pending: Vec<VecDeque<Capture>>,
}

impl Backlog {
    pub fn new(workers: usize) -> Self {
        Backlog {
            pending: (0..workers).map(|_| VecDeque::new()).collect(),
        }
    }

    /// No capture waiting: the world may step.
    pub fn is_empty(&self) -> bool {
        self.pending.iter().all(VecDeque::is_empty)
    }

    /// Hands waiting captures to their workers while they accept them.
    pub fn flush(&mut self, txs: &[SyncSender<Capture>]) {
        for (q, tx) in self.pending.iter_mut().zip(txs) {
            while let Some(c) = q.pop_front() {
                match tx.try_send(c) {
                    Ok(()) => {}
                    Err(TrySendError::Full(c)) => {
                        q.push_front(c);
                        break;
                    }
                    // The worker is gone (it failed): nothing will render these.
                    Err(TrySendError::Disconnected(_)) => q.clear(),
                }
            }
        }
    }

    /// Queues a capture for `worker` behind the ones already waiting.
    pub fn push(&mut self, worker: usize, c: Capture, txs: &[SyncSender<Capture>]) {
        self.pending[worker].push_back(c);
        self.flush(txs);
    }

    /// At exit: waits until every worker took its captures.
    pub fn drain_blocking(&mut self, txs: &[SyncSender<Capture>]) {
        for (q, tx) in self.pending.iter_mut().zip(txs) {
            for c in q.drain(..) {
                if tx.send(c).is_err() {
                    break;
                }
            }
        }
    }
}

/// Simulated seconds per wall second over the last ~second.
pub struct RateMeter {
    window: VecDeque<(Instant, f64)>,
}

impl RateMeter {
    pub fn new(sim_s: f64) -> Self {
        RateMeter {
            window: VecDeque::from([(Instant::now(), sim_s)]),
        }
    }

    pub fn sample(&mut self, sim_s: f64) -> f64 {
        let now = Instant::now();
        self.window.push_back((now, sim_s));
        while self.window.len() > 2 && now.duration_since(self.window[1].0) > Duration::from_secs(1) {
            self.window.pop_front();
        }
        let (t0, s0) = self.window[0];
        let dt = now.duration_since(t0).as_secs_f64();
        if dt > 0.0 { ((sim_s - s0) / dt).max(0.0) } else { 0.0 }
    }
}

/// Publishes the newest clock value whenever it changes (the loop sends at least every
/// [`CLOCK_PERIOD`]); the loop never waits on Zenoh.
pub async fn spawn_clock_publisher(
    session: &zenoh::Session,
    keys: &FleetKeys,
    first: Timestamp,
) -> anyhow::Result<watch::Sender<SimClock>> {
    let publisher = TypedPublisher::<SimClock>::new(session, keys.key(Node::Simulator, Topic::SimClock))
        .await
        .context("sim clock publisher")?;
    println!("  sim clock on {}", publisher.key());
    let (tx, mut rx) = watch::channel(SimClock {
        sim_time: first,
        real_time_factor: 0.0,
        paused: false,
    });
    tokio::spawn(async move {
        loop {
            let c = *rx.borrow_and_update();
            if let Err(e) = publisher.put(&c).await {
                tracing::warn!("sim clock not published: {e}");
            }
            if rx.changed().await.is_err() {
                return;
            }
        }
    });
    Ok(tx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pacer_never_lets_the_world_catch_up_in_a_burst() {
        let mut p = Pacer::new(1.0, 0.0);
        std::thread::sleep(Duration::from_millis(60));
        // 60 ms of wall time passed while the world stood still at 0: it may go 20 ms, not 60.
        let t = p.target_s(0.0);
        assert!((t - MAX_CATCH_UP_S).abs() < 1e-9, "{t}");
        // As fast as possible: always a little further.
        let mut fast = Pacer::new(0.0, 0.0);
        assert!(fast.target_s(3.0) > 3.0);
    }

    #[test]
    fn the_rate_meter_reports_sim_seconds_per_wall_second() {
        let mut m = RateMeter::new(0.0);
        std::thread::sleep(Duration::from_millis(100));
        let r = m.sample(0.05);
        assert!(r > 0.2 && r < 0.55, "{r}");
        std::thread::sleep(Duration::from_millis(20));
        assert!(m.sample(0.05) < r, "a paused world's rate falls");
    }
}
