//! Odometry from the integrated fore/aft displacement and yaw (0x404).
//!
//! The integrators are 32-bit and wrap; deltas are taken with wrapping
//! arithmetic so a wrap is an ordinary small step.

use serde::{Deserialize, Serialize};

use crate::profile::RobotProfile;
use crate::status::Displacement;

/// A planar pose: position (m) and heading (rad) of the robot in the odometry
/// frame (`odom_from_robot`). The heading is continuous (not wrapped), so a
/// robot that spun twice reports about 4 pi.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// x (m).
    pub x_m: f64,
    /// y (m).
    pub y_m: f64,
    /// Heading (rad), counter-clockwise from +x.
    pub theta_rad: f64,
}

/// Integrates 0x404 integrator readings into a pose.
#[derive(Debug, Clone, Default)]
pub struct Odometry {
    last_counts: Option<(i32, i32)>,
    pose: Pose2,
    distance_m: f64,
}

impl Odometry {
    /// Odometry starting at `initial` when the first reading arrives.
    pub fn new(initial: Pose2) -> Self {
        Self {
            last_counts: None,
            pose: initial,
            distance_m: 0.0,
        }
    }

    /// The current pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Total path length travelled (m, signed sum of steps).
    pub fn distance_m(&self) -> f64 {
        self.distance_m
    }

    /// Forgets the last reading (after an integrator reset), keeping the pose.
    pub fn rebase(&mut self) {
        self.last_counts = None;
    }

    /// Advances with one reading. The first reading only sets the reference.
    /// Returns the step (forward m, yaw rad) taken.
    pub fn update(&mut self, reading: &Displacement, profile: &RobotProfile) -> (f64, f64) {
        let counts = (reading.fore_aft_counts, reading.yaw_counts);
        let Some((last_fa, last_yaw)) = self.last_counts.replace(counts) else {
            return (0.0, 0.0);
        };
        let ds_m = f64::from(counts.0.wrapping_sub(last_fa)) / profile.displacement_counts_per_m;
        let dtheta_rad = profile.yaw_sign * f64::from(counts.1.wrapping_sub(last_yaw))
            / profile.yaw_counts_per_rev
            * std::f64::consts::TAU;
        // Midpoint heading: exact for constant-curvature steps to second order.
        let mid = self.pose.theta_rad + 0.5 * dtheta_rad;
        self.pose.x_m += ds_m * mid.cos();
        self.pose.y_m += ds_m * mid.sin();
        self.pose.theta_rad += dtheta_rad;
        self.distance_m += ds_m;
        (ds_m, dtheta_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(fa: i32, yaw: i32) -> Displacement {
        Displacement {
            fore_aft_counts: fa,
            yaw_counts: yaw,
            fore_aft_m: 0.0,
            yaw_rad: 0.0,
        }
    }

    #[test]
    fn straight_line_across_integrator_wrap() {
        let p = RobotProfile::rmp200();
        let mut odo = Odometry::new(Pose2::default());
        let start = i32::MAX - 10_000;
        for k in 0..=4 {
            odo.update(&reading(start.wrapping_add(k * 8_303), 0), &p);
        }
        // 4 steps of 8303 counts = 33212 counts, about 1 m, across the wrap.
        let pose = odo.pose();
        assert!((pose.x_m - 33212.0 / 33215.0).abs() < 1e-9, "{pose:?}");
        assert!(pose.y_m.abs() < 1e-12 && pose.theta_rad == 0.0);
    }

    #[test]
    fn quarter_turn_in_place_wraps_yaw() {
        let p = RobotProfile::rmp200();
        let mut odo = Odometry::new(Pose2::default());
        odo.update(&reading(0, i32::MIN + 5), &p);
        odo.update(&reading(0, (i32::MIN + 5).wrapping_sub(112644 / 4)), &p);
        assert!((odo.pose().theta_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-4);
    }

    #[test]
    fn arc_closes_a_circle() {
        // 100 equal steps around a full circle of radius 1 m.
        let p = RobotProfile::rmp200();
        let mut odo = Odometry::new(Pose2::default());
        let n = 100;
        let step_fa = (std::f64::consts::TAU / f64::from(n) * p.displacement_counts_per_m) as i32;
        let step_yaw = (p.yaw_counts_per_rev / f64::from(n)) as i32;
        for k in 0..=n {
            odo.update(&reading(k * step_fa, k * step_yaw), &p);
        }
        let pose = odo.pose();
        assert!(pose.x_m.abs() < 0.01 && pose.y_m.abs() < 0.01, "{pose:?}");
    }
}
