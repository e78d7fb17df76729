//! One MAV's companion in the campaign: the pure cores from `aircap-companion` (mission,
//! safety filter, planner, perception core with CDT, sim detector) behind a thin synchronous
//! shell that does what `daemon.rs` does with real I/O: it turns the autopilot's reports into
//! vehicle states (stale while the link is down), runs the 20 Hz control step (mission tick →
//! desired setpoint → safety filter → autopilot), executes the mission's autopilot requests
//! and exchanges positions and detections with the teammates through a lossy "network".

use std::collections::BTreeMap;
use std::path::Path;

use aircap_companion::config::{CompanionConfig, FollowMode};
use aircap_companion::mission::{
    AutopilotRequest, FixedViewpointPlanner, Mission, MissionOutput, MissionSettings, Observation, OffsetFollowPlanner,
    PersonSnapshot, Planner, RequestFailure, VehicleSnapshot,
};
use aircap_companion::perception::loop_core::PerceptionCore;
use aircap_companion::perception::{CropRect, PerceptionConfig, SimDetector, SimDetectorParams};
use aircap_companion::safety::{HeardMission, SafeOutput, SafetyFilter, SafetyInputs, Teammate};
use aircap_hil::world::vehicle::autopilot::{Command, CommandResult, YawTarget};
use aircap_hil::world::vehicle::modes::CopterMode;
use aircap_hil::world::{Capture, SetpointPosition, SetpointRequest, VectorFrame, World};
use aircap_protocol::frames::{Quat, enu_from_frd_euler, enu_to_ned};
use aircap_protocol::{
    CommandKind, CommandTarget, FlightMode, ImageEncoding, MavId, MissionState, OperatorCommand, PersonDetections,
    PersonEstimate, PixelRect, Timestamp, TrackStatus, VehicleState,
};
use nalgebra::Vector3;

/// The detector's rate and latency here (≈ the SSD on a Jetson-class CPU).
pub const DETECT_PERIOD_S: f64 = 0.2;

pub fn flight_mode(m: CopterMode) -> FlightMode {
    match m {
        CopterMode::Stabilize => FlightMode::Stabilize,
        CopterMode::AltHold => FlightMode::AltHold,
        CopterMode::Guided => FlightMode::Guided,
        CopterMode::Loiter => FlightMode::Loiter,
        CopterMode::Rtl => FlightMode::Rtl,
        CopterMode::Land => FlightMode::Land,
        CopterMode::Brake => FlightMode::Other,
    }
}

/// The autopilot's report as the link would turn it into a protocol state.
pub fn vehicle_state(world: &World, i: usize) -> VehicleState {
    let r = world.report(i);
    let e = r.estimate;
    let attitude = Quat::from_rot(&enu_from_frd_euler(e.roll_rad, e.pitch_rad, e.yaw_rad));
    let mut s =
        aircap_protocol::fixtures::vehicle_state(world.mav_id(i), world.now(), e.position_enu_m.into(), attitude);
    s.geodetic = world.geodetic_of(&e.position_enu_m);
    s.velocity_enu_mps = e.velocity_enu_mps.into();
    s.autopilot.armed = r.armed;
    s.autopilot.mode = flight_mode(r.mode);
    s.battery.voltage_v = r.battery_voltage_v;
    s.battery.remaining_frac = Some(r.battery_remaining_frac);
    s
}

/// The person's box in a capture: the bounding box of the projected joints, padded by 15 %
/// (head top and feet lie beyond the joints); `None` when fewer than half the joints are in
/// the image or the box is under 8 px tall (the sim detector would not find it).
pub fn truth_box(world: &World, c: &Capture) -> Option<PixelRect> {
    let k = world.intrinsics();
    let pts: Vec<_> = c
        .person_joints_enu_m
        .iter()
        .filter_map(|p| k.project_world(&c.camera_pose, p))
        .filter(|px| k.contains(px))
        .collect();
    if pts.len() * 2 < c.person_joints_enu_m.len() {
        return None;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in &pts {
        x0 = x0.min(p.x);
        y0 = y0.min(p.y);
        x1 = x1.max(p.x);
        y1 = y1.max(p.y);
    }
    let (pw, ph) = (0.15 * (x1 - x0), 0.15 * (y1 - y0));
    let (w, h) = (k.width_px as f64, k.height_px as f64);
    let r = PixelRect {
        x_min_px: (x0 - pw).max(0.0),
        y_min_px: (y0 - ph).max(0.0),
        x_max_px: (x1 + pw).min(w),
        y_max_px: (y1 + ph).min(h),
    };
    (r.height_px() >= 8.0).then_some(r)
}

/// What the fault schedule does to this companion at one step (the shell's faults; the GPS,
/// link and gust faults act inside the hil world).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Injected {
    /// Off the team network: nothing sent or received.
    pub dropped_out: bool,
    /// The battery reads this fraction instead of the autopilot's.
    pub battery_frac: Option<f64>,
}

