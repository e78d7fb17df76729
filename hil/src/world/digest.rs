//! A SHA-256 digest over everything the world's sensors output (GPS fixes, autopilot reports,
//! camera captures with their true poses, person truth): equal digests mean identical streams.

use sha2::{Digest, Sha256};

use super::StepEvents;
use super::vehicle::AutopilotReport;

#[derive(Clone, Default)]
pub struct SensorDigest {
    h: Sha256,
    pub items: u64,
}

impl SensorDigest {
    fn f(&mut self, x: f64) {
        self.h.update(x.to_bits().to_le_bytes());
    }
    fn i(&mut self, x: i64) {
        self.h.update(x.to_le_bytes());
    }

    pub fn events(&mut self, ev: &StepEvents) {
        for (i, g) in &ev.gps {
            self.items += 1;
            self.i(*i as i64);
            self.i(g.stamp_ns);
            for k in 0..3 {
                self.f(g.position_enu_m[k]);
                self.f(g.velocity_enu_mps[k]);
            }
            self.i(g.fix_3d as i64);
        }
        for c in &ev.captures {
            self.items += 1;
            self.i(c.mav_index as i64);
            self.i(c.seq as i64);
            self.i(c.stamp.as_nanos());
            for k in 0..3 {
                self.f(c.camera_pose.position_enu_m[k]);
            }
            let q = c.camera_pose.enu_from_optical.quaternion();
            for x in [q.w, q.i, q.j, q.k] {
                self.f(x);
            }
            for j in c.person_joints_enu_m.iter() {
                for k in 0..3 {
                    self.f(j[k]);
                }
            }
        }
        for (i, t) in &ev.texts {
            self.items += 1;
            self.i(*i as i64);
            self.h.update(t.text.as_bytes());
        }
    }

    pub fn report(&mut self, r: &AutopilotReport) {
        self.items += 1;
        self.i(r.stamp_ns);
        let e = &r.estimate;
        for k in 0..3 {
            self.f(e.position_enu_m[k]);
            self.f(e.velocity_enu_mps[k]);
        }
        for x in [
            e.roll_rad,
            e.pitch_rad,
            e.yaw_rad,
            r.battery_voltage_v,
            r.battery_remaining_frac,
        ] {
            self.f(x);
        }
        self.i(r.mode.custom_mode() as i64);
        self.i(r.armed as i64);
    }

    pub fn bytes(&mut self, b: &[u8]) {
        self.items += 1;
        self.h.update(b);
    }

    pub fn hex(&self) -> String {
        hex::encode(self.h.clone().finalize())
    }
}
