//! The deterministic world core: a virtual clock in integer nanoseconds, vehicles with their
//! autopilots, wind, terrain, the person, camera triggers and scheduled faults.
//!
//! Lock-step: [`World::step`] advances one physics step. Nothing here reads a clock, does I/O
//! (except loading the body model and clips at construction) or uses a global RNG: the same
//! scenario and seed give byte-identical outputs.

pub mod cameras;
pub mod digest;
pub mod faults;
pub mod person;
pub mod rng;
pub mod terrain;
pub mod vehicle;
pub mod wind;

use std::path::Path;
use std::sync::Arc;

use aircap_body::BodyModel;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::{CameraMount, CameraPose, Quat, enu_to_ned, ned_to_enu};
use aircap_protocol::geodesy::{FleetOrigin, Geodetic};
use aircap_protocol::messages::{CameraCalibration, MavId, PersonTruth, VehicleTruth};
use aircap_protocol::time::Timestamp;
use nalgebra::Vector3;

use crate::scenario::Scenario;
use cameras::CameraClock;
use faults::FaultSchedule;
use person::{Person, PosedPerson};

use rng::{StreamRng, stream_rng, uniform};
use terrain::Terrain;
use vehicle::autopilot::{Autopilot, Command, CommandResult, GuidedSetpoint, SetpointRejection, StatusText, YawTarget};
use vehicle::battery::Battery;
use vehicle::controller::SpeedLimits;
use vehicle::dynamics::{AirframeLimits, BodyState};
use vehicle::sensors::{GpsSample, Sensors};
use vehicle::{AutopilotReport, Vehicle};
use wind::Wind;

/// A camera capture due in this step: pose the person with [`Capture::posed_person`] (the
/// mesh is only skinned when a frame is actually rendered) and render it with [`crate::render`].
#[derive(Clone)]
pub struct Capture {
    pub mav_index: usize,
    pub mav: MavId,
    pub seq: u64,
    pub stamp: Timestamp,
    /// True camera pose at capture.
    pub camera_pose: CameraPose,
    /// The person's SMPL-24 joints at capture, world ENU.
    pub person_joints_enu_m: Arc<Vec<Vector3<f64>>>,
    person: Arc<Person>,
    person_t_s: f64,
}

impl Capture {
    /// The person's skinned mesh at capture time.
    pub fn posed_person(&self) -> PosedPerson {
        self.person.posed(self.person_t_s, self.stamp.as_nanos())
    }
}

impl std::fmt::Debug for Capture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Capture")
            .field("mav", &self.mav)
            .field("seq", &self.seq)
            .field("stamp", &self.stamp)
            .finish()
    }
}

/// What happened in one step.
#[derive(Debug, Clone, Default)]
pub struct StepEvents {
    pub gps: Vec<(usize, GpsSample)>,
    pub captures: Vec<Capture>,
    pub texts: Vec<(usize, StatusText)>,
}

/// A setpoint position frame, as MAVLink names them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SetpointPosition {
    /// NED metres from the EKF origin (MAV_FRAME_LOCAL_NED).
    LocalNed(Vector3<f64>),
    /// NED metres from the current position (MAV_FRAME_LOCAL_OFFSET_NED).
    OffsetNed(Vector3<f64>),
    /// Forward/right/down metres from the current position, heading-aligned (MAV_FRAME_BODY_OFFSET_NED).
    BodyOffset(Vector3<f64>),
    /// Latitude/longitude and altitude above mean sea level (~ellipsoid here) (GLOBAL_INT).
    Global(Geodetic),
    /// Latitude/longitude and altitude above home (GLOBAL_RELATIVE_ALT_INT).
    GlobalRelativeAlt {
        lat_deg: f64,
        lon_deg: f64,
        alt_above_home_m: f64,
    },
}

/// Velocities and accelerations may be in the local NED frame or heading-aligned body axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VectorFrame {
    Ned,
    /// x forward, y right (horizontal, heading-aligned), z down.
    Body,
}

/// A decoded SET_POSITION_TARGET_* message (fields the `type_mask` ignores are `None`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointRequest {
    pub position: Option<SetpointPosition>,
    pub velocity_mps: Option<Vector3<f64>>,
    pub accel_mps2: Option<Vector3<f64>>,
    pub vector_frame: VectorFrame,
    pub yaw: YawTarget,
}

