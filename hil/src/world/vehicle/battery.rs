//! A 4S LiPo pack: current from thrust, consumed charge, voltage with sag.

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    pub capacity_mah: f64,
    pub consumed_mah: f64,
    pub current_a: f64,
}

const CELLS: f64 = 4.0;
const HOVER_CURRENT_A: f64 = 18.0;
const ARMED_IDLE_CURRENT_A: f64 = 2.0;
const AVIONICS_CURRENT_A: f64 = 0.4;
const INTERNAL_RESISTANCE_OHM: f64 = 0.015;

impl Battery {
    pub fn new(capacity_mah: f64) -> Self {
        Battery {
            capacity_mah,
            consumed_mah: 0.0,
            current_a: AVIONICS_CURRENT_A,
        }
    }

    pub fn step(&mut self, armed: bool, thrust_to_weight: f64, dt_s: f64) {
        self.current_a = AVIONICS_CURRENT_A
            + if armed {
                ARMED_IDLE_CURRENT_A + HOVER_CURRENT_A * thrust_to_weight.max(0.0).powf(1.5)
            } else {
                0.0
            };
        self.consumed_mah += self.current_a * dt_s / 3.6;
    }

    pub fn remaining_frac(&self) -> f64 {
        (1.0 - self.consumed_mah / self.capacity_mah).clamp(0.0, 1.0)
    }

    /// Pack voltage: a simple open-circuit curve (3.3 V … 4.2 V per cell) minus the sag.
    pub fn voltage_v(&self) -> f64 {
        let r = self.remaining_frac();
        let ocv_cell = 3.3 + 0.9 * r.powf(0.8);
        (CELLS * ocv_cell - INTERNAL_RESISTANCE_OHM * self.current_a).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_drains_a_5ah_pack_in_a_quarter_hour() {
        let mut b = Battery::new(5000.0);
        let full = b.voltage_v();
        for _ in 0..600 {
            b.step(true, 1.0, 1.0);
        }
        // 10 min of hover at ~20 A uses ~3.4 Ah.
        assert!((0.25..0.45).contains(&b.remaining_frac()), "{}", b.remaining_frac());
        assert!(b.voltage_v() < full);
        let mut idle = Battery::new(5000.0);
        idle.step(false, 0.0, 60.0);
        assert!(idle.remaining_frac() > 0.99);
    }
}
