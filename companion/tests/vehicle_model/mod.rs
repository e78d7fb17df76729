//! The closed-loop tests' vehicle: a multicopter position controller (P on position, P on
//! velocity with feed-forward), the acceleration limited to the safety layer's, integrated
//! at the caller's step. Shared by `formation_closed_loop` and `safety_separation_flown`.

use aircap_companion::safety::Setpoint;

#[derive(Clone, Copy)]
pub struct Vehicle {
    pub p: [f64; 3],
    pub v: [f64; 3],
}

impl Vehicle {
    pub fn step(&mut self, sp: &Setpoint, max_accel: f64, dt: f64) {
        let mut a = [0, 1, 2].map(|i| {
            let v_cmd = sp.velocity_enu_mps[i] + 1.0 * (sp.position_enu_m[i] - self.p[i]);
            2.5 * (v_cmd - self.v[i])
        });
        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        if n > max_accel {
            a = a.map(|x| x * max_accel / n);
        }
        for ((p, v), a) in self.p.iter_mut().zip(self.v.iter_mut()).zip(a) {
            *p += dt * *v + 0.5 * dt * dt * a;
            *v += dt * a;
        }
    }
}