pub struct Companion {
    pub index: usize,
    pub mav: MavId,
    pub cfg: CompanionConfig,
    pub mission: Mission,
    pub safety: SafetyFilter,
    pub perception: PerceptionCore,
    detector: SimDetector,
    /// The latest state the link delivered, and when (virtual seconds).
    pub state: Option<VehicleState>,
    last_report_s: Option<f64>,
    pub estimate: Option<PersonEstimate>,
    next_detect_s: f64,
    pub teammates: BTreeMap<MavId, Teammate>,
    /// Each teammate's heartbeat mission (2 Hz), as the daemon keeps it (review s7 m8).
    mate_missions: BTreeMap<MavId, HeardMission>,
    last_network_s: Option<f64>,
    /// Every mission transition: (time s, from, to, why).
    pub transitions: Vec<(f64, MissionState, MissionState, String)>,
    /// The last safety output sent (for the acceleration invariant).
    pub last_output: Option<SafeOutput>,
    next_request_id: u64,
}

impl Companion {
    /// The companion of MAV `index` with `companion/config/hil-mav<index+1>.toml`'s mission,
    /// failsafe and limits, the offset planner, and the sim detector.
    pub fn new(world: &World, index: usize, workspace: &Path) -> Result<Self, String> {
        let path = workspace.join(format!("companion/config/hil-mav{}.toml", index + 1));
        let cfg = CompanionConfig::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mav = world.mav_id(index);
        let settings = MissionSettings {
            mission: cfg.mission,
            failsafe: cfg.failsafe,
            limits: aircap_companion::safety::Limits::from_config(&cfg.limits),
        };
        let planner: Box<dyn Planner> = match cfg.mission.follow {
            FollowMode::Offset => Box::new(OffsetFollowPlanner {
                viewpoint_enu_m: cfg.mission.viewpoint_enu_m,
                person_expected_enu_m: cfg.mission.person_expected_enu_m,
            }),
            // The campaign flies the configs' offset following; others hold the viewpoint.
            _ => Box::new(FixedViewpointPlanner {
                viewpoint_enu_m: cfg.mission.viewpoint_enu_m,
            }),
        };
        let pcfg = PerceptionConfig {
            detector: aircap_companion::perception::task_config::DetectorChoice::Sim {
                seed: index as u64,
                noise: SimDetectorParams::default(),
            },
            ..cfg.perception.clone().unwrap_or_default()
        };
        let mut perception =
            PerceptionCore::new(mav, world.camera_calibration(index), &pcfg).map_err(|e| e.to_string())?;
        for j in (0..world.num_mavs()).filter(|j| *j != index) {
            perception.set_teammate_calibration(world.camera_calibration(j));
        }
        Ok(Companion {
            index,
            mav,
            mission: Mission::new(settings, planner),
            safety: SafetyFilter::new(settings.limits),
            perception,
            detector: SimDetector::new(SimDetectorParams::default(), 100 + index as u64),
            state: None,
            last_report_s: None,
            estimate: None,
            next_detect_s: 0.0,
            teammates: BTreeMap::new(),
            mate_missions: BTreeMap::new(),
            last_network_s: None,
            transitions: Vec::new(),
            last_output: None,
            next_request_id: 1,
            cfg,
        })
    }

    pub fn mission_state(&self) -> MissionState {
        self.mission.state()
    }

    /// The ground station was heard (its heartbeat). Teammates' traffic does not count, as
    /// in the daemon: a ground station lost while the teammates are up must be noticed.
    pub fn heard_network(&mut self, now_s: f64) {
        self.last_network_s = Some(now_s);
    }

