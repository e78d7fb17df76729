//! Which of this MAV's own states may be shared with the teammates (pure, review s8 P1
//! sender side). A companion whose autopilot link is down, or whose latest state is old,
//! has no news of its vehicle: re-publishing the frozen last state would tell every
//! teammate that a cooperating MAV hovers there while the real one flies on (AP Guided for
//! `GUID_TIMEOUT`, PX4 Offboard until `COM_OF_LOSS_T`, then their loss actions). It then
//! publishes nothing, so the teammates' safety layers see it go silent and hold.

use aircap_protocol::{Timestamp, VehicleState};

/// The oldest own state published, s: the autopilot streams position at ≥ 10 Hz, so 0.3 s
/// is three lost samples plus the link's latency.
pub const MAX_OWN_STATE_AGE_S: f64 = 0.3;

/// The state to publish now: the latest one when the autopilot link is up and the state is
/// at most [`MAX_OWN_STATE_AGE_S`] old at `now` (on the clock the states are stamped on, this
/// companion's); otherwise `None` (publish nothing).
pub fn state_to_share(latest: Option<&VehicleState>, link_up: bool, now: Timestamp) -> Option<&VehicleState> {
    let s = latest?;
    let age_s = now.seconds_since(s.stamp);
    // A stamp ahead of `now` is a clock mapping issue, not an old state: the receiver bounds
    // its latency and ignores a re-sent stamp.
    (link_up && age_s.is_finite() && age_s <= MAX_OWN_STATE_AGE_S).then_some(s)
}

#[cfg(test)]
mod tests {
    use aircap_protocol::MavId;
    use aircap_protocol::fixtures::vehicle_state;
    use aircap_protocol::frames::Quat;

    use super::*;
    use crate::safety::{Limits, Teammate};

    /// The sender's autopilot link dies at 1 s while its companion lives on and keeps
    /// ticking its 10 Hz share: nothing is published after the loss (and nothing once the
    /// last state is older than 0.3 s even with the link "up"), so the receiver's view goes
    /// silent after `teammate_stale_s` like for a dead companion.
    #[test]
    fn a_companion_without_news_of_its_vehicle_publishes_nothing() {
        let l = Limits::for_unit_tests();
        let t0 = Timestamp::from_secs_f64(100.0);
        let mut latest = None;
        let mut receiver: Option<Teammate> = None;
        let mut published_after_loss = 0;
        let mut silent_at = None;
        for k in 0..40 {
            let now = t0.plus_secs(0.1 * k as f64);
            let link_up = k < 10;
            if link_up {
                latest = Some(vehicle_state(
                    MavId(2),
                    now.plus_secs(-0.05),
                    [0.0, 0.0, 8.0],
                    Quat::IDENTITY,
                ));
            }
            if let Some(s) = state_to_share(latest.as_ref(), link_up, now) {
                if !link_up {
                    published_after_loss += 1;
                }
                receiver = Some(Teammate::from_shared(s, None).heard_at(
                    now,
                    now.as_secs_f64(),
                    receiver.as_ref(),
                    l.teammate_stale_s,
                ));
            }
            let v = receiver.unwrap().view(now.as_secs_f64() + 0.05, &l).unwrap();
            if v.silent && silent_at.is_none() {
                silent_at = Some(0.1 * k as f64);
            }
        }
        assert_eq!(published_after_loss, 0, "frozen states published after the link loss");
        assert!(
            silent_at.is_some_and(|t| t <= 0.9 + l.teammate_stale_s + 0.11),
            "silent at {silent_at:?} s"
        );
        // Link up but the latest state 0.4 s old (position stream stalled): not published.
        let s = vehicle_state(MavId(2), t0, [0.0, 0.0, 8.0], Quat::IDENTITY);
        assert!(state_to_share(Some(&s), true, t0.plus_secs(0.25)).is_some());
        assert!(state_to_share(Some(&s), true, t0.plus_secs(0.4)).is_none());
        assert!(state_to_share(Some(&s), false, t0.plus_secs(0.05)).is_none());
        assert!(state_to_share(None, true, t0).is_none());
    }
}
