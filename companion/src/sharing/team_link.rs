//! The Zenoh shell of sharing: publishes this MAV's detections, state, estimate, plan and
//! calibration on its [`FleetKeys`] keys, subscribes to every node's, ignores our own and
//! non-MAV nodes, and keeps the [`TeamTable`].

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{
    CameraCalibration, MavId, PersonDetections, PersonEstimate, PlannedTrajectory, Timestamp, VehicleState,
};
use aircap_transport::{Received, TransportError, TypedPublisher, TypedSubscriber};

use super::team_table::{TeamEvent, TeamTable};

/// A teammate's message.
#[derive(Debug, Clone, PartialEq)]
pub enum TeamMessage {
    Detections(PersonDetections),
    State(VehicleState),
    Estimate(PersonEstimate),
    Plan(PlannedTrajectory),
    Calibration(CameraCalibration),
}

/// What [`TeamLink::recv`] yields.
// Updates are moved once from the queue to the caller; boxing would only add an allocation.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum TeamUpdate {
    Message { from: MavId, msg: TeamMessage },
    Membership(TeamEvent),
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Our own messages echoed back (ignored).
    pub own_echoes: u64,
    /// Messages on keys of non-MAV nodes, or whose key and content name different MAVs.
    pub foreign: u64,
}

/// Local receipt time for membership, on a monotonic clock (review s8 m-a: a wall-clock step
/// would drop or keep every teammate at once).
fn receipt_clock() -> Timestamp {
    static ORIGIN: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    Timestamp::from_nanos(ORIGIN.get_or_init(Instant::now).elapsed().as_nanos() as i64)
}

/// Which of this MAV's own topics the link publishes. The daemon already publishes the
/// vehicle state and the camera calibration; a link used beside it turns those off so they
/// are not sent twice.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TeamLinkOptions {
    pub publish_state: bool,
    pub publish_calibration: bool,
}

impl Default for TeamLinkOptions {
    fn default() -> Self {
        TeamLinkOptions {
            publish_state: true,
            publish_calibration: true,
        }
    }
}

/// One MAV's link to its team.
pub struct TeamLink {
    keys: FleetKeys,
    me: MavId,
    pub_detections: TypedPublisher<PersonDetections>,
    pub_state: Option<TypedPublisher<VehicleState>>,
    pub_estimate: TypedPublisher<PersonEstimate>,
    pub_plan: TypedPublisher<PlannedTrajectory>,
    pub_calibration: Option<TypedPublisher<CameraCalibration>>,
    sub_detections: TypedSubscriber<PersonDetections>,
    sub_state: TypedSubscriber<VehicleState>,
    sub_estimate: TypedSubscriber<PersonEstimate>,
    sub_plan: TypedSubscriber<PlannedTrajectory>,
    sub_calibration: TypedSubscriber<CameraCalibration>,
    table: TeamTable,
    pending: VecDeque<TeamUpdate>,
    counters: LinkCounters,
    expiry_tick: tokio::time::Interval,
}

impl TeamLink {
    /// A link publishing all of this MAV's topics.
    pub async fn open(
        session: &zenoh::Session,
        keys: FleetKeys,
        me: MavId,
        silence_timeout_s: f64,
    ) -> Result<Self, TransportError> {
        Self::open_with(session, keys, me, silence_timeout_s, TeamLinkOptions::default()).await
    }

    /// A link publishing the topics `options` selects (it always subscribes to all).
    pub async fn open_with(
        session: &zenoh::Session,
        keys: FleetKeys,
        me: MavId,
        silence_timeout_s: f64,
        options: TeamLinkOptions,
    ) -> Result<Self, TransportError> {
        let k = |t: Topic| keys.mav(me, t);
        let e = |t: Topic| keys.every_node(t);
        let mut expiry_tick = tokio::time::interval(Duration::from_millis(100));
        expiry_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        Ok(TeamLink {
            pub_detections: TypedPublisher::new(session, k(Topic::Detections)).await?,
            pub_state: match options.publish_state {
                true => Some(TypedPublisher::new(session, k(Topic::State)).await?),
                false => None,
            },
            pub_estimate: TypedPublisher::new(session, k(Topic::Estimate)).await?,
            pub_plan: TypedPublisher::new(session, k(Topic::Plan)).await?,
            pub_calibration: match options.publish_calibration {
                true => Some(TypedPublisher::new(session, k(Topic::Calibration)).await?),
                false => None,
            },
            sub_detections: TypedSubscriber::new(session, e(Topic::Detections)).await?,
            sub_state: TypedSubscriber::new(session, e(Topic::State)).await?,
            sub_estimate: TypedSubscriber::new(session, e(Topic::Estimate)).await?,
            sub_plan: TypedSubscriber::new(session, e(Topic::Plan)).await?,
            sub_calibration: TypedSubscriber::new(session, e(Topic::Calibration)).await?,
            table: TeamTable::new(me, silence_timeout_s),
            pending: VecDeque::new(),
            counters: LinkCounters::default(),
            expiry_tick,
            keys,
            me,
        })
    }

