//! The async shell around the link core: connection and reconnection, our HEARTBEAT, stream
//! requests, the setpoint streamer, commands with ACK/timeout/retries.
//!
//! Tasks: a supervisor (connect → read until silent or broken → reconnect), a 1 Hz
//! heartbeat sender and a fixed-rate setpoint streamer. Malformed frames are counted and
//! skipped, never fatal.

use std::collections::{BTreeSet, HashMap};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use aircap_protocol::geodesy::FleetOrigin;
use aircap_protocol::{AutopilotFamily, FlightMode, LinkHealth, MavId, Timestamp, VehicleState};
use mavlink::error::MessageReadError;
use mavlink::{AsyncMavConnection, MavHeader, MavlinkVersion};
use tokio::sync::{broadcast, watch};
use tokio::task::JoinHandle;

use super::clock::ClockSync;
use super::command::{AckOutcome, Command, CommandError, command_long, interpret_ack};
use super::endpoint::parse_endpoint;
use super::family::{PX4_PRESTREAM_S, needs_setpoints_before_guided};
use super::mav::{self, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType};
use super::setpoint::local_ned_target;
use super::state::{EstimatorHealth, StateBuilder};
use crate::clock::{Clock, Mark};
use crate::config::AutopilotConfig;
use crate::safety::Setpoint;

type Conn = mavlink::AsyncConnection<MavMessage>;

/// Wall clock → protocol time (shell only). The link itself and the daemon read their
/// [`Clock`] instead (wall or sim); this stays for the wall-only uses (security stamps, tools).
pub fn wall_now() -> Timestamp {
    let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
    Timestamp::from_nanos(d.as_nanos() as i64)
}

/// Message ids we ask the autopilot to stream.
pub mod msg_id {
    pub const SYS_STATUS: u32 = 1;
    pub const GPS_RAW_INT: u32 = 24;
    pub const ATTITUDE: u32 = 30;
    pub const LOCAL_POSITION_NED: u32 = 32;
    pub const GLOBAL_POSITION_INT: u32 = 33;
    pub const GPS_GLOBAL_ORIGIN: u32 = 49;
    pub const BATTERY_STATUS: u32 = 147;
    /// ArduPilot's estimator flags.
    pub const EKF_STATUS_REPORT: u32 = 193;
    /// PX4's estimator flags.
    pub const ESTIMATOR_STATUS: u32 = 230;
    /// The landed state (both families).
    pub const EXTENDED_SYS_STATE: u32 = 245;
}

/// Setpoint send times, for rate and jitter figures.
#[derive(Debug, Clone, Default)]
pub struct SetpointStats {
    pub sent: u64,
    pub intervals_s: Vec<f64>,
    last: Option<Instant>,
}

impl SetpointStats {
    const KEEP: usize = 10_000;
    fn record(&mut self, t: Instant) {
        self.sent += 1;
        if let Some(l) = self.last
            && self.intervals_s.len() < Self::KEEP
        {
            self.intervals_s.push((t - l).as_secs_f64());
        }
        self.last = Some(t);
    }
}

struct Shared {
    cfg: AutopilotConfig,
    mav_id: MavId,
    origin: FleetOrigin,
    /// The companion's clock (wall or sim): every silence, ACK wait and rate of the link.
    time: Clock,
    boot: Mark,
    conn: Mutex<Option<Arc<Conn>>>,
    /// (system, component) of the autopilot, from its HEARTBEAT; only ever the configured
    /// `(system_id, autopilot_component_id)`.
    target: Mutex<Option<(u8, u8)>>,
    /// Autopilots heard with other ids (refused; reported loudly).
    foreign: Mutex<BTreeSet<(u8, u8)>>,
    clock: Mutex<ClockSync>,
    /// TIMESYNC requests in flight: our ts1 → when sent.
    timesync_sent: Mutex<Option<(i64, Timestamp)>>,
    /// MAV_STATE our HEARTBEAT announces (the daemon sets it from the mission).
    system_status: Mutex<MavState>,
    /// One command per MAVLink command id in flight: COMMAND_ACK carries only the command id
    /// in this dialect build (its target/request fields are undecoded extensions), so two
    /// concurrent ARM_DISARMs (arm and disarm) could otherwise take each other's ACK.
    inflight: Mutex<HashMap<u32, Arc<tokio::sync::Mutex<()>>>>,
    /// The intent epoch, bumped by every request the mission dispatches (arm, disarm, guided,
    /// takeoff, land, RTL): a request started under an older epoch stops before its next
    /// (re)send or confirmation.
    arm_epoch: watch::Sender<u64>,
    builder: Mutex<StateBuilder>,
    last_heartbeat: Mutex<Option<Mark>>,
    errors: AtomicU64,
    state_tx: watch::Sender<Option<VehicleState>>,
    states: broadcast::Sender<VehicleState>,
    acks: broadcast::Sender<mav::COMMAND_ACK_DATA>,
    link_up: watch::Sender<bool>,
    setpoint: Mutex<Option<(Setpoint, Mark)>>,
    streaming_since: Mutex<Option<Mark>>,
    stats: Mutex<SetpointStats>,
    /// Why the link could not be set up (MAVLink signing: clock behind the persisted
    /// timestamp, timestamp file unwritable, key unreadable); retried with back-off.
    setup_error: Mutex<Option<String>>,
}

