//! The daemon: wires config, autopilot link, mission, safety, camera, recording and Zenoh.
//!
//! Everything decided here is decided by the pure cores ([`crate::mission`],
//! [`crate::safety`]); this file moves data between them and the outside world.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use aircap_protocol::frames::{CameraMount, frd_euler_from_enu};
use aircap_protocol::geodesy::{FleetOrigin, Geodetic};
use aircap_protocol::keys::{FleetKeys, Node, Topic};
use aircap_protocol::{
    AckResult, Alert, AutopilotFamily, CameraCalibration, CommandAck, Heartbeat, MavId, MissionState, NodeRole,
    PersonEstimate, PlannedTrajectory, Severity, Timestamp, TrackStatus, VehicleState,
};
use aircap_transport::{TypedPublisher, TypedSubscriber, open_session};
use anyhow::Context;
use tokio::sync::{Notify, mpsc};

use crate::autopilot::link::AutopilotLink;
use crate::autopilot::mav::MavState;
use crate::camera::CapturedFrame;
use crate::clock::Clock;
use crate::config::{CompanionConfig, FollowMode};
use crate::control::health::HealthSample;
use crate::control::{CommandInbox, ControlLoop, DaemonAction, HealthBudgets, HealthMonitor, LinkWatch, LoopInput};
use crate::formation::MpcFormationPlanner;
use crate::mission::{
    AutopilotRequest, CompanionStatus, FixedViewpointPlanner, LandedState, MissionOutput, MissionSettings, Observation,
    OffsetFollowPlanner, PersonSnapshot, Planner, RequestFailure, VehicleSnapshot,
};
use crate::recording::{Recorder, RecorderOptions, schemas, session_path, topics};
use crate::safety::{Limits, Teammate};

/// Alerts stay in heartbeats this long.
const ALERT_KEEP_S: f64 = 10.0;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

pub fn mount_of(cfg: &CompanionConfig) -> CameraMount {
    let m = &cfg.camera.mount;
    CameraMount::pitched(
        m.pitch_down_deg.to_radians(),
        m.yaw_right_deg.to_radians(),
        m.translation_frd_m,
    )
}

/// `landed`: the link's landed state (EXTENDED_SYS_STATE), which the state itself lacks.
pub fn snapshot(s: &VehicleState, landed: Option<LandedState>) -> VehicleSnapshot {
    let yaw = s.attitude.to_rot().map(|r| frd_euler_from_enu(&r).2).unwrap_or(0.0);
    VehicleSnapshot {
        position_enu_m: s.position_enu_m,
        velocity_enu_mps: s.velocity_enu_mps,
        yaw_ned_rad: yaw,
        armed: s.autopilot.armed,
        mode: s.autopilot.mode,
        custom_mode: s.autopilot.custom_mode,
        battery_frac: s.battery.remaining_frac,
        battery_v: s.battery.voltage_v,
        landed,
    }
}

/// The vehicle as the mission sees it each tick: the link's latest state and landed state.
pub fn vehicle_snapshot(link: &AutopilotLink) -> Option<VehicleSnapshot> {
    let landed = link.landed_state();
    link.state().borrow().as_ref().map(|s| snapshot(s, landed))
}

/// Carry out a mission request; its result goes to `results`. The intent epoch is taken
/// now, in the mission's order (`crate::autopilot::dispatch`), before the I/O task runs.
pub fn start_request(
    link: &AutopilotLink,
    req: AutopilotRequest,
    results: mpsc::Sender<(AutopilotRequest, Result<(), RequestFailure>)>,
) {
    let task = crate::autopilot::dispatch::dispatch(link, req);
    tokio::spawn(async move {
        let r = task.await;
        if let Err(e) = &r {
            tracing::warn!(?req, %e, "autopilot request failed");
        }
        let _ = results.send((req, r)).await;
    });
}

struct Alerts {
    recent: VecDeque<(Instant, Alert)>,
}

