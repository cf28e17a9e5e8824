//! Reference paths in the world frame (the trajectory-following task's
//! context): geometry only, no task. [`Trajectory::study_sinusoid`] is the
//! target path of the thesis's A-OPI trajectory-following study (5.2).

use nalgebra::{Point2, Vector2};

use crate::{Error, check_finite};

/// A reference path: a polyline of waypoints in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    waypoints_world: Vec<Point2<f64>>,
}

impl Trajectory {
    /// Amplitude of the study's sinusoid, m. The thesis gives no dimension
    /// of its sinusoid (its figures 5.3, 5.5 and 5.6 are not in the text):
    /// chosen here. One period ([`Self::STUDY_WAVELENGTH_M`] equal to
    /// [`Self::STUDY_LENGTH_M`]), because the demonstration made point turns
    /// "at the two points of greatest curvature" (thesis line 1114): one
    /// crest and one trough. The size keeps the path inside a room like the
    /// one of the same chapter's positioning study, whose goals span y in
    /// [-1.9, 2.1] m and reach x = 2.4 m (line 1172): 4 m along x, +-1 m
    /// across.
    pub const STUDY_AMPLITUDE_M: f64 = 1.0;
    /// Wavelength of the study's sinusoid, m (a choice: see
    /// [`Self::STUDY_AMPLITUDE_M`]).
    pub const STUDY_WAVELENGTH_M: f64 = 4.0;
    /// Length of the study's sinusoid along x, m: one period (a choice: see
    /// [`Self::STUDY_AMPLITUDE_M`]).
    pub const STUDY_LENGTH_M: f64 = 4.0;
    /// Straight pieces the study's sinusoid is sampled with: 1 cm along x,
    /// so the polyline stays within `dx^2 * kappa_max / 8` = 3.1e-5 m of
    /// the curve (`kappa_max = A (2 pi / lambda)^2` = 2.47 /m), far below
    /// any distance a precision figure resolves.
    pub const STUDY_SEGMENTS: usize = 400;

    /// The study's target path: `y = 1.0 m * sin(2 pi x / 4.0 m)` for
    /// `x in [0, 4.0] m`, starting at the origin, where each episode starts
    /// the robot (heading along +x). Dimensions are a choice (the thesis
    /// gives none): [`Self::STUDY_AMPLITUDE_M`].
    pub fn study_sinusoid() -> Self {
        let segments = Self::STUDY_SEGMENTS;
        let points = (0..=segments)
            .map(|i| {
                let x = Self::STUDY_LENGTH_M * i as f64 / segments as f64;
                Point2::new(x, Self::study_sinusoid_y_m(x))
            })
            .collect();
        // Finite by construction and at least two points.
        Self {
            waypoints_world: points,
        }
    }

    /// `y` of the study's sinusoid at `x_m` (the analytic curve).
    pub fn study_sinusoid_y_m(x_m: f64) -> f64 {
        Self::STUDY_AMPLITUDE_M * (std::f64::consts::TAU * x_m / Self::STUDY_WAVELENGTH_M).sin()
    }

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

    /// A path through `(x_m, y_m)` pairs, as [`Self::new`] checks them (for
    /// callers that do not use nalgebra).
    pub fn from_xy_m(points: &[(f64, f64)]) -> Result<Self, Error> {
        Self::new(points.iter().map(|&(x, y)| Point2::new(x, y)).collect())
    }

    /// The waypoints as text, as logs carry a path (the simulator's
    /// `sim.trajectory` metadata key, the dataset manifest): `x,y` pairs
    /// (m, shortest round-trip decimal) joined by `;`.
    /// [`Self::from_waypoints_text`] gives the same path back, bit for bit.
    pub fn waypoints_text(&self) -> String {
        let mut s = String::new();
        for (i, p) in self.waypoints_world.iter().enumerate() {
            if i > 0 {
                s.push(';');
            }
            s.push_str(&format!("{},{}", p.x, p.y));
        }
        s
    }

    /// The path a [`Self::waypoints_text`] names. Refuses a malformed
    /// pair, a non-finite coordinate and fewer than two waypoints, naming
    /// the pair.
    pub fn from_waypoints_text(text: &str) -> Result<Self, Error> {
        let bad = |pair: usize, reason: String| Error::WaypointsText { pair, reason };
        let mut points = Vec::new();
        for (i, item) in text.split(';').enumerate() {
            let Some((x, y)) = item.split_once(',') else {
                return Err(bad(i, format!("`{item}` is not `x,y`")));
            };
            let num = |w: &str| match w.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(bad(i, format!("`{w}` is not a finite number"))),
            };
            points.push((num(x)?, num(y)?));
        }
        Self::from_xy_m(&points).map_err(|e| bad(0, e.to_string()))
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

    /// Heading of the path at its end (of the last non-degenerate piece),
    /// rad in (-pi, pi]; 0 if every piece has zero length.
    pub fn end_heading_rad(&self) -> f64 {
        self.waypoints_world
            .windows(2)
            .rev()
            .map(|w| w[1] - w[0])
            .find(|d| d.norm_squared() > 0.0)
            .map_or(0.0, |d| d.y.atan2(d.x))
    }

    /// Length of the polyline, m.
    pub fn length_m(&self) -> f64 {
        self.waypoints_world
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .sum()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_study_sinusoid_is_one_period_from_the_origin() {
        let t = Trajectory::study_sinusoid();
        let w = t.waypoints_world();
        assert_eq!(w.len(), Trajectory::STUDY_SEGMENTS + 1);
        assert_eq!(w[0], Point2::new(0.0, 0.0));
        assert!((t.end() - Point2::new(4.0, 0.0)).norm() < 1e-12);
        // Crest at x = 1 m, trough at x = 3 m.
        let ymax = w.iter().map(|p| p.y).fold(f64::MIN, f64::max);
        let ymin = w.iter().map(|p| p.y).fold(f64::MAX, f64::min);
        assert!((ymax - 1.0).abs() < 1e-12 && (ymin + 1.0).abs() < 1e-12);
        assert!((Trajectory::study_sinusoid_y_m(1.0) - 1.0).abs() < 1e-12);
        // The curve between the samples is within the documented bound.
        for i in 0..4000 {
            let x = i as f64 * 0.001 + 0.0005;
            let p = Point2::new(x, Trajectory::study_sinusoid_y_m(x));
            assert!(t.distance_to(&p) < 3.2e-5, "x = {x}: {}", t.distance_to(&p));
        }
        // Ends climbing at the slope 2 pi A / lambda.
        let slope = std::f64::consts::TAU * 1.0 / 4.0;
        assert!((t.end_heading_rad() - slope.atan()).abs() < 1e-3);
        // About 5.9 m of arc.
        assert!((5.8..6.0).contains(&t.length_m()), "{}", t.length_m());
        // From pairs: the same path; too short and non-finite refused.
        let pairs: Vec<(f64, f64)> = w.iter().map(|p| (p.x, p.y)).collect();
        assert_eq!(Trajectory::from_xy_m(&pairs).as_ref(), Ok(&t));
        assert!(matches!(
            Trajectory::from_xy_m(&[(0.0, 0.0)]),
            Err(Error::TrajectoryTooShort { found: 1 })
        ));
        assert!(matches!(
            Trajectory::from_xy_m(&[(0.0, 0.0), (f64::INFINITY, 1.0)]),
            Err(Error::NonFinite { .. })
        ));
        // The general constructor gives the same path.
        assert_eq!(Trajectory::sinusoid(1.0, 4.0, 4.0, 400).ok(), Some(t));
    }
}
