//! Reference paths in the world frame (the trajectory-following task's
//! context): geometry only, no task.

use nalgebra::{Point2, Vector2};

use crate::{Error, check_finite};

/// A reference path: a polyline of waypoints in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    waypoints_world: Vec<Point2<f64>>,
}

impl Trajectory {
    /// A path through these waypoints (at least two, all finite).
    pub fn new(waypoints_world: Vec<Point2<f64>>) -> Result<Self, Error> {
        if waypoints_world.len() < 2 {
            return Err(Error::TrajectoryTooShort {
                found: waypoints_world.len(),
            });
        }
        for p in &waypoints_world {
            check_finite("trajectory", "waypoint.x", p.x)?;
            check_finite("trajectory", "waypoint.y", p.y)?;
        }
        Ok(Self { waypoints_world })
    }

    /// The sinusoid `y = amplitude * sin(2 pi x / wavelength)` for
    /// `x in [0, length]`, sampled with `segments` straight pieces (at least 1).
    pub fn sinusoid(
        amplitude_m: f64,
        wavelength_m: f64,
        length_m: f64,
        segments: usize,
    ) -> Result<Self, Error> {
        let segments = segments.max(1);
        let points = (0..=segments)
            .map(|i| {
                let x = length_m * i as f64 / segments as f64;
                Point2::new(
                    x,
                    amplitude_m * (std::f64::consts::TAU * x / wavelength_m).sin(),
                )
            })
            .collect();
        Self::new(points)
    }

    /// The waypoints, in order.
    pub fn waypoints_world(&self) -> &[Point2<f64>] {
        &self.waypoints_world
    }

    /// Euclidean distance from `point` to the nearest point of the path, m.
    pub fn distance_to(&self, point: &Point2<f64>) -> f64 {
        self.waypoints_world
            .windows(2)
            .map(|w| distance_to_segment(point, &w[0], &w[1]))
            .fold(f64::INFINITY, f64::min)
    }

    /// The last waypoint.
    pub fn end(&self) -> Point2<f64> {
        // `new` guarantees at least two waypoints.
        self.waypoints_world[self.waypoints_world.len() - 1]
    }
}

fn distance_to_segment(p: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let ab: Vector2<f64> = b - a;
    let len_sq = ab.norm_squared();
    let t = if len_sq > 0.0 {
        ((p - a).dot(&ab) / len_sq).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}