    /// A teammate's state received at `now` (world clock, for the latency) / `now_s` (the
    /// receipt clock: elapsed simulated seconds), recorded as the daemon does (`heard_at`).
    pub fn on_teammate_state(&mut self, s: &VehicleState, now: Timestamp, now_s: f64) {
        let stale_s = self.safety.limits().teammate_stale_s;
        let prev = self.teammates.get(&s.mav).copied();
        // Filtering needs its heartbeat mission (fresh, twice in a row), as in the daemon.
        let mission = self.mate_missions.get(&s.mav).and_then(|h| h.at(now_s));
        let t = Teammate::from_shared(s, mission).heard_at(now, now_s, prev.as_ref(), stale_s);
        self.teammates.insert(s.mav, t);
    }

    /// A teammate's heartbeat (its mission state) received at `now_s` (receipt clock).
    pub fn on_teammate_heartbeat(&mut self, from: MavId, mission: MissionState, now_s: f64) {
        let h = HeardMission::heard(self.mate_missions.get(&from), Some(mission), now_s);
        self.mate_missions.insert(from, h);
    }

    pub fn on_teammate_detections(&mut self, d: &PersonDetections, state: Option<&VehicleState>) {
        self.perception.on_teammate_detections(d, state);
    }

    /// The link: a fresh state from the autopilot unless its link is down.
    pub fn read_link(&mut self, world: &World, now_s: f64, inj: &Injected) {
        if world.link_down(self.index) || !world.report(self.index).position_valid {
            return;
        }
        let mut s = vehicle_state(world, self.index);
        if let Some(f) = inj.battery_frac {
            s.battery.remaining_frac = Some(f);
        }
        self.state = Some(s);
        self.last_report_s = Some(now_s);
    }