impl Alerts {
    fn push(&mut self, a: Alert) {
        match a.severity {
            Severity::Critical => tracing::error!(code = %a.code, "{}", a.text),
            Severity::Warning => tracing::warn!(code = %a.code, "{}", a.text),
            Severity::Info => tracing::info!(code = %a.code, "{}", a.text),
        }
        self.recent.push_back((Instant::now(), a));
        while self
            .recent
            .front()
            .is_some_and(|(t, _)| t.elapsed().as_secs_f64() > ALERT_KEEP_S)
        {
            self.recent.pop_front();
        }
    }
    fn current(&mut self) -> Vec<Alert> {
        while self
            .recent
            .front()
            .is_some_and(|(t, _)| t.elapsed().as_secs_f64() > ALERT_KEEP_S)
        {
            self.recent.pop_front();
        }
        self.recent.iter().map(|(_, a)| a.clone()).collect()
    }
}

type SharedRecorder = Arc<Mutex<Option<Recorder>>>;
/// Each teammate's mission state from its latest heartbeats (when, how many in a row).
type MateMissions = Vec<(MavId, crate::safety::HeardMission)>;

/// The receipt clock (review s8 m-a): monotonic seconds since the first reading. Teammates'
/// states and heartbeats are stamped on it when they arrive and the control loop judges
/// their silence on it, so a wall-clock step (NTP, GPS time) neither silences nor freshens a
/// teammate. The one place to change when another clock (a simulation clock) drives the
/// companion.
fn receipt_now_s(clock: &Clock) -> f64 {
    // A mark is monotonic on the wall clock and is the sim time on the sim clock, where
    // teammates' states arrive at sim rates (a slow machine runs the world slower).
    clock.mark().as_secs_f64()
}

/// [`receipt_now_s`] as a timestamp, for the [`LinkWatch`] (the ground station's silence).
fn receipt_now(clock: &Clock) -> Timestamp {
    Timestamp::from_secs_f64(receipt_now_s(clock))
}