    pub fn me(&self) -> MavId {
        self.me
    }

    pub fn team(&self) -> &TeamTable {
        &self.table
    }

    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    /// Undecodable payloads seen by all subscriptions (logged by the transport).
    pub fn decode_errors(&self) -> u64 {
        self.sub_detections.decode_errors()
            + self.sub_state.decode_errors()
            + self.sub_estimate.decode_errors()
            + self.sub_plan.decode_errors()
            + self.sub_calibration.decode_errors()
    }

    pub async fn publish_detections(&self, m: &PersonDetections) -> Result<(), TransportError> {
        self.pub_detections.put(m).await
    }
    /// Does nothing when the link was opened without state publishing.
    pub async fn publish_state(&self, m: &VehicleState) -> Result<(), TransportError> {
        match &self.pub_state {
            Some(p) => p.put(m).await,
            None => Ok(()),
        }
    }
    pub async fn publish_estimate(&self, m: &PersonEstimate) -> Result<(), TransportError> {
        self.pub_estimate.put(m).await
    }
    pub async fn publish_plan(&self, m: &PlannedTrajectory) -> Result<(), TransportError> {
        self.pub_plan.put(m).await
    }
    /// Does nothing when the link was opened without calibration publishing.
    pub async fn publish_calibration(&self, m: &CameraCalibration) -> Result<(), TransportError> {
        match &self.pub_calibration {
            Some(p) => p.put(m).await,
            None => Ok(()),
        }
    }

    /// The next teammate message or membership change; `None` when the session closed.
    /// Cancel-safe: usable inside `tokio::select!`.
    pub async fn recv(&mut self) -> Option<TeamUpdate> {
        loop {
            if let Some(u) = self.pending.pop_front() {
                return Some(u);
            }
            let (key, content_mav, msg) = tokio::select! {
                r = self.sub_detections.recv() => { let Received { key, msg } = r?; (key, msg.mav, TeamMessage::Detections(msg)) }
                r = self.sub_state.recv() => { let Received { key, msg } = r?; (key, msg.mav, TeamMessage::State(msg)) }
                r = self.sub_estimate.recv() => { let Received { key, msg } = r?; (key, msg.producer, TeamMessage::Estimate(msg)) }
                r = self.sub_plan.recv() => { let Received { key, msg } = r?; (key, msg.mav, TeamMessage::Plan(msg)) }
                r = self.sub_calibration.recv() => { let Received { key, msg } = r?; (key, msg.mav, TeamMessage::Calibration(msg)) }
                _ = self.expiry_tick.tick() => {
                    let events = self.table.expire(receipt_clock());
                    self.pending.extend(events.into_iter().map(TeamUpdate::Membership));
                    continue;
                }
            };
            self.accept(&key, content_mav, msg, receipt_clock());
        }
    }

    fn accept(&mut self, key: &str, content_mav: MavId, msg: TeamMessage, now: Timestamp) {
        let from = match self.keys.parse(key) {
            Some((Node::Mav(id), _)) if id == content_mav => id,
            _ => {
                self.counters.foreign += 1;
                tracing::warn!(key, %content_mav, "ignoring a message whose key is not its sender's");
                return;
            }
        };
        if from == self.me {
            self.counters.own_echoes += 1;
            return;
        }
        if let Some(event) = self.table.heard(from, now) {
            self.pending.push_back(TeamUpdate::Membership(event));
        }
        if let Some(view) = self.table.view_mut(from) {
            match &msg {
                TeamMessage::State(s) => view.state = Some(s.clone()),
                TeamMessage::Estimate(e) => view.estimate = Some(e.clone()),
                TeamMessage::Plan(p) => view.plan = Some(p.clone()),
                TeamMessage::Calibration(c) => view.calibration = Some(c.clone()),
                TeamMessage::Detections(_) => {}
            }
        }
        self.pending.push_back(TeamUpdate::Message { from, msg });
    }
}
