//! A hobby servo as the physics sees it: pulse width in, joint angle out.
//!
//! The input is Robix position units only. The output angle follows the
//! servo's hidden true map (offset, scale and a cubic non-linearity), limited
//! by the motor's top speed and acceleration, with the servo's own dead band
//! and the gear train's backlash between motor and output shaft. Nothing in
//! here is visible to robot control: telemetry is the commanded units only.

use crate::scene;

/// State of one simulated servo.
#[derive(Debug, Clone)]
pub struct ServoModel {
    map: scene::TrueMap,
    /// Top speed, °/s.
    max_speed_deg_s: f64,
    /// Acceleration limit, °/s².
    accel_deg_s2: f64,
    /// Half the dead band, in degrees of motor angle.
    half_deadband_deg: f64,
    /// Half the backlash, degrees.
    half_backlash_deg: f64,
    /// Commanded position, units (what the controller sends).
    commanded_units: f64,
    motor_deg: f64,
    motor_speed_deg_s: f64,
    output_deg: f64,
}

impl ServoModel {
    /// A servo resting at `units`, its gear train centred.
    pub fn new(spec: &scene::Servo, units: f64) -> ServoModel {
        let angle = spec.true_map.angle_deg(units);
        ServoModel {
            map: spec.true_map,
            max_speed_deg_s: 60.0 / spec.max_speed_s_per_60deg,
            accel_deg_s2: spec.accel_deg_s2,
            half_deadband_deg: 0.5 * spec.deadband_units * spec.true_map.scale_deg_per_unit.abs(),
            half_backlash_deg: 0.5 * spec.backlash_deg,
            commanded_units: units,
            motor_deg: angle,
            motor_speed_deg_s: 0.0,
            output_deg: angle,
        }
    }

    /// Sets the pulse width the controller sends, in units.
    pub fn command(&mut self, units: f64) {
        self.commanded_units = units;
    }

    /// The last commanded position, units (the only telemetry a controller has).
    pub fn commanded_units(&self) -> f64 {
        self.commanded_units
    }

    /// True output-shaft angle, degrees. Ground truth: for the sim and instruments only.
    pub fn output_deg(&self) -> f64 {
        self.output_deg
    }

    /// True motor angle before the gear backlash, degrees.
    pub fn motor_deg(&self) -> f64 {
        self.motor_deg
    }

    /// Whether the motor is turning.
    pub fn is_moving(&self) -> bool {
        self.motor_speed_deg_s != 0.0
    }

    /// Advances the servo by `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        let target = self.map.angle_deg(self.commanded_units);
        let error = target - self.motor_deg;
        let dv = self.accel_deg_s2 * dt;
        let desired = if error.abs() > self.half_deadband_deg + 1e-9 {
            // Brake so as to stop at the edge of the dead band.
            let room = error.abs() - self.half_deadband_deg;
            let v = (2.0 * self.accel_deg_s2 * room)
                .sqrt()
                .min(self.max_speed_deg_s);
            v.min(room / dt) * error.signum()
        } else {
            0.0
        };
        let v = self.motor_speed_deg_s;
        self.motor_speed_deg_s = if desired > v {
            (v + dv).min(desired)
        } else {
            (v - dv).max(desired)
        };
        if self.motor_speed_deg_s.abs() < 1e-9 {
            self.motor_speed_deg_s = 0.0;
        }
        self.motor_deg += self.motor_speed_deg_s * dt;
        // The output shaft is dragged only once the gear play is taken up.
        if self.motor_deg > self.output_deg + self.half_backlash_deg {
            self.output_deg = self.motor_deg - self.half_backlash_deg;
        } else if self.motor_deg < self.output_deg - self.half_backlash_deg {
            self.output_deg = self.motor_deg + self.half_backlash_deg;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> scene::Servo {
        scene::Scene::default_scene().arm.servos[0].clone()
    }

    fn run(s: &mut ServoModel, seconds: f64) {
        for _ in 0..(seconds / 0.001) as usize {
            s.step(0.001);
        }
    }

    #[test]
    fn step_response_ends_within_the_deadband() {
        let sp = spec();
        let mut s = ServoModel::new(&sp, 0.0);
        s.command(700.0);
        run(&mut s, 1.0);
        let target = sp.true_map.angle_deg(700.0);
        let band = sp.deadband_units * sp.true_map.scale_deg_per_unit;
        assert!((s.motor_deg() - target).abs() <= band / 2.0 + 1e-9);
        assert!(!s.is_moving());
    }

    #[test]
    fn speed_limit_is_respected() {
        let sp = spec();
        let mut s = ServoModel::new(&sp, -1400.0);
        s.command(1400.0);
        let mut last = s.output_deg();
        let vmax = 60.0 / sp.max_speed_s_per_60deg;
        for _ in 0..2000 {
            s.step(0.001);
            let v = (s.output_deg() - last) / 0.001;
            assert!(v <= vmax * 1.0001, "{v} > {vmax}");
            last = s.output_deg();
        }
    }

    #[test]
    fn reversal_lags_by_the_backlash() {
        let sp = spec();
        let mut s = ServoModel::new(&sp, 0.0);
        s.command(500.0);
        run(&mut s, 1.0);
        let out_fwd = s.output_deg();
        let motor_fwd = s.motor_deg();
        // Reverse: the motor must turn through the backlash before the output moves.
        s.command(-500.0);
        let mut lag = None;
        for _ in 0..2000 {
            s.step(0.0005);
            if s.output_deg() < out_fwd - 1e-9 {
                lag = Some(motor_fwd - s.motor_deg());
                break;
            }
        }
        let lag = lag.expect("output moved");
        assert!(
            (lag - sp.backlash_deg).abs() <= 0.1 * sp.backlash_deg,
            "lag {lag}"
        );
    }
}