/// Run the daemon until SIGINT/SIGTERM.
///
/// Layout: (1) sessions and publishers, (2) input tasks that only move messages into shared
/// slots (commands into the [`CommandInbox`], heartbeats into the [`LinkWatch`], states,
/// plans, the person estimate), (3) camera, perception and recording, (4) the select loop,
/// which builds an [`Observation`] and hands it to [`ControlLoop`]; everything it decides
/// is carried out by [`handle_output`].
pub async fn run(cfg: CompanionConfig) -> anyhow::Result<()> {
    let mav = MavId(cfg.mav_id);
    let keys = FleetKeys::new(&cfg.fleet).context("fleet name")?;
    let origin = FleetOrigin::new(Geodetic::new(cfg.origin.lat_deg, cfg.origin.lon_deg, cfg.origin.alt_m));
    let session = open_session(&cfg.zenoh).await.context("opening the Zenoh session")?;
    // Every stamp, timeout and rate below is on this clock (wall, or the hil's sim clock).
    let (clock, clock_alerts) = crate::clock::sim_source::clock_from_config(&cfg.clock, &session, &keys).await?;
    let (link, _link_tasks) = AutopilotLink::start_with_clock(cfg.autopilot.clone(), mav, origin, clock.clone())
        .map_err(anyhow::Error::msg)?;
    let started = Instant::now();

    // (1) Publishers.
    let ack_pub = crate::command_gate::AckPublisher::new(&session, &keys, mav, cfg.command_auth.as_ref()).await?;
    let hb_pub = TypedPublisher::<Heartbeat>::new(&session, keys.mav(mav, Topic::Heartbeat)).await?;
    // THE single publisher of this MAV's VehicleState (mav<N>/state, 10 Hz, `state_share`
    // below). When the sharing module's TeamLink is wired in, build it with
    // `TeamLinkOptions { publish_state: false, .. }` (or move this publisher there), never both.
    let state_pub = TypedPublisher::<VehicleState>::new(&session, keys.mav(mav, Topic::State)).await?;
    let calib_pub = TypedPublisher::<CameraCalibration>::new(&session, keys.mav(mav, Topic::Calibration)).await?;
    let plan_pub = TypedPublisher::<PlannedTrajectory>::new(&session, keys.mav(mav, Topic::Plan)).await?;

    // (2) Inputs from the network. Commands never wait in a bounded channel: each one goes
    // straight into the inbox (Land/Abort/RTL first; never pushed out by ordinary ones).
    let inbox: Arc<Mutex<CommandInbox>> = Arc::new(Mutex::new(CommandInbox::new()));
    let inbox_ready = Arc::new(Notify::new());
    let watch: Arc<Mutex<LinkWatch>> = Arc::new(Mutex::new(LinkWatch::new()));
    let teammates: Arc<Mutex<Vec<(MavId, Teammate)>>> = Arc::new(Mutex::new(Vec::new()));
    // Each teammate's mission state from its heartbeat: whether it steers through its filter.
    let mate_missions: Arc<Mutex<MateMissions>> = Arc::new(Mutex::new(Vec::new()));
    let person: Arc<Mutex<Option<PersonEstimate>>> = Arc::new(Mutex::new(None));
    // Commands pass the signature/replay gate (docs/security.md) before reaching the mission;
    // only an accepted command counts as the ground station being heard.
    {
        let (inbox, ready, watch, clock) = (inbox.clone(), inbox_ready.clone(), watch.clone(), clock.clone());
        crate::command_gate::spawn(
            &session,
            &keys,
            mav,
            cfg.command_auth.as_ref(),
            ack_pub.clone(),
            move |cmd| {
                lock(&watch).on_ground(receipt_now(&clock));
                lock(&inbox).push(cmd);
                ready.notify_one();
            },
        )
        .await?;
    }
    {
        let mut sub = TypedSubscriber::<VehicleState>::new(&session, keys.every_node(Topic::State)).await?;
        let (watch, mates, keys2) = (watch.clone(), teammates.clone(), keys.clone());
        let missions = mate_missions.clone();
        let stale_s = cfg.limits.teammate_stale_s;
        let clock = clock.clone();
        tokio::spawn(async move {
            while let Some(r) = sub.recv().await {
                let Some((Node::Mav(id), _)) = keys2.parse(&r.key) else {
                    continue;
                };
                if id == mav || r.msg.mav != id {
                    continue;
                }
                lock(&watch).on_teammate(receipt_now(&clock));
                // Velocity, uncertainty, armed and mode all count (safety/teammate.rs).
                let (received_wall, received_s) = (clock.now(), receipt_now_s(&clock));
                // A heartbeat mission older than three heartbeat periods, or not yet heard twice
                // in a row, is unknown (review s7 m5, s8 m-c).
                let mission = lock(&missions)
                    .iter()
                    .find(|(m, _)| *m == id)
                    .and_then(|(_, h)| h.at(received_s));
                // Silence is decided on this companion's monotonic receipt clock, from when
                // each state arrived; the stamp gives only the latency (review s7 N2, s8 m-a).
                let mut g = lock(&mates);
                let prev = g.iter().find(|(m, _)| *m == id).map(|(_, t)| *t);
                let t =
                    Teammate::from_shared(&r.msg, mission).heard_at(received_wall, received_s, prev.as_ref(), stale_s);
                match g.iter_mut().find(|(m, _)| *m == id) {
                    Some(e) => e.1 = t,
                    None => g.push((id, t)),
                }
            }
        });
    }
    {
        let mut sub = TypedSubscriber::<Heartbeat>::new(&session, keys.every_node(Topic::Heartbeat)).await?;
        let (watch, keys2, missions) = (watch.clone(), keys.clone(), mate_missions.clone());
        let clock = clock.clone();
        tokio::spawn(async move {
            while let Some(r) = sub.recv().await {
                match keys2.parse(&r.key) {
                    Some((Node::GroundStation, _)) => lock(&watch).on_ground(receipt_now(&clock)),
                    Some((Node::Mav(id), _)) if id != mav => {
                        lock(&watch).on_teammate(receipt_now(&clock));
                        let mut g = lock(&missions);
                        let at = receipt_now_s(&clock);
                        match g.iter_mut().find(|(m, _)| *m == id) {
                            Some(e) => e.1 = crate::safety::HeardMission::heard(Some(&e.1), r.msg.mission, at),
                            None => g.push((id, crate::safety::HeardMission::heard(None, r.msg.mission, at))),
                        }
                    }
                    _ => {}
                }
            }
        });
    }
    {
        let mut sub = TypedSubscriber::<PersonEstimate>::new(&session, keys.mav(mav, Topic::Estimate)).await?;
        let p = person.clone();
        tokio::spawn(async move {
            while let Some(r) = sub.recv().await {
                *lock(&p) = Some(r.msg);
            }
        });
    }

    // (3) Recording: vehicle states at the autopilot's rate.
    let recorder: SharedRecorder = Arc::new(Mutex::new(None));
    {
        let mut states = link.states();
        let rec = recorder.clone();
        tokio::spawn(async move {
            loop {
                match states.recv().await {
                    Ok(s) => {
                        if let Some(r) = lock(&rec).as_ref() {
                            r.record_vehicle_state(&s);
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(n)) => {
                        tracing::warn!(n, "recorder lagged on states")
                    }
                    Err(_) => break,
                }
            }
        });
    }

    // Camera.
    let calibration = CameraCalibration {
        mav,
        camera: cfg.camera.name.clone(),
        intrinsics: cfg.camera.intrinsics,
        mount: mount_of(&cfg),
    };
    let internal_error: Arc<Mutex<Option<String>>> = Arc::new(Mutex::new(None));
    let camera_dropped = Arc::new(AtomicU64::new(0));
    let frames_captured = Arc::new(AtomicU64::new(0));
    let frames_detector_skipped = Arc::new(AtomicU64::new(0));
    let detector_runs = Arc::new(AtomicU64::new(0));
    // Perception: detector, CDT and team sharing run in their own task, fed with camera frames
    // and own states; it publishes detections and the person estimate (never VehicleState).
    let (perception_tx, perception_rx) = mpsc::channel::<CapturedFrame>(2);
    if let Some(pcfg) = cfg.perception.clone() {
        let rec = recorder.clone();
        let sink: crate::perception::task::RecordSink = Box::new(move |it| {
            if let Some(r) = lock(&rec).as_ref() {
                r.record_json(
                    it.topic,
                    crate::recording::schemas::aircap(it.type_name),
                    it.stamp,
                    &it.value,
                );
            }
        });
        let inputs = crate::perception::PerceptionInputs {
            session: session.clone(),
            keys: keys.clone(),
            mav,
            calibration: calibration.clone(),
            config: pcfg,
            frames: perception_rx,
            states: link.states(),
            record: Some(sink),
            detector_runs: detector_runs.clone(),
        };
        let err = internal_error.clone();
        tokio::spawn(async move {
            if let Err(e) = crate::perception::run_perception(inputs).await {
                *lock(&err) = Some(format!("perception: {e}"));
            }
        });
    }
    let source = crate::camera::source_from_config(&cfg.camera, &session, &keys, mav).context("camera source")?;
    if let Some(src) = source {
        let (ftx, mut frx) = mpsc::channel::<CapturedFrame>(8);
        let name = src.name();
        let err = internal_error.clone();
        let task = src.run(ftx, camera_dropped.clone());
        tokio::spawn(async move {
            if let Err(e) = task.await {
                *lock(&err) = Some(format!("camera {name}: {e}"));
            }
        });
        let rec = recorder.clone();
        let frame_id = crate::recording::schemas::camera_frame_id(mav, &cfg.camera.name);
        let (captured, skipped) = (frames_captured.clone(), frames_detector_skipped.clone());
        // Operator thumbnails (≈ 2 Hz, small JPEG): off the control path, see crate::thumbnail.
        let mut thumbs = crate::thumbnail::spawn(&session, &keys, mav, Default::default()).await?;
        tokio::spawn(async move {
            while let Some(f) = frx.recv().await {
                captured.fetch_add(1, Ordering::Relaxed);
                thumbs.offer(&f);
                // CPU policy: the recorder takes every frame first (it never starves); the
                // detector gets a frame only when it is ready for one and skips the rest.
                if let Some(r) = lock(&rec).as_ref() {
                    r.record_image(&f, &frame_id);
                }
                if perception_tx.try_send(f).is_err() {
                    skipped.fetch_add(1, Ordering::Relaxed);
                }
            }
        });
    }

    // Autopilot requests run as tasks; their results come back here.
    let (ap_tx, mut ap_rx) = mpsc::channel::<(AutopilotRequest, Result<(), RequestFailure>)>(64);

    let limits = Limits::from_config(&cfg.limits);
    let settings = MissionSettings {
        mission: cfg.mission,
        failsafe: cfg.failsafe,
        limits,
    };
    // The formation MPC is shared: the mission plans with it, the loop feeds it teammates'
    // plans and shares its own.
    let formation: Option<Arc<Mutex<MpcFormationPlanner>>> = match cfg.mission.follow {
        FollowMode::Formation => Some(Arc::new(Mutex::new(
            MpcFormationPlanner::new(cfg.formation, mav).context("formation planner")?,
        ))),
        _ => None,
    };
    let planner: Box<dyn Planner> = match cfg.mission.follow {
        FollowMode::Offset => Box::new(OffsetFollowPlanner {
            viewpoint_enu_m: cfg.mission.viewpoint_enu_m,
            person_expected_enu_m: cfg.mission.person_expected_enu_m,
        }),
        _ => Box::new(FixedViewpointPlanner {
            viewpoint_enu_m: cfg.mission.viewpoint_enu_m,
        }),
    };
    let team_plans: Arc<Mutex<BTreeMap<MavId, PlannedTrajectory>>> = Arc::new(Mutex::new(BTreeMap::new()));
    if formation.is_some() {
        let mut sub = TypedSubscriber::<PlannedTrajectory>::new(&session, keys.every_node(Topic::Plan)).await?;
        let (plans, keys2) = (team_plans.clone(), keys.clone());
        tokio::spawn(async move {
            while let Some(r) = sub.recv().await {
                match keys2.parse(&r.key) {
                    Some((Node::Mav(id), _)) if id != mav && r.msg.mav == id => {
                        lock(&plans).insert(id, r.msg);
                    }
                    _ => {}
                }
            }
        });
    }
    let mut control_loop = ControlLoop::new(mav, settings, planner, formation);
    let mut alerts = Alerts {
        recent: VecDeque::new(),
    };
    let state_rx = link.state();
    let mut reported_foreign: BTreeSet<(u8, u8)> = BTreeSet::new();
    let mut reported_setup_error: Option<String> = None;
    let mut health = HealthMonitor::new();
    let budgets = HealthBudgets {
        max_data_age_s: cfg.mission.max_person_age_s,
        ..HealthBudgets::default()
    };
    let mut loop_overruns: u64 = 0;
    let mut health_prev = (0u64, 0u64, 0u64, 0u64, 0u64);
    let mut health_window_start = Instant::now();

    let period = Duration::from_secs_f64(1.0 / cfg.mission.control_rate_hz);
    let mut control = clock.interval(period);
    control.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // Heartbeats, alerts and health stay on the wall clock: they tell the operator (a person,
    // in real time) that this node is alive, also while a sim clock runs slow or stalls.
    let mut slow = tokio::time::interval(Duration::from_millis(500));
    let mut slow_ticks: u64 = 0;
    let mut state_share = clock.interval(Duration::from_millis(100));
    let mut shutdown = std::pin::pin!(shutdown_signal());
    tracing::info!(%mav, fleet = %cfg.fleet, "companion running");

    let observe = |link: &AutopilotLink| -> Observation {
        let now = link.clock().now();
        let vehicle = vehicle_snapshot(link);
        let person = lock(&person)
            .as_ref()
            .filter(|p| p.status != TrackStatus::Searching)
            .map(|p| PersonSnapshot {
                position_enu_m: p.position_enu_m,
                velocity_enu_mps: p.velocity_enu_mps,
                last_update: p.last_update,
            });
        Observation {
            now,
            vehicle,
            autopilot_link_ok: link.is_up(),
            autopilot_silence_s: link.heartbeat_age_s(),
            autopilot_family: link.family().unwrap_or(AutopilotFamily::Other),
            estimator_ok: link.estimator().map(|e| e.position_ok),
            ground_silence_s: lock(&watch).ground_silence_s(receipt_now(&clock)),
            person,
            internal_error: lock(&internal_error).clone(),
        }
    };

    // (4) The loop.
    let mut safety_dropped_logged = 0u64;
    loop {
        let mut outputs = Vec::new();
        tokio::select! {
            biased;
            _ = &mut shutdown => break,
            // Commands first: a Land must not wait behind a control tick backlog.
            _ = inbox_ready.notified() => {
                let obs = observe(&link);
                for (request_id, result) in lock(&inbox).take_dropped() {
                    outputs.push(MissionOutput::Ack { request_id, result });
                }
                let safety_dropped = lock(&inbox).safety_dropped();
                if safety_dropped > safety_dropped_logged {
                    safety_dropped_logged = safety_dropped;
                    tracing::error!(dropped = safety_dropped, "safety-command flood: oldest Land/Abort/RTL dropped unanswered");
                }
                loop {
                    let Some(cmd) = lock(&inbox).pop() else { break };
                    tracing::info!(request_id = cmd.request_id, kind = ?cmd.kind, "operator command");
                    if let Some(r) = lock(&recorder).as_ref() {
                        r.record_json(topics::COMMANDS, schemas::aircap("OperatorCommand"), clock.now(), &cmd);
                    }
                    let (out, action) = control_loop.command(&cmd, &obs);
                    outputs.extend(out);
                    match action {
                        Some(DaemonAction::RecordStart { request_id, session }) => {
                            let result = start_recording(&recorder, &cfg, &session, mav, &calibration, clock.now());
                            outputs.push(MissionOutput::Ack { request_id, result });
                        }
                        Some(DaemonAction::RecordStop { request_id }) => {
                            let result = stop_recording(&recorder).await;
                            outputs.push(MissionOutput::Ack { request_id, result });
                        }
                        None => {}
                    }
                }
            }
            Some((req, result)) = ap_rx.recv() => {
                outputs.extend(control_loop.autopilot_result(req, result, &observe(&link)));
            }
            _ = control.tick() => {
                let t0 = Instant::now();
                let obs = observe(&link);
                let mates = lock(&teammates).clone();
                let input = LoopInput {
                    left_formation: mates.iter().filter(|(_, t)| !t.airborne).map(|(m, _)| *m).collect(),
                    teammates: mates.into_iter().map(|(_, t)| t).collect(),
                    team_plans: lock(&team_plans).values().cloned().collect(),
                    self_sigma_m: state_rx.borrow().as_ref().and_then(horizontal_sigma_m),
                    receipt_now_s: receipt_now_s(&clock),
                };
                let out = control_loop.tick(&obs, &input);
                link.set_setpoint(out.setpoint);
                link.set_system_status(mav_state(out.status));
                outputs.extend(out.mission);
                if let Some(p) = out.plan && let Err(e) = plan_pub.put(&p).await {
                    tracing::debug!(%e, "plan not published");
                }
                if t0.elapsed() > period {
                    loop_overruns += 1;
                }
            }
            _ = state_share.tick() => {
                // No news of the vehicle (link down, state old): publish nothing (review s8 P1).
                let s = crate::sharing::state_to_share(state_rx.borrow().as_ref(), link.is_up(), clock.now()).cloned();
                if let Some(s) = s && let Err(e) = state_pub.put(&s).await {
                    tracing::debug!(%e, "state not published");
                }
            }
            _ = slow.tick() => {
                if let Some(f) = control_loop.formation()
                    && control_loop.state() == MissionState::Following
                    && let Some(e) = lock(f).last_error()
                {
                    tracing::warn!(error = %e, "formation planner holds");
                }
                let setup_error = link.setup_error();
                if setup_error != reported_setup_error {
                    alerts.push(match &setup_error {
                        Some(e) => Alert {
                            severity: Severity::Critical,
                            code: "autopilot.link_setup".into(),
                            text: format!("autopilot link not set up (retrying): {e}"),
                        },
                        None => Alert {
                            severity: Severity::Info,
                            code: "autopilot.link_setup_ok".into(),
                            text: "autopilot link set up".into(),
                        },
                    });
                    reported_setup_error = setup_error;
                }
                for id in link.foreign_autopilots() {
                    if reported_foreign.insert(id) {
                        alerts.push(Alert {
                            severity: Severity::Critical,
                            code: "autopilot.sysid_mismatch".into(),
                            text: format!(
                                "autopilot system {} component {} ignored: configured for system {} component {}",
                                id.0, id.1, cfg.autopilot.system_id, cfg.autopilot.autopilot_component_id
                            ),
                        });
                    }
                }
                let rec_alert = lock(&recorder).as_ref().and_then(|r| r.take_alert());
                if let Some(a) = rec_alert {
                    alerts.push(a);
                }
                let stalls: Vec<Alert> = lock(&clock_alerts).drain(..).collect();
                for a in stalls {
                    alerts.push(a);
                }
                // Health over the last 0.5 s window.
                let now = clock.now();
                let counters = (
                    frames_captured.load(Ordering::Relaxed),
                    camera_dropped.load(Ordering::Relaxed),
                    frames_detector_skipped.load(Ordering::Relaxed),
                    loop_overruns,
                    detector_runs.load(Ordering::Relaxed),
                );
                let window_s = health_window_start.elapsed().as_secs_f64().max(1e-3);
                health_window_start = Instant::now();
                let perceiving = cfg.perception.is_some();
                let sample = HealthSample {
                    detector_hz: perceiving.then(|| (counters.4 - health_prev.4) as f64 / window_s),
                    data_age_s: lock(&person).as_ref().map(|p| now.seconds_since(p.last_update)),
                    frames_captured: counters.0 - health_prev.0,
                    frames_recorded: (counters.0 - health_prev.0).saturating_sub(counters.1 - health_prev.1),
                    frames_recorder_dropped: counters.1 - health_prev.1,
                    frames_detector_skipped: counters.2 - health_prev.2,
                    loop_overruns: counters.3 - health_prev.3,
                };
                health_prev = counters;
                let following = control_loop.state() == MissionState::Following;
                for a in health.check(&budgets, &sample, following && perceiving) {
                    alerts.push(a);
                }
                let recording = lock(&recorder).as_ref().is_some_and(|r| !r.is_failed());
                let recorder_status = crate::recording::status::recorder_status(
                    lock(&recorder).as_ref().map(|r| r.stats()),
                    crate::recording::status::free_disk_bytes(&cfg.recording.dir),
                );
                let hb = Heartbeat {
                    node: format!("{mav}"),
                    role: NodeRole::Companion,
                    mav: Some(mav),
                    stamp: clock.now(),
                    uptime_s: started.elapsed().as_secs_f64(),
                    mission: Some(control_loop.state()),
                    recording,
                    alerts: alerts.current(),
                    recorder: Some(recorder_status),
                    health: Some(sample.report(window_s)),
                };
                if let Err(e) = hb_pub.put(&hb).await { tracing::debug!(%e, "heartbeat not published"); }
                slow_ticks += 1;
                if slow_ticks.is_multiple_of(10) && let Err(e) = calib_pub.put(&calibration).await {
                    tracing::debug!(%e, "calibration not published");
                }
            }
        }
        let state = control_loop.state();
        for o in outputs {
            handle_output(o, mav, &link, &ap_tx, &ack_pub, &recorder, &mut alerts, state).await;
        }
    }
    tracing::info!("shutting down");
    let _ = stop_recording(&recorder).await;
    let stats = link.setpoint_stats();
    tracing::info!(sent = stats.sent, "setpoints sent");
    Ok(())
}

/// The companion's MAVLink HEARTBEAT state.
fn mav_state(s: CompanionStatus) -> MavState {
    match s {
        CompanionStatus::Standby => MavState::MAV_STATE_STANDBY,
        CompanionStatus::Active => MavState::MAV_STATE_ACTIVE,
        CompanionStatus::Critical => MavState::MAV_STATE_CRITICAL,
    }
}

#[allow(clippy::too_many_arguments)]
async fn handle_output(
    o: MissionOutput,
    mav: MavId,
    link: &AutopilotLink,
    ap_tx: &mpsc::Sender<(AutopilotRequest, Result<(), RequestFailure>)>,
    ack_pub: &crate::command_gate::AckPublisher,
    recorder: &SharedRecorder,
    alerts: &mut Alerts,
    state: MissionState,
) {
    let now = link.clock().now();
    match o {
        MissionOutput::Ack { request_id, result } => {
            tracing::info!(request_id, ?result, "ack");
            let ack = CommandAck {
                request_id,
                mav,
                stamp: now,
                result,
            };
            if let Some(r) = lock(recorder).as_ref() {
                r.record_json(topics::ACKS, schemas::aircap("CommandAck"), now, &ack);
            }
            if let Err(e) = ack_pub.put(&ack).await {
                tracing::warn!(%e, "ack not published");
            }
        }
        MissionOutput::Autopilot(req) => {
            start_request(link, req, ap_tx.clone());
        }
        MissionOutput::Alert(a) => {
            if let Some(r) = lock(recorder).as_ref() {
                r.record_json(
                    topics::EVENTS,
                    schemas::event_schema(),
                    now,
                    &serde_json::json!({"alert": a, "state": state}),
                );
            }
            alerts.push(a);
        }
        MissionOutput::Transition { from, to, why } => {
            if let Some(r) = lock(recorder).as_ref() {
                r.record_json(
                    topics::EVENTS,
                    schemas::event_schema(),
                    now,
                    &serde_json::json!({"from": from, "to": to, "why": why}),
                );
            }
        }
    }
}

fn start_recording(
    rec: &SharedRecorder,
    cfg: &CompanionConfig,
    session: &str,
    mav: MavId,
    calib: &CameraCalibration,
    now: Timestamp,
) -> AckResult {
    let mut g = lock(rec);
    if g.as_ref().is_some_and(|r| !r.is_failed()) {
        return AckResult::Rejected {
            reason: "already recording".into(),
        };
    }
    // A failed recorder is replaced.
    if let Some(old) = g.take() {
        drop(old);
    }
    let path = session_path(&cfg.recording.dir, session, mav);
    match Recorder::start(&path, &RecorderOptions::from_config(&cfg.recording), Some(calib)) {
        Ok(r) => {
            r.record_calibration(now, calib);
            *g = Some(r);
            AckResult::Completed
        }
        Err(e) => AckResult::Failed { reason: e.to_string() },
    }
}

async fn stop_recording(rec: &SharedRecorder) -> AckResult {
    let taken = lock(rec).take();
    let Some(r) = taken else {
        return AckResult::Rejected {
            reason: "not recording".into(),
        };
    };
    match tokio::task::spawn_blocking(move || r.stop()).await {
        Ok(Ok(s)) => {
            tracing::info!(path = %s.path.display(), messages = s.messages, images = s.images, dropped = s.images_dropped, "recording finished");
            AckResult::Completed
        }
        Ok(Err(e)) => AckResult::Failed { reason: e.to_string() },
        Err(e) => AckResult::Failed {
            reason: format!("recorder thread: {e}"),
        },
    }
}

async fn shutdown_signal() {
    let ctrl_c = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(s) => s,
            Err(_) => {
                let _ = ctrl_c.await;
                return;
            }
        };
        tokio::select! {
            _ = ctrl_c => {},
            _ = term.recv() => {},
        }
    }
    #[cfg(not(unix))]
    {
        let _ = ctrl_c.await;
    }
}

/// This MAV's horizontal position uncertainty (1σ, m) from its own state, for the formation
/// planner's teammate-distance dilation; `None` when the covariance is unusable.
fn horizontal_sigma_m(s: &VehicleState) -> Option<f64> {
    let c = &s.position_cov_m2;
    let var = c[0][0].max(c[1][1]);
    (var.is_finite() && var >= 0.0).then(|| var.sqrt())
}
