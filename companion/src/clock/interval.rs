//! A periodic tick on a [`Clock`] (tokio's `Interval` on the wall clock).

use std::time::Duration;

use aircap_protocol::Timestamp;

use super::Clock;

pub struct ClockInterval {
    clock: Clock,
    period: Duration,
    wall: Option<tokio::time::Interval>,
    /// Sim clock: the next tick's time (`None`: the first tick, immediate).
    next: Option<Timestamp>,
}

impl ClockInterval {
    pub(super) fn new(clock: Clock, period: Duration) -> Self {
        let wall = (!clock.is_sim()).then(|| tokio::time::interval(period));
        ClockInterval {
            clock,
            period,
            wall,
            next: None,
        }
    }

    /// Sets what a wall-clock interval does with missed ticks (tokio's default: `Burst`); a
    /// sim-clock interval always delays (a late tick is not made up for).
    pub fn set_missed_tick_behavior(&mut self, b: tokio::time::MissedTickBehavior) {
        if let Some(w) = &mut self.wall {
            w.set_missed_tick_behavior(b);
        }
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    /// Waits for the next tick. Cancel-safe: a tick not taken stays due.
    pub async fn tick(&mut self) {
        if let Some(w) = &mut self.wall {
            w.tick().await;
            return;
        }
        if let Some(due) = self.next {
            self.clock.sleep_until(due).await;
        }
        let now = self.clock.now();
        let step = self.period.as_nanos() as i64;
        // The next tick a period after the one due; when later than a period, a period
        // after now (no burst of make-up ticks).
        let base = match self.next {
            Some(due) if now.as_nanos() - due.as_nanos() < step => due,
            _ => now,
        };
        self.next = Some(base.plus_nanos(step.max(1)));
    }
}
