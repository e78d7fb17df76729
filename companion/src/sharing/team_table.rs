//! Who is on the team right now: a teammate heard within the silence timeout is a member; one
//! silent for longer is dropped and rejoins when heard again. Pure: the caller passes the
//! local receive time (never the sender's stamps, which may come from a skewed clock).

use std::collections::BTreeMap;

use aircap_protocol::{CameraCalibration, MavId, PersonEstimate, PlannedTrajectory, Timestamp, VehicleState};

/// Membership changes, in the order they happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TeamEvent {
    /// Heard for the first time.
    Joined(MavId),
    /// Heard again after being dropped.
    Rejoined(MavId),
    /// Silent for longer than the timeout.
    Left(MavId),
}

/// The latest of each shared message from one teammate.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TeammateView {
    pub last_heard: Option<Timestamp>,
    pub active: bool,
    pub state: Option<VehicleState>,
    pub estimate: Option<PersonEstimate>,
    pub plan: Option<PlannedTrajectory>,
    pub calibration: Option<CameraCalibration>,
    /// Messages received from it (all kinds).
    pub messages: u64,
}

#[derive(Debug, Clone)]
pub struct TeamTable {
    me: MavId,
    silence_timeout_s: f64,
    mates: BTreeMap<MavId, TeammateView>,
}

impl TeamTable {
    pub fn new(me: MavId, silence_timeout_s: f64) -> Self {
        TeamTable {
            me,
            silence_timeout_s: if silence_timeout_s.is_finite() && silence_timeout_s > 0.0 {
                silence_timeout_s
            } else {
                3.0
            },
            mates: BTreeMap::new(),
        }
    }

    pub fn me(&self) -> MavId {
        self.me
    }

    /// Record that `from` was heard at local time `now`; returns a join/rejoin event. Our own
    /// id is ignored.
    pub fn heard(&mut self, from: MavId, now: Timestamp) -> Option<TeamEvent> {
        if from == self.me {
            return None;
        }
        let view = self.mates.entry(from).or_default();
        let event = match (view.last_heard, view.active) {
            (None, _) => Some(TeamEvent::Joined(from)),
            (Some(_), false) => Some(TeamEvent::Rejoined(from)),
            (Some(_), true) => None,
        };
        view.last_heard = Some(view.last_heard.map_or(now, |t| t.max(now)));
        view.active = true;
        view.messages += 1;
        event
    }

    /// Drop teammates silent for longer than the timeout at local time `now`.
    pub fn expire(&mut self, now: Timestamp) -> Vec<TeamEvent> {
        let mut events = Vec::new();
        for (id, view) in &mut self.mates {
            if view.active
                && view
                    .last_heard
                    .is_some_and(|t| now.seconds_since(t) > self.silence_timeout_s)
            {
                view.active = false;
                events.push(TeamEvent::Left(*id));
            }
        }
        events
    }

    /// Current members (excluding us), ascending.
    pub fn members(&self) -> Vec<MavId> {
        self.mates.iter().filter(|(_, v)| v.active).map(|(id, _)| *id).collect()
    }

    pub fn is_member(&self, mav: MavId) -> bool {
        self.mates.get(&mav).is_some_and(|v| v.active)
    }

    pub fn view(&self, mav: MavId) -> Option<&TeammateView> {
        self.mates.get(&mav)
    }

    pub(crate) fn view_mut(&mut self, mav: MavId) -> Option<&mut TeammateView> {
        self.mates.get_mut(&mav)
    }

    /// Active teammates' latest plans (for the formation planner).
    pub fn active_plans(&self) -> Vec<&PlannedTrajectory> {
        self.mates
            .values()
            .filter(|v| v.active)
            .filter_map(|v| v.plan.as_ref())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: f64) -> Timestamp {
        Timestamp::from_secs_f64(s)
    }

    #[test]
    fn join_leave_rejoin() {
        let mut table = TeamTable::new(MavId(0), 2.0);
        assert_eq!(table.heard(MavId(0), t(0.0)), None, "own id is not a teammate");
        assert_eq!(table.heard(MavId(1), t(0.0)), Some(TeamEvent::Joined(MavId(1))));
        assert_eq!(table.heard(MavId(2), t(0.5)), Some(TeamEvent::Joined(MavId(2))));
        assert_eq!(table.heard(MavId(1), t(1.0)), None);
        assert_eq!(table.members(), vec![MavId(1), MavId(2)]);
        assert!(table.expire(t(2.4)).is_empty());
        assert_eq!(table.expire(t(2.6)), vec![TeamEvent::Left(MavId(2))]);
        assert_eq!(table.members(), vec![MavId(1)]);
        assert_eq!(table.expire(t(3.1)), vec![TeamEvent::Left(MavId(1))]);
        assert!(table.expire(t(10.0)).is_empty(), "a dropped teammate leaves once");
        assert_eq!(table.heard(MavId(2), t(11.0)), Some(TeamEvent::Rejoined(MavId(2))));
        assert!(table.is_member(MavId(2)) && !table.is_member(MavId(1)));
        assert_eq!(table.view(MavId(2)).unwrap().messages, 2);
    }

    #[test]
    fn a_late_timestamp_never_moves_last_heard_back() {
        let mut table = TeamTable::new(MavId(0), 1.0);
        table.heard(MavId(3), t(5.0));
        table.heard(MavId(3), t(4.0));
        assert_eq!(table.view(MavId(3)).unwrap().last_heard, Some(t(5.0)));
        assert!(table.expire(t(5.9)).is_empty());
    }
}