#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("invalid scenario: {0}")]
    Scenario(#[from] crate::scenario::ScenarioError),
}

/// Height of the reference point (GPS antenna / EKF point) above the ground when landed.
pub const LANDING_GEAR_M: f64 = 0.25;

pub struct World {
    scenario: Scenario,
    origin: FleetOrigin,
    start_ns: i64,
    now_ns: i64,
    step_ns: i64,
    vehicles: Vec<Vehicle>,
    ekf_frames: Vec<Option<FleetOrigin>>,
    cameras: Vec<CameraClock>,
    intrinsics: Intrinsics,
    wind: Wind,
    terrain: Terrain,
    faults: FaultSchedule,
    person: Arc<Person>,
    link_rngs: Vec<StreamRng>,
}

impl World {
    /// Builds the world; `workspace_dir` resolves relative paths (motion clips).
    pub fn new(scenario: &Scenario, body: BodyModel, workspace_dir: &Path) -> Result<World, WorldError> {
        scenario.validate()?;
        let s = scenario.clone();
        let origin = FleetOrigin::new(s.origin.geodetic());
        let terrain = Terrain::new(s.terrain);
        let start_ns = s.start_unix_ns;
        let step_ns = (s.vehicle.step_ms * 1e6).round() as i64;
        let v = s.vehicle;
        let limits = AirframeLimits {
            max_tilt_rad: v.max_tilt_deg.to_radians(),
            max_thrust_to_weight: v.max_thrust_to_weight,
            drag_per_s: v.drag_per_s,
        };
        let speed = SpeedLimits {
            horizontal_mps: v.max_speed_h_mps,
            up_mps: v.max_speed_up_mps,
            down_mps: v.max_speed_down_mps,
            max_tilt_rad: limits.max_tilt_rad,
        };
        let c = s.camera;
        let mount = CameraMount::pitched(c.pitch_down_deg.to_radians(), 0.0, c.offset_frd_m);
        let mut vehicles = Vec::new();
        let mut cameras = Vec::new();
        let mut link_rngs = Vec::new();
        for m in &s.mavs {
            let idx = m.id as u64;
            let [x, y] = m.start_enu_m;
            let truth = BodyState::resting(
                Vector3::new(x, y, terrain.height_m(x, y) + LANDING_GEAR_M),
                m.yaw_deg.to_radians(),
            );
            // Autopilots boot a little apart, like real ones powered up by hand.
            let mut boot_rng = stream_rng(s.seed, "boot", idx);
            let boot_ns = start_ns - (uniform(&mut boot_rng) * 2e9) as i64;
            let sensors = Sensors::new(
                s.gps,
                boot_ns,
                stream_rng(s.seed, "gps", idx),
                stream_rng(s.seed, "ekf", idx),
                stream_rng(s.seed, "attitude", idx),
            );
            vehicles.push(Vehicle::new(
                MavId(m.id),
                truth,
                sensors,
                Battery::new(v.battery_capacity_mah),
                Autopilot::new(speed).with_personality(m.autopilot),
                limits,
                mount,
                boot_ns,
            ));
            cameras.push(CameraClock::new(
                c.rate_hz,
                c.jitter_ms,
                start_ns,
                stream_rng(s.seed, "camera", idx),
            ));
            link_rngs.push(stream_rng(s.seed, "link", idx));
        }
        let intrinsics = Intrinsics::from_hfov(c.width_px, c.height_px, c.hfov_deg.to_radians());
        let wind = Wind::new(s.wind, stream_rng(s.seed, "wind", 0));
        let person = Arc::new(Person::new(
            &s.person,
            terrain,
            body,
            &mut stream_rng(s.seed, "person", 0),
            workspace_dir,
        ));
        Ok(World {
            ekf_frames: vec![None; vehicles.len()],
            faults: FaultSchedule::new(s.faults.clone()),
            scenario: s,
            origin,
            start_ns,
            now_ns: start_ns,
            step_ns,
            vehicles,
            cameras,
            intrinsics,
            wind,
            terrain,
            person,
            link_rngs,
        })
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }
    pub fn origin(&self) -> &FleetOrigin {
        &self.origin
    }
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }
    pub fn person(&self) -> &Person {
        &self.person
    }
    pub fn now(&self) -> Timestamp {
        Timestamp::from_nanos(self.now_ns)
    }
    /// Simulated seconds since the start.
    pub fn elapsed_s(&self) -> f64 {
        (self.now_ns - self.start_ns) as f64 * 1e-9
    }
    pub fn step_s(&self) -> f64 {
        self.step_ns as f64 * 1e-9
    }
    pub fn num_mavs(&self) -> usize {
        self.vehicles.len()
    }
    pub fn mav_id(&self, i: usize) -> MavId {
        self.vehicles[i].id
    }
    pub fn index_of(&self, mav: MavId) -> Option<usize> {
        self.vehicles.iter().position(|v| v.id == mav)
    }
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// One physics step.
    pub fn step(&mut self) -> StepEvents {
        let dt = self.step_s();
        self.now_ns += self.step_ns;
        let t = self.elapsed_s();
        self.wind.step(dt);
        let wind = self.wind.velocity_enu_mps() + self.faults.gust_enu_mps(t);
        let mut ev = StepEvents::default();
        for (i, v) in self.vehicles.iter_mut().enumerate() {
            let id = v.id.0;
            let p = v.truth.position_enu_m;
            let ground = self.terrain.height_m(p.x, p.y) + LANDING_GEAR_M;
            let glitch = self.faults.gps_glitch_enu_m(id, t);
            if let Some(g) = v.step(
                self.now_ns,
                dt,
                &wind,
                ground,
                self.faults.gps_lost(id, t),
                &glitch,
                self.faults.vehicle_failed(id, t),
            ) {
                ev.gps.push((i, g));
            }
            ev.texts.extend(v.drain_texts().into_iter().map(|s| (i, s)));
        }
        let mut joints: Option<Arc<Vec<Vector3<f64>>>> = None;
        let now_ns = self.now_ns;
        for (i, cam) in self.cameras.iter_mut().enumerate() {
            if let Some(seq) = cam.poll(now_ns) {
                let person_joints_enu_m = joints
                    .get_or_insert_with(|| Arc::new(self.person.joints_enu_m(t)))
                    .clone();
                let v = &self.vehicles[i];
                let camera_pose = v
                    .camera_mount
                    .camera_pose(&v.truth.position_enu_m, &v.truth.enu_from_frd());
                let stamp = Timestamp::from_nanos(now_ns);
                ev.captures.push(Capture {
                    mav_index: i,
                    mav: v.id,
                    seq,
                    stamp,
                    camera_pose,
                    person_joints_enu_m,
                    person: self.person.clone(),
                    person_t_s: t,
                });
            }
        }
        ev
    }

    /// Steps until at least `dt_s` more simulated time has passed; events are concatenated.
    pub fn advance(&mut self, dt_s: f64) -> StepEvents {
        let end = self.now_ns + (dt_s * 1e9).round() as i64;
        let mut all = StepEvents::default();
        while self.now_ns < end {
            let ev = self.step();
            all.gps.extend(ev.gps);
            all.captures.extend(ev.captures);
            all.texts.extend(ev.texts);
        }
        all
    }

    pub fn command(&mut self, i: usize, cmd: Command) -> CommandResult {
        let now = self.now_ns;
        self.vehicles[i].command(now, cmd)
    }

    /// Drains status texts produced outside a step (by commands).
    pub fn drain_texts(&mut self, i: usize) -> Vec<StatusText> {
        self.vehicles[i].drain_texts()
    }

    fn ekf_frame(&mut self, i: usize) -> Option<FleetOrigin> {
        if self.ekf_frames[i].is_none() {
            let o = self.vehicles[i].autopilot.ekf_origin_enu_m?;
            self.ekf_frames[i] = Some(FleetOrigin::new(self.origin.enu_to_geodetic(&o)));
        }
        self.ekf_frames[i]
    }

    /// The EKF origin of MAV `i` (what GPS_GLOBAL_ORIGIN would report).
    pub fn ekf_origin(&mut self, i: usize) -> Option<Geodetic> {
        self.ekf_frame(i).map(|f| f.origin)
    }

    pub fn home_geodetic(&self, i: usize) -> Option<Geodetic> {
        self.vehicles[i]
            .autopilot
            .home_enu_m
            .map(|h| self.origin.enu_to_geodetic(&h))
    }

    /// World ENU → the autopilot's local NED (relative to its EKF origin).
    pub fn local_ned_of(&mut self, i: usize, p_enu_m: &Vector3<f64>) -> Option<Vector3<f64>> {
        let f = self.ekf_frame(i)?;
        Some(f.geodetic_to_ned(&self.origin.enu_to_geodetic(p_enu_m)))
    }

    pub fn geodetic_of(&self, p_enu_m: &Vector3<f64>) -> Geodetic {
        self.origin.enu_to_geodetic(p_enu_m)
    }

    /// Applies a GUIDED setpoint, converting its frames into the world frame.
    pub fn setpoint(&mut self, i: usize, req: &SetpointRequest) -> Result<(), SetpointRejection> {
        let est = self.vehicles[i].estimate();
        let yaw = est.yaw_rad;
        let (s, c) = yaw.sin_cos();
        // Heading-aligned body axes (forward, right, down) → NED.
        let body_to_ned = |v: &Vector3<f64>| Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z);
        let position_enu_m = match req.position {
            None => None,
            Some(SetpointPosition::LocalNed(ned)) => {
                let f = self.ekf_frame(i).ok_or(SetpointRejection::NotFlying)?;
                Some(self.origin.geodetic_to_enu(&f.ned_to_geodetic(&ned)))
            }
            Some(SetpointPosition::OffsetNed(d)) => Some(est.position_enu_m + ned_to_enu(&d)),
            Some(SetpointPosition::BodyOffset(d)) => Some(est.position_enu_m + ned_to_enu(&body_to_ned(&d))),
            Some(SetpointPosition::Global(g)) => Some(self.origin.geodetic_to_enu(&g)),
            Some(SetpointPosition::GlobalRelativeAlt {
                lat_deg,
                lon_deg,
                alt_above_home_m,
            }) => {
                let home = self.home_geodetic(i).ok_or(SetpointRejection::NotFlying)?;
                Some(
                    self.origin
                        .geodetic_to_enu(&Geodetic::new(lat_deg, lon_deg, home.alt_m + alt_above_home_m)),
                )
            }
        };
        let vec = |v: &Vector3<f64>| match req.vector_frame {
            VectorFrame::Ned => ned_to_enu(v),
            VectorFrame::Body => ned_to_enu(&body_to_ned(v)),
        };
        let sp = GuidedSetpoint {
            position_enu_m,
            velocity_enu_mps: req.velocity_mps.as_ref().map(vec),
            accel_enu_mps2: req.accel_mps2.as_ref().map(vec),
            yaw: req.yaw,
        };
        let now = self.now_ns;
        self.vehicles[i].setpoint(now, sp)
    }

    pub fn report(&self, i: usize) -> AutopilotReport {
        self.vehicles[i].report(self.now_ns)
    }

    pub fn vehicle_truth(&self, i: usize) -> VehicleTruth {
        let v = &self.vehicles[i];
        VehicleTruth {
            mav: v.id,
            stamp: self.now(),
            position_enu_m: v.truth.position_enu_m.into(),
            velocity_enu_mps: v.truth.velocity_enu_mps.into(),
            attitude: Quat::from_rot(&v.truth.enu_from_frd()),
        }
    }

    pub fn truth_state(&self, i: usize) -> &BodyState {
        &self.vehicles[i].truth
    }

    pub fn person_truth(&self) -> PersonTruth {
        self.person.posed(self.elapsed_s(), self.now_ns).truth
    }

    pub fn camera_calibration(&self, i: usize) -> CameraCalibration {
        CameraCalibration {
            mav: self.vehicles[i].id,
            camera: "hil".into(),
            intrinsics: self.intrinsics,
            mount: self.vehicles[i].camera_mount,
        }
    }

    /// Whether the MAVLink link of MAV `i` is cut now (link-drop fault).
    pub fn link_down(&self, i: usize) -> bool {
        self.faults.link_down(self.vehicles[i].id.0, self.elapsed_s())
    }

    /// Draw whether one packet of MAV `i` is lost now (packet-loss fault). Uses the MAV's own
    /// link stream, so it never perturbs the sensor streams.
    pub fn drop_packet(&mut self, i: usize) -> bool {
        let p = self
            .faults
            .packet_loss_probability(self.vehicles[i].id.0, self.elapsed_s());
        p > 0.0 && uniform(&mut self.link_rngs[i]) < p
    }

    /// NED velocity of an ENU vector (for telemetry).
    pub fn ned(v_enu: &Vector3<f64>) -> Vector3<f64> {
        enu_to_ned(v_enu)
    }
}

#[cfg(test)]
mod tests;