    fn observation(&self, now: Timestamp, now_s: f64) -> Observation {
        let vehicle = self.state.as_ref().map(|s| VehicleSnapshot {
            position_enu_m: s.position_enu_m,
            velocity_enu_mps: s.velocity_enu_mps,
            yaw_ned_rad: {
                let v = aircap_protocol::frames::frd_euler_from_enu(
                    &s.attitude.to_rot().unwrap_or_else(nalgebra::UnitQuaternion::identity),
                );
                v.2
            },
            armed: s.autopilot.armed,
            mode: s.autopilot.mode,
            custom_mode: s.autopilot.custom_mode,
            battery_frac: s.battery.remaining_frac,
            battery_v: s.battery.voltage_v,
            landed: None,
        });
        let timeout = self.cfg.autopilot.heartbeat_timeout_s;
        let person = self
            .estimate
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
            autopilot_link_ok: self.last_report_s.is_some_and(|t| now_s - t < timeout),
            autopilot_silence_s: self.last_report_s.map(|t| now_s - t),
            autopilot_family: aircap_protocol::AutopilotFamily::ArduPilot,
            estimator_ok: None,
            ground_silence_s: self.last_network_s.map(|t| now_s - t),
            person,
            internal_error: None,
        }
    }

    /// An operator command to this MAV (delivered like the GCS's).
    pub fn command(&mut self, world: &mut World, kind: CommandKind, now_s: f64) {
        let now = world.now();
        let cmd = OperatorCommand {
            request_id: self.next_request_id,
            target: CommandTarget::AllMavs,
            issued: now,
            kind,
        };
        self.next_request_id += 1;
        let obs = self.observation(now, now_s);
        let out = self.mission.on_command(&cmd, &obs);
        self.handle(world, out, &obs, now_s);
    }

    fn handle(&mut self, world: &mut World, mut out: Vec<MissionOutput>, obs: &Observation, now_s: f64) {
        // Autopilot requests answer at once (a lock-step MAVLink round trip); their follow-ups
        // are handled in the same step.
        let mut guard = 0;
        while !out.is_empty() && guard < 16 {
            guard += 1;
            let mut next = Vec::new();
            for o in out {
                match o {
                    MissionOutput::Autopilot(req) => {
                        let result = self.execute(world, req).map_err(RequestFailure::refused);
                        next.extend(self.mission.on_autopilot_result(req, result, obs));
                    }
                    MissionOutput::Transition { from, to, why } => self.transitions.push((now_s, from, to, why)),
                    MissionOutput::Ack { .. } | MissionOutput::Alert(_) => {}
                }
            }
            out = next;
        }
    }

    fn execute(&mut self, world: &mut World, req: AutopilotRequest) -> Result<(), String> {
        if world.link_down(self.index) {
            // A timed-out command may still have reached the vehicle, as over a real link.
            return Err("autopilot link down (command timed out)".into());
        }
        let cmd = match req {
            AutopilotRequest::SetGuided => Command::SetMode(CopterMode::Guided),
            AutopilotRequest::Arm => Command::Arm,
            AutopilotRequest::Disarm => Command::Disarm { force: false },
            AutopilotRequest::Takeoff { altitude_m } => Command::Takeoff { altitude_m },
            AutopilotRequest::Land => Command::SetMode(CopterMode::Land),
            AutopilotRequest::ReturnToLaunch => Command::SetMode(CopterMode::Rtl),
        };
        match world.command(self.index, cmd) {
            CommandResult::Accepted => Ok(()),
            r => Err(format!("{cmd:?}: {r:?} {:?}", world.drain_texts(self.index))),
        }
    }

    /// The 20 Hz control step: perception estimate, mission tick, setpoint through the safety
    /// filter to the autopilot. Returns the safety output sent, if any.
    pub fn tick(&mut self, world: &mut World, now_s: f64) -> Option<SafeOutput> {
        let now = world.now();
        if let Some(s) = self.state.clone()
            && let Some(out) = self.perception.on_state(&s)
        {
            self.estimate = Some(out.estimate);
        }
        let obs = self.observation(now, now_s);
        let out = self.mission.on_tick(&obs);
        self.handle(world, out, &obs, now_s);
        if !self.mission.wants_setpoints() {
            self.last_output = None;
            return None;
        }
        let desired = self.mission.desired_setpoint(&obs);
        let mates: Vec<Teammate> = self.teammates.values().copied().collect();
        let v = obs.vehicle;
        let out = self.safety.step(&SafetyInputs {
            now,
            receipt_now_s: now_s,
            desired: desired.map(|d| (d, now)),
            vehicle_position_enu_m: v.map(|v| v.position_enu_m).unwrap_or([f64::NAN; 3]),
            vehicle_velocity_enu_mps: v.map(|v| v.velocity_enu_mps).unwrap_or([0.0; 3]),
            vehicle_yaw_ned_rad: v.map(|v| v.yaw_ned_rad).unwrap_or(0.0),
            teammates: &mates,
        })?;
        if !world.link_down(self.index) {
            let sp = out.setpoint;
            let req = SetpointRequest {
                position: Some(SetpointPosition::Global(
                    world.geodetic_of(&Vector3::from(sp.position_enu_m)),
                )),
                velocity_mps: Some(enu_to_ned(&Vector3::from(sp.velocity_enu_mps))),
                accel_mps2: None,
                vector_frame: VectorFrame::Ned,
                yaw: YawTarget::Heading(sp.yaw_ned_rad),
            };
            let _ = world.setpoint(self.index, &req);
        }
        self.last_output = Some(out.clone());
        Some(out)
    }

    /// The detector on this MAV's newest capture when it is due: own detections into the
    /// filter; returns the message to publish to the teammates.
    pub fn detect(&mut self, world: &World, capture: &Capture, occluded: bool, now_s: f64) -> Option<PersonDetections> {
        if now_s < self.next_detect_s {
            return None;
        }
        self.next_detect_s = now_s + DETECT_PERIOD_S;
        let k = world.intrinsics();
        let frame = aircap_companion::camera::CapturedFrame {
            stamp: capture.stamp,
            seq: capture.seq,
            width_px: k.width_px,
            height_px: k.height_px,
            encoding: ImageEncoding::Rgb8,
            data: Vec::new(), // the sim detector reads the truth box, not the pixels
            truth: None,
        };
        let job = self.perception.job_for(frame).ok()?;
        let truth = if occluded { None } else { truth_box(world, capture) };
        let crop = CropRect::full(k.width_px, k.height_px);
        let boxes = self.detector.detect_truth(truth.as_ref(), crop);
        let msg = PersonDetections {
            mav: self.mav,
            image_stamp: capture.stamp,
            image_seq: capture.seq,
            image_width_px: k.width_px,
            image_height_px: k.height_px,
            roi: crop.as_pixel_rect(),
            detections: boxes,
            camera_pose: job.camera_pose.to_wire(),
            detector: "sim".into(),
        };
        let (published, _) = self.perception.on_own_detections(msg);
        Some(published)
    }
}