/// Handle to a running link (cheap to clone).
#[derive(Clone)]
pub struct AutopilotLink {
    sh: Arc<Shared>,
}

/// A setpoint older than this is not streamed: the autopilot then holds by itself.
const SETPOINT_FRESH_S: f64 = 0.5;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A panicked holder cannot leave these plain values half-updated in a harmful way.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl AutopilotLink {
    /// Start the link tasks. The endpoint is validated here; connecting happens in the
    /// background and is retried for ever.
    pub fn start(
        cfg: AutopilotConfig,
        mav_id: MavId,
        origin: FleetOrigin,
    ) -> Result<(AutopilotLink, Vec<JoinHandle<()>>), String> {
        Self::start_with_clock(cfg, mav_id, origin, Clock::wall())
    }

    /// [`AutopilotLink::start`] on `time` (the sim clock under `[clock] source = "sim"`).
    pub fn start_with_clock(
        cfg: AutopilotConfig,
        mav_id: MavId,
        origin: FleetOrigin,
        time: Clock,
    ) -> Result<(AutopilotLink, Vec<JoinHandle<()>>), String> {
        parse_endpoint(&cfg.endpoint)?;
        let sh = Arc::new(Shared {
            cfg,
            mav_id,
            origin,
            boot: time.mark(),
            time,
            conn: Mutex::new(None),
            target: Mutex::new(None),
            foreign: Mutex::new(BTreeSet::new()),
            clock: Mutex::new(ClockSync::new()),
            timesync_sent: Mutex::new(None),
            system_status: Mutex::new(MavState::MAV_STATE_STANDBY),
            inflight: Mutex::new(HashMap::new()),
            arm_epoch: watch::channel(0).0,
            builder: Mutex::new(StateBuilder::new()),
            last_heartbeat: Mutex::new(None),
            errors: AtomicU64::new(0),
            state_tx: watch::channel(None).0,
            states: broadcast::channel(1024).0,
            acks: broadcast::channel(64).0,
            link_up: watch::channel(false).0,
            setpoint: Mutex::new(None),
            streaming_since: Mutex::new(None),
            stats: Mutex::new(SetpointStats::default()),
            setup_error: Mutex::new(None),
        });
        let link = AutopilotLink { sh };
        let tasks = vec![
            tokio::spawn(link.clone().supervise()),
            tokio::spawn(link.clone().heartbeat_loop()),
            tokio::spawn(link.clone().setpoint_loop()),
        ];
        Ok((link, tasks))
    }

    pub fn state(&self) -> watch::Receiver<Option<VehicleState>> {
        self.sh.state_tx.subscribe()
    }

    /// Every state, at the autopilot's rate (for recording).
    pub fn states(&self) -> broadcast::Receiver<VehicleState> {
        self.sh.states.subscribe()
    }

    pub fn link_up(&self) -> watch::Receiver<bool> {
        self.sh.link_up.subscribe()
    }

    pub fn is_up(&self) -> bool {
        *self.sh.link_up.borrow()
    }

    pub fn family(&self) -> Option<AutopilotFamily> {
        lock(&self.sh.builder).family()
    }

    /// The estimator's verdict on the position; `None` when the autopilot does not report it.
    pub fn estimator(&self) -> Option<EstimatorHealth> {
        lock(&self.sh.builder).estimator_at(self.sh.time.now())
    }

    /// The autopilot's landed state (EXTENDED_SYS_STATE); `None` when unknown or stale.
    pub fn landed_state(&self) -> Option<crate::mission::LandedState> {
        lock(&self.sh.builder).landed_at(self.sh.time.now())
    }

    /// Autopilots heard with a system/component id other than the configured one.
    pub fn foreign_autopilots(&self) -> Vec<(u8, u8)> {
        lock(&self.sh.foreign).iter().copied().collect()
    }

    /// The MAV_STATE our HEARTBEAT announces from now on.
    pub fn set_system_status(&self, s: MavState) {
        *lock(&self.sh.system_status) = s;
    }

    /// `local − autopilot` clock offset, ns (for logs).
    pub fn clock_offset_ns(&self) -> Option<i64> {
        lock(&self.sh.clock).offset_ns()
    }

    pub fn mavlink_errors(&self) -> u64 {
        self.sh.errors.load(Ordering::Relaxed)
    }

    pub fn setpoint_stats(&self) -> SetpointStats {
        lock(&self.sh.stats).clone()
    }

    /// Seconds since the autopilot's last HEARTBEAT; `None` when none was ever heard.
    pub fn heartbeat_age_s(&self) -> Option<f64> {
        lock(&self.sh.last_heartbeat).map(|t| self.sh.time.since(t).as_secs_f64())
    }

    /// The clock this link runs on.
    pub fn clock(&self) -> &Clock {
        &self.sh.time
    }

    pub fn health(&self) -> LinkHealth {
        let silence = lock(&self.sh.last_heartbeat)
            .map(|t| self.sh.time.since(t).as_secs_f64())
            .unwrap_or(f64::INFINITY);
        LinkHealth {
            autopilot_link_ok: self.is_up(),
            autopilot_silence_s: if silence.is_finite() { silence } else { 1e9 },
            mavlink_errors: self.mavlink_errors(),
        }
    }

    /// Set the setpoint to stream (`None` stops streaming).
    pub fn set_setpoint(&self, sp: Option<Setpoint>) {
        let mut g = lock(&self.sh.setpoint);
        match sp {
            Some(s) => *g = Some((s, self.sh.time.mark())),
            None => *g = None,
        }
    }

    fn time_boot_ms(&self) -> u32 {
        self.sh.time.since(self.sh.boot).as_millis() as u32
    }

    fn our_header(&self) -> MavHeader {
        MavHeader {
            system_id: self.sh.cfg.system_id as u32,
            component_id: self.sh.cfg.component_id,
            sequence: 0,
        }
    }

    async fn send(&self, msg: &MavMessage) -> Result<(), CommandError> {
        let conn = lock(&self.sh.conn)
            .clone()
            .ok_or_else(|| CommandError::Link("not connected".into()))?;
        conn.send(&self.our_header(), msg)
            .await
            .map(|_| ())
            .map_err(|e| CommandError::Link(e.to_string()))
    }

    /// Why the link is not set up (the daemon raises a Critical alert); `None` once it is.
    pub fn setup_error(&self) -> Option<String> {
        lock(&self.sh.setup_error).clone()
    }

    async fn supervise(self) {
        let mut backoff = Duration::from_millis(200);
        // A set-up error (e.g. the clock stepped back, a full disk) may clear: retried, slower.
        let mut setup_backoff = Duration::from_secs(1);
        loop {
            let addr = match parse_endpoint(&self.sh.cfg.endpoint) {
                Ok(a) => a,
                Err(e) => {
                    tracing::error!(%e, "bad autopilot endpoint");
                    return;
                }
            };
            match mavlink::connect_async::<MavMessage>(&addr).await {
                Ok(mut c) => {
                    c.set_protocol_version(MavlinkVersion::V2);
                    c.set_allow_recv_any_version(true);
                    // MAVLink 2 signing (docs/security.md): sign outbound, verify inbound.
                    let setup = match crate::mavlink_signing::configure(&mut c, &self.sh.cfg) {
                        Ok(setup) => setup,
                        Err(e) => {
                            let e = e.to_string();
                            let first = lock(&self.sh.setup_error).replace(e.clone()).as_ref() != Some(&e);
                            if first {
                                tracing::error!(%e, "MAVLink signing not set up; autopilot link not started, retrying");
                            }
                            tokio::time::sleep(setup_backoff).await;
                            setup_backoff = (setup_backoff * 2).min(Duration::from_secs(10));
                            continue;
                        }
                    };
                    if lock(&self.sh.setup_error).take().is_some() {
                        tracing::info!("MAVLink signing set up after an earlier failure");
                    }
                    setup_backoff = Duration::from_secs(1);
                    tracing::info!(endpoint = %addr, "autopilot connection open");
                    let c = Arc::new(c);
                    if let Some(msg) = setup {
                        let _ = c.send(&self.our_header(), &msg).await;
                    }
                    *lock(&self.sh.conn) = Some(c.clone());
                    backoff = Duration::from_millis(200);
                    self.read_until_lost(&c).await;
                    *lock(&self.sh.conn) = None;
                    *lock(&self.sh.target) = None;
                    lock(&self.sh.builder).clear();
                    lock(&self.sh.clock).clear();
                    self.sh.link_up.send_replace(false);
                    tracing::warn!("autopilot link lost; reconnecting");
                }
                Err(e) => {
                    tracing::warn!(endpoint = %addr, %e, "autopilot connect failed; retrying");
                    backoff = (backoff * 2).min(Duration::from_secs(2));
                }
            }
            tokio::time::sleep(backoff).await;
        }
    }

    /// Read and dispatch until the autopilot is silent for the heartbeat timeout or the
    /// transport fails.
    async fn read_until_lost(&self, conn: &Arc<Conn>) {
        let timeout = Duration::from_secs_f64(self.sh.cfg.heartbeat_timeout_s);
        let time = &self.sh.time;
        let connected_at = time.mark();
        let mut last_global: Option<Mark> = None;
        let mut last_stream_request: Option<Mark> = None;
        // EXTENDED_SYS_STATE ("known landed") may be ignored while the position streams flow
        // (review N3): asked again on its own after 5 s without one.
        let mut last_landed_msg: Option<Mark> = None;
        let mut last_landed_request: Option<Mark> = None;
        loop {
            let silent_for = time.since(lock(&self.sh.last_heartbeat).unwrap_or(connected_at));
            let had_link = *self.sh.link_up.borrow();
            if had_link && silent_for > timeout {
                return;
            }
            // Never heard anything on this connection for long: reopen (e.g. serial replugged).
            if !had_link && time.since(connected_at) > timeout * 4 && lock(&self.sh.last_heartbeat).is_none() {
                return;
            }
            // Streams stopped (autopilot rebooted, or it ignored the first request): ask again.
            if had_link
                && last_global.is_none_or(|t| time.since(t) > Duration::from_secs(2))
                && last_stream_request.is_none_or(|t| time.since(t) > Duration::from_secs(3))
            {
                last_stream_request = Some(time.mark());
                tokio::spawn(self.clone().request_streams());
            }
            let landed_quiet = Duration::from_secs(5);
            if had_link
                && last_stream_request.is_some_and(|t| time.since(t) > landed_quiet)
                && last_landed_msg.is_none_or(|t| time.since(t) > landed_quiet)
                && last_landed_request.is_none_or(|t| time.since(t) > landed_quiet)
            {
                if last_landed_request.is_none() {
                    tracing::warn!(
                        "no EXTENDED_SYS_STATE 5 s after asking: asking again (the landed state is unknown meanwhile)"
                    );
                }
                last_landed_request = Some(time.mark());
                tokio::spawn(self.clone().request_landed_state());
            }
            // A wall-clock poll: only wakes the loop to re-check the silences above.
            let recv = tokio::time::timeout(Duration::from_millis(250), conn.try_recv()).await;
            let (hdr, msg) = match recv {
                Err(_) => continue,
                Ok(Ok(m)) => m,
                Ok(Err(MessageReadError::Parse(e))) => {
                    self.sh.errors.fetch_add(1, Ordering::Relaxed);
                    tracing::debug!(%e, "undecodable MAVLink frame skipped");
                    continue;
                }
                Ok(Err(MessageReadError::Io(e))) => {
                    tracing::warn!(%e, "autopilot transport error");
                    self.sh.errors.fetch_add(1, Ordering::Relaxed);
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted
                    ) {
                        continue;
                    }
                    return;
                }
            };
            if self.accept(&hdr, &msg) {
                match msg {
                    MavMessage::GLOBAL_POSITION_INT(_) => last_global = Some(time.mark()),
                    MavMessage::EXTENDED_SYS_STATE(_) => last_landed_msg = Some(time.mark()),
                    _ => {}
                }
            }
        }
    }

    /// Feed one message from the link; returns whether it came from our autopilot.
    fn accept(&self, hdr: &MavHeader, msg: &MavMessage) -> bool {
        let sys = hdr.system_id as u8;
        if let MavMessage::HEARTBEAT(h) = msg {
            let is_autopilot = h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                && !matches!(h.mavtype, MavType::MAV_TYPE_GCS | MavType::MAV_TYPE_ONBOARD_CONTROLLER);
            if !is_autopilot {
                return false;
            }
            let want = (self.sh.cfg.system_id, self.sh.cfg.autopilot_component_id);
            if (sys, hdr.component_id) != want {
                if lock(&self.sh.foreign).insert((sys, hdr.component_id)) {
                    tracing::error!(
                        system = sys,
                        component = hdr.component_id,
                        configured_system = want.0,
                        configured_component = want.1,
                        "autopilot HEARTBEAT from another system/component id ignored: \
                         autopilot.system_id / autopilot_component_id do not match it, or \
                         another vehicle shares this MAVLink network"
                    );
                }
                return false;
            }
            let mut target = lock(&self.sh.target);
            if target.is_none() {
                *target = Some(want);
                tracing::info!(system = sys, component = hdr.component_id, autopilot = ?h.autopilot, "autopilot found");
            }
            drop(target);
            *lock(&self.sh.last_heartbeat) = Some(self.sh.time.mark());
            if !*self.sh.link_up.borrow() {
                self.sh.link_up.send_replace(true);
                tokio::spawn(self.clone().request_streams());
            }
        } else if lock(&self.sh.target).is_none_or(|(s, c)| s != sys || c != hdr.component_id) {
            return false;
        }
        if let MavMessage::COMMAND_ACK(a) = msg {
            let _ = self.sh.acks.send(a.clone());
        }
        let now = self.sh.time.now();
        let remote_ms = match msg {
            MavMessage::GLOBAL_POSITION_INT(p) => Some(p.time_boot_ms),
            MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
            MavMessage::LOCAL_POSITION_NED(l) => Some(l.time_boot_ms),
            _ => None,
        };
        if let Some(ms) = remote_ms {
            lock(&self.sh.clock).on_passive(ms as i64 * 1_000_000, now);
        }
        if let MavMessage::TIMESYNC(t) = msg
            && t.tc1 != 0
        {
            let sent = *lock(&self.sh.timesync_sent);
            if let Some((ts1, at)) = sent
                && ts1 == t.ts1
            {
                lock(&self.sh.clock).on_timesync(at, t.tc1, now);
            }
        }
        if let MavMessage::STATUSTEXT(t) = msg {
            let text: String = t.text.iter().take_while(|&&b| b != 0).map(|&b| b as char).collect();
            tracing::info!(severity = ?t.severity, "autopilot: {text}");
        }
        let health = self.health();
        // Stamped with when the autopilot measured it (its clock through the offset).
        let stamp = match msg {
            MavMessage::GLOBAL_POSITION_INT(p) => lock(&self.sh.clock).stamp(p.time_boot_ms as i64 * 1_000_000, now),
            _ => now,
        };
        let st = lock(&self.sh.builder).on_message(self.sh.mav_id, &self.sh.origin, msg, stamp, health);
        if let Some(s) = st {
            let _ = self.sh.states.send(s.clone());
            self.sh.state_tx.send_replace(Some(s));
        }
        true
    }

    async fn request_landed_state(self) {
        if let Err(e) = self
            .command(Command::MessageInterval {
                message_id: msg_id::EXTENDED_SYS_STATE,
                rate_hz: 1.0,
            })
            .await
        {
            tracing::warn!(%e, "EXTENDED_SYS_STATE request not acknowledged");
        }
    }

    async fn request_streams(self) {
        let pos = self.sh.cfg.position_rate_hz;
        let status = self.sh.cfg.status_rate_hz;
        for (id, rate) in [
            (msg_id::GLOBAL_POSITION_INT, pos),
            (msg_id::ATTITUDE, pos),
            (msg_id::LOCAL_POSITION_NED, pos),
            (msg_id::GPS_RAW_INT, status),
            (msg_id::SYS_STATUS, status),
            (msg_id::BATTERY_STATUS, status),
            // 1 Hz is what both autopilots send by default; "known landed" comes from here.
            (msg_id::EXTENDED_SYS_STATE, 1.0),
        ] {
            if let Err(e) = self
                .command(Command::MessageInterval {
                    message_id: id,
                    rate_hz: rate,
                })
                .await
            {
                tracing::warn!(message_id = id, %e, "stream request not acknowledged");
            }
        }
        // The estimator report of the family (optional: not every autopilot streams it; the
        // position is then not gated by it).
        let estimator_id = match self.family() {
            Some(AutopilotFamily::Px4) => msg_id::ESTIMATOR_STATUS,
            _ => msg_id::EKF_STATUS_REPORT,
        };
        if let Err(e) = self
            .command(Command::MessageInterval {
                message_id: estimator_id,
                rate_hz: status.max(1.0),
            })
            .await
        {
            tracing::debug!(message_id = estimator_id, %e, "estimator report not streamed");
        }
        // One-shot: the EKF origin, for exact local-frame setpoints (the paired-position
        // estimate is used until it arrives).
        let req = MavMessage::COMMAND_LONG(mav::COMMAND_LONG_DATA {
            param1: msg_id::GPS_GLOBAL_ORIGIN as f32,
            command: mav::MavCmd::MAV_CMD_REQUEST_MESSAGE,
            target_system: self.sh.cfg.system_id,
            target_component: self.sh.cfg.autopilot_component_id,
            ..Default::default()
        });
        let _ = self.send(&req).await;
    }

    fn target(&self) -> Option<(u8, u8)> {
        *lock(&self.sh.target)
    }

    async fn heartbeat_loop(self) {
        let mut tick = self.sh.time.interval(Duration::from_secs(1));
        loop {
            tick.tick().await;
            let hb = MavMessage::HEARTBEAT(mav::HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: *lock(&self.sh.system_status),
                mavlink_version: 3,
            });
            if let Err(e) = self.send(&hb).await {
                tracing::trace!(%e, "heartbeat not sent");
            }
            // TIMESYNC request (tc1 = 0, ts1 = ours); the answer refines the clock offset.
            let now = self.sh.time.now();
            *lock(&self.sh.timesync_sent) = Some((now.0, now));
            let ts = MavMessage::TIMESYNC(mav::TIMESYNC_DATA { tc1: 0, ts1: now.0 });
            let _ = self.send(&ts).await;
        }
    }

    async fn setpoint_loop(self) {
        let period = Duration::from_secs_f64(1.0 / self.sh.cfg.setpoint_rate_hz);
        let mut tick = self.sh.time.interval(period);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tick.tick().await;
            let sp = *lock(&self.sh.setpoint);
            let fresh = sp.filter(|(_, t)| self.sh.time.since(*t).as_secs_f64() <= SETPOINT_FRESH_S);
            let (Some((sp, _)), Some((sys, comp)), Some(frame)) =
                (fresh, self.target(), lock(&self.sh.builder).local_frame())
            else {
                *lock(&self.sh.streaming_since) = None;
                continue;
            };
            let Some(msg) = local_ned_target(&sp, &frame, sys, comp, self.time_boot_ms()) else {
                continue;
            };
            match self.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(msg)).await {
                Ok(()) => {
                    lock(&self.sh.stats).record(Instant::now());
                    let now = self.sh.time.mark();
                    lock(&self.sh.streaming_since).get_or_insert(now);
                }
                Err(e) => tracing::debug!(%e, "setpoint not sent"),
            }
        }
    }

    /// Send a command and wait for its ACK, retrying on silence.
    pub async fn command(&self, cmd: Command) -> Result<(), CommandError> {
        let (sys, comp) = self
            .target()
            .ok_or_else(|| CommandError::Link("no autopilot heartbeat yet".into()))?;
        let family = self.family().unwrap_or(AutopilotFamily::Other);
        let amsl = self.sh.state_tx.borrow().as_ref().map(|s| s.geodetic.alt_m);
        let mut long = command_long(&cmd, family, sys, comp, amsl)?;
        let slot = lock(&self.sh.inflight)
            .entry(long.command as u32)
            .or_insert_with(|| Arc::new(tokio::sync::Mutex::new(())))
            .clone();
        let _one_in_flight = slot.lock().await;
        let mut acks = self.sh.acks.subscribe();
        let per_try = Duration::from_secs_f64(self.sh.cfg.command_timeout_s);
        let attempts = self.sh.cfg.command_attempts;
        for attempt in 0..attempts {
            long.confirmation = attempt.min(255) as u8;
            self.send(&MavMessage::COMMAND_LONG(long.clone())).await?;
            let mut waiting_since = self.sh.time.mark();
            loop {
                let left = per_try.saturating_sub(self.sh.time.since(waiting_since));
                match self.sh.time.timeout(left, acks.recv()).await {
                    Err(_) => break,
                    Ok(Err(broadcast::error::RecvError::Lagged(_))) => continue,
                    Ok(Err(broadcast::error::RecvError::Closed)) => return Err(CommandError::Link("closed".into())),
                    Ok(Ok(ack)) => {
                        match interpret_ack(long.command, &ack, self.sh.cfg.system_id, self.sh.cfg.component_id) {
                            AckOutcome::Unrelated => continue,
                            AckOutcome::InProgress => waiting_since = self.sh.time.mark(),
                            AckOutcome::Accepted => return Ok(()),
                            AckOutcome::Refused(result) => {
                                return Err(CommandError::Refused {
                                    command: long.command,
                                    result,
                                    after_retry: attempt > 0,
                                });
                            }
                        }
                    }
                }
            }
            tracing::debug!(?cmd, attempt, "no COMMAND_ACK yet");
        }
        Err(CommandError::NoAck {
            command: long.command,
            attempts,
        })
    }

    /// Arm, retrying while the autopilot refuses for reasons that clear (pre-arm checks:
    /// GPS, EKF settling). A [`AutopilotLink::disarm`] (abort) stops the retries at once.
    pub async fn arm(&self) -> Result<(), CommandError> {
        self.arm_in(self.command_epoch()).await
    }

    /// Arm as dispatched under `epoch0`: a disarm/land dispatched after it cancels it even
    /// when this task starts later.
    pub async fn arm_in(&self, epoch0: u64) -> Result<(), CommandError> {
        let start = self.sh.time.mark();
        let cancelled = || Err(CommandError::Cancelled(Command::Arm));
        loop {
            let r = tokio::select! {
                biased;
                _ = self.epoch_moved_from(epoch0) => return cancelled(),
                r = self.command(Command::Arm) => r,
            };
            match r {
                Ok(()) => return Ok(()),
                Err(e)
                    if e.is_transient_refusal()
                        && self.sh.time.since(start).as_secs_f64() < self.sh.cfg.arm_timeout_s =>
                {
                    tracing::info!(%e, "arming refused; retrying");
                    tokio::select! {
                        _ = self.sh.time.sleep(Duration::from_secs_f64(self.sh.cfg.arm_retry_interval_s)) => {}
                        _ = self.epoch_moved_from(epoch0) => return cancelled(),
                    }
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// Disarm; first stops any request still running (so an abort on the ground cannot be
    /// followed by a late arm), then confirms by HEARTBEAT ([`Self::disarm_in`]).
    pub async fn disarm(&self) -> Result<(), CommandError> {
        let epoch = self.bump_epoch();
        self.disarm_in(epoch).await
    }

    /// The intent epoch. Every mission request bumps it when it is dispatched
    /// ([`super::dispatch::dispatch`], synchronously, before any task runs); a request started
    /// under an older epoch is cancelled — also one whose task had not yet started (M4, S6).
    pub fn command_epoch(&self) -> u64 {
        *self.sh.arm_epoch.borrow()
    }

    pub fn bump_epoch(&self) -> u64 {
        self.sh.arm_epoch.send_modify(|e| *e += 1);
        self.command_epoch()
    }

    /// Returns once the epoch differs from `epoch0` (at once when it already does).
    async fn epoch_moved_from(&self, epoch0: u64) {
        let mut rx = self.sh.arm_epoch.subscribe();
        let _ = rx.wait_for(|e| *e != epoch0).await;
    }

    /// `fut` unless the epoch moves on first: then `Cancelled(cmd)`.
    async fn in_epoch(
        &self,
        epoch0: u64,
        cmd: Command,
        fut: impl std::future::Future<Output = Result<(), CommandError>>,
    ) -> Result<(), CommandError> {
        tokio::select! {
            biased;
            _ = self.epoch_moved_from(epoch0) => Err(CommandError::Cancelled(cmd)),
            r = fut => r,
        }
    }

    /// A NAV_TAKEOFF dispatched under `epoch0`.
    pub async fn takeoff_in(&self, epoch0: u64, altitude_m: f64) -> Result<(), CommandError> {
        let cmd = Command::Takeoff { altitude_m };
        self.in_epoch(epoch0, cmd, self.command(cmd)).await
    }

    /// SetGuided dispatched under `epoch0`: a LAND/RTL/disarm since then cancels it, so a
    /// late retry cannot take the vehicle out of LAND.
    pub async fn set_guided_in(&self, epoch0: u64) -> Result<(), CommandError> {
        self.in_epoch(epoch0, Command::SetMode(FlightMode::Guided), self.set_guided())
            .await
    }

    /// A NAV_LAND / RTL dispatched under `epoch0`: a newer request (Hold's SetGuided, a
    /// takeoff) stops its retries, so a stale LAND cannot undo it (S6).
    pub async fn land_in(&self, epoch0: u64, cmd: Command) -> Result<(), CommandError> {
        self.in_epoch(epoch0, cmd, self.command(cmd)).await
    }

    /// Disarm dispatched under `epoch0`, confirmed by a HEARTBEAT received after the ACK that
    /// shows the vehicle disarmed; re-sent once if not. Arm and disarm are one MAV_CMD, so an
    /// ACCEPTED alone may be a dropped arm's late answer. A newer request (a takeoff's arm)
    /// stops the confirmation and its re-send: it must not disarm the new takeoff (S6).
    pub async fn disarm_in(&self, epoch0: u64) -> Result<(), CommandError> {
        self.in_epoch(epoch0, Command::Disarm, self.disarm_confirmed()).await
    }

    async fn disarm_confirmed(&self) -> Result<(), CommandError> {
        const CONFIRM: Duration = Duration::from_millis(2500);
        for _ in 0..2 {
            self.command(Command::Disarm).await?;
            let acked = self.sh.time.mark();
            while self.sh.time.since(acked) < CONFIRM {
                let fresh = lock(&self.sh.last_heartbeat).is_some_and(|t| t > acked);
                let armed = lock(&self.sh.builder).status().map(|s| s.armed);
                if fresh && armed == Some(false) {
                    return Ok(());
                }
                self.sh.time.sleep(Duration::from_millis(50)).await;
            }
            tracing::warn!("disarm acknowledged but the HEARTBEAT still shows armed; sending again");
        }
        Err(CommandError::NotConfirmed {
            command: Command::Disarm,
            what: "the HEARTBEAT still shows the vehicle armed".into(),
        })
    }

    /// Enter the mode that accepts our setpoints. PX4 refuses OFFBOARD unless setpoints have
    /// streamed for ≥ 1 s (MAVSDK's order: stream, then switch): this waits until the
    /// caller's setpoints — the mission's, through the safety layer; the link never makes
    /// one up — have streamed for [`PX4_PRESTREAM_S`].
    pub async fn set_guided(&self) -> Result<(), CommandError> {
        let family = self.family().unwrap_or(AutopilotFamily::Other);
        if needs_setpoints_before_guided(family) {
            let t0 = self.sh.time.mark();
            loop {
                let since = *lock(&self.sh.streaming_since);
                if since.is_some_and(|t| self.sh.time.since(t).as_secs_f64() >= PX4_PRESTREAM_S) {
                    break;
                }
                if self.sh.time.since(t0) > Duration::from_secs(5) {
                    return Err(CommandError::Link(
                        "no setpoints streaming for 5 s: OFFBOARD would be refused".into(),
                    ));
                }
                self.sh.time.sleep(Duration::from_millis(50)).await;
            }
        }
        self.command(Command::SetMode(FlightMode::Guided)).await
    }
}
