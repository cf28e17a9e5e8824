//! Tracks as data: the racetracks of the scaffolding and weighting studies
//! (thesis 6.2 and 7.2, ALGORITHMS 10.4 and 10.5) and any other a user
//! draws or generates.
//!
//! A track is a file (`tracks/*.toml`, schema `schemas/track.schema.json`):
//! a centreline polyline in the world frame, open (a start and a finish
//! line) or closed (a loop), and a width. [`Track::parse`] reads one and
//! refuses, with the file, the line or the point and the reason, a file
//! that is malformed, whose centreline folds or crosses itself, whose
//! surface overlaps itself, or that is narrower than the robot
//! ([`Track::check_robot`]). A parsed track answers the questions a world,
//! a review page and an evaluation ask: its length, its two borders, where
//! along it and how far off its centreline a point is
//! ([`Track::project`]), and whether a robot of a given radius there is
//! still on it. [`sensors`] adds what a simulated robot there senses: the
//! range along a ray to the nearest border, and the border points a
//! forward camera sees.
//!
//! [`mod@generate`] draws a new open track from a seed (the same seed and
//! options give the same file); [`shipped`] holds the two tracks the
//! studies use, built by committed code and written to `tracks/`.
//!
//! Pure: no I/O (callers read the file and pass its text), no clock, no
//! thread, no unseeded randomness, no panic on input.

#![forbid(unsafe_code)]

mod file;
pub mod generate;
pub mod schema;
pub mod sensors;
pub mod shipped;

pub use file::TRACK_FILE_VERSION;
pub use generate::{GenerateOptions, generate};
pub use sensors::{Border, BorderSamples, RangeHit, THESIS_CAMERA_FOV_RAD, THESIS_CAMERA_RANGE_M};

/// The robot radius of the thesis's racetrack (line 1426 of
/// shared/reference/thesis.txt: "the track width (1.5m) is shrunk by moving
/// each border towards the centerline by an amount equal to the radius of
/// the robot (0.3m)"), m.
pub const THESIS_ROBOT_RADIUS_M: f64 = 0.3;

/// The most centreline points a track file may hold.
pub const MAX_POINTS: usize = 100_000;

/// The largest coordinate and width a track may have, m (1,000 km: every
/// length and distance computed from a track stays finite).
pub const MAX_COORDINATE_M: f64 = 1.0e6;

/// What is wrong with a track.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The file is not a track file (TOML syntax, a missing or unknown
    /// key, a value of the wrong type).
    #[error("{file}:{line}: {message}")]
    Malformed {
        /// The file as the caller named it.
        file: String,
        /// 1-based line of the error (0 when unknown).
        line: usize,
        /// The parser's message.
        message: String,
    },
    /// The file parses but describes no valid track.
    #[error("{file}: {reason}")]
    Invalid {
        /// The file as the caller named it.
        file: String,
        /// Why, naming the point or segment.
        reason: String,
    },
}

/// A point in the world frame, m.
pub type Point = [f64; 2];

/// A track: a centreline and a width.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    name: String,
    title: String,
    closed: bool,
    width_m: f64,
    centreline_m: Vec<Point>,
    /// Arc length at each centreline point, m (`cumulative_m[0] = 0`).
    cumulative_m: Vec<f64>,
}

/// Where a point is relative to a track's centreline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length along the centreline of the nearest centreline point, m.
    pub progress_m: f64,
    /// Signed distance from the centreline, m: positive on the left (seen
    /// driving from start to finish), negative on the right.
    pub lateral_m: f64,
    /// Index of the centreline segment the nearest point lies on.
    pub segment: usize,
}

impl Track {
    /// A track from its parts, checked as a file is (`file` names it in
    /// errors).
    pub fn new(
        file: &str,
        name: &str,
        title: &str,
        closed: bool,
        width_m: f64,
        centreline_m: Vec<Point>,
    ) -> Result<Self, Error> {
        let invalid = |reason: String| Error::Invalid {
            file: file.to_owned(),
            reason,
        };
        if name.is_empty() {
            return Err(invalid("`name` is empty".into()));
        }
        if !(width_m.is_finite() && width_m > 0.0 && width_m <= MAX_COORDINATE_M) {
            return Err(invalid(format!(
                "`width_m` = {width_m}: a width is a number of metres above 0 and at most \
                 {MAX_COORDINATE_M}"
            )));
        }
        let min_points = if closed { 3 } else { 2 };
        if centreline_m.len() < min_points {
            return Err(invalid(format!(
                "`centreline_m` has {} point(s): an {} track needs at least {min_points}",
                centreline_m.len(),
                if closed { "closed" } else { "open" }
            )));
        }
        if centreline_m.len() > MAX_POINTS {
            return Err(invalid(format!(
                "`centreline_m` has {} points, more than the {MAX_POINTS} a track may hold",
                centreline_m.len()
            )));
        }
        for (i, p) in centreline_m.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(invalid(format!(
                    "centreline point {i} ({}, {}) is not finite",
                    p[0], p[1]
                )));
            }
            if p[0].abs() > MAX_COORDINATE_M || p[1].abs() > MAX_COORDINATE_M {
                return Err(invalid(format!(
                    "centreline point {i} ({}, {}) is more than {MAX_COORDINATE_M} m from the \
                     origin along an axis",
                    p[0], p[1]
                )));
            }
        }
        let track = Self {
            name: name.to_owned(),
            title: title.to_owned(),
            closed,
            width_m,
            cumulative_m: cumulative(&centreline_m, closed),
            centreline_m,
        };
        track.check_geometry().map_err(invalid)?;
        Ok(track)
    }

    /// Parses a track file; `file` names it in errors.
    pub fn parse(file: &str, text: &str) -> Result<Self, Error> {
        file::parse(file, text)
    }

    /// The track as the text of a track file (what [`Track::parse`] reads
    /// back to an equal track; points to 0.1 mm).
    pub fn to_toml(&self, header_comment: &str) -> String {
        file::render(self, header_comment)
    }

    /// Refuses a robot of `robot_radius_m` that does not fit between the
    /// borders (the thesis shrinks the track by the robot's radius on each
    /// side, line 1426: what is left must be wider than nothing).
    pub fn check_robot(&self, file: &str, robot_radius_m: f64) -> Result<(), Error> {
        if !(robot_radius_m.is_finite() && robot_radius_m >= 0.0) {
            return Err(Error::Invalid {
                file: file.to_owned(),
                reason: format!("robot radius {robot_radius_m} m is not a finite radius >= 0"),
            });
        }
        if self.width_m <= 2.0 * robot_radius_m {
            return Err(Error::Invalid {
                file: file.to_owned(),
                reason: format!(
                    "the track is {} m wide, not wider than the robot ({} m across, radius {} m)",
                    self.width_m,
                    2.0 * robot_radius_m,
                    robot_radius_m
                ),
            });
        }
        Ok(())
    }

    /// Short name (the file's `name`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// One-line description.
    pub fn title(&self) -> &str {
        &self.title
    }

    /// Whether the centreline is a loop (its last point joins its first).
    pub fn closed(&self) -> bool {
        self.closed
    }

    /// Border-to-border width, m.
    pub fn width_m(&self) -> f64 {
        self.width_m
    }

    /// The centreline points, in driving order.
    pub fn centreline_m(&self) -> &[Point] {
        &self.centreline_m
    }

    /// Length of the centreline, m (of the loop, for a closed track).
    pub fn length_m(&self) -> f64 {
        self.cumulative_m.last().copied().unwrap_or(0.0)
    }

    /// Where the robot starts: the first centreline point, heading along
    /// the first segment (rad, counter-clockwise from +x).
    pub fn start_pose(&self) -> (Point, f64) {
        let (a, b) = (self.centreline_m[0], self.centreline_m[1]);
        (a, (b[1] - a[1]).atan2(b[0] - a[0]))
    }

    /// The left and right borders (seen driving from start to finish),
    /// offset `width_m / 2` from the centreline, one point per centreline
    /// point (joins mitred, the mitre capped at twice the offset).
    pub fn borders_m(&self) -> (Vec<Point>, Vec<Point>) {
        self.offsets(self.width_m / 2.0)
    }

    /// The centreline offset sideways by `offset_m` (positive left) at
    /// every point; the borders are `±width_m / 2`.
    pub fn offsets(&self, offset_m: f64) -> (Vec<Point>, Vec<Point>) {
        let n = self.centreline_m.len();
        let mut left = Vec::with_capacity(n);
        let mut right = Vec::with_capacity(n);
        for i in 0..n {
            let (nx, ny, scale) = self.vertex_normal(i);
            let d = offset_m * scale;
            let p = self.centreline_m[i];
            left.push([p[0] + nx * d, p[1] + ny * d]);
            right.push([p[0] - nx * d, p[1] - ny * d]);
        }
        (left, right)
    }

    /// The nearest centreline point to `p`: progress along the track and
    /// signed lateral offset. `None` if `p` is not finite.
    pub fn project(&self, p: Point) -> Option<Projection> {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return None;
        }
        let mut best: Option<(f64, Projection)> = None;
        for s in 0..self.segment_count() {
            let (a, b) = self.segment(s);
            let (t, q) = closest_on_segment(p, a, b);
            let dx = p[0] - q[0];
            let dy = p[1] - q[1];
            let d2 = dx * dx + dy * dy;
            if best.as_ref().is_none_or(|(bd, _)| d2 < *bd) {
                let ux = b[0] - a[0];
                let uy = b[1] - a[1];
                let side = (ux * dy - uy * dx).signum();
                let len = (ux * ux + uy * uy).sqrt();
                best = Some((
                    d2,
                    Projection {
                        progress_m: self.cumulative_m[s] + t * len,
                        lateral_m: side * d2.sqrt(),
                        segment: s,
                    },
                ));
            }
        }
        best.map(|(_, p)| p)
    }

    /// The centreline point `progress_m` along the track (clamped to the
    /// track's ends for an open track, wrapped round for a closed one);
    /// `None` if `progress_m` is not finite.
    pub fn point_at(&self, progress_m: f64) -> Option<Point> {
        if !progress_m.is_finite() {
            return None;
        }
        let length = self.length_m();
        let s = if self.closed && length > 0.0 {
            progress_m.rem_euclid(length)
        } else {
            progress_m.clamp(0.0, length)
        };
        // The segment holding `s`: the last whose start is at or before it.
        let k = self
            .cumulative_m
            .partition_point(|c| *c <= s)
            .saturating_sub(1)
            .min(self.segment_count() - 1);
        let (a, b) = self.segment(k);
        let len = self.cumulative_m[k + 1] - self.cumulative_m[k];
        let t = if len > 0.0 {
            ((s - self.cumulative_m[k]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Some([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
    }

    /// The open stretch of this track from `from_m` to `to_m` along it (a
    /// primitive's subset of the racetrack, thesis Fig. 6.2): the
    /// centreline points between, with the two ends interpolated, under a
    /// new `name` and `title` (`file` names it in errors). Refused when the
    /// stretch is not within the track (`0 <= from_m < to_m <= length`) or
    /// the result is not a valid track.
    pub fn section(
        &self,
        file: &str,
        name: &str,
        title: &str,
        from_m: f64,
        to_m: f64,
    ) -> Result<Self, Error> {
        let length = self.length_m();
        if !(from_m.is_finite() && to_m.is_finite() && 0.0 <= from_m && from_m < to_m)
            || to_m > length + 1e-9
        {
            return Err(Error::Invalid {
                file: file.to_owned(),
                reason: format!(
                    "section {from_m} m to {to_m} m: a section runs forward along the track, \
                     0 <= from < to <= its length, {length:.3} m"
                ),
            });
        }
        let mut points = Vec::new();
        points.extend(self.point_at(from_m));
        for (p, c) in self.centreline_m.iter().zip(&self.cumulative_m) {
            if *c > from_m + 1e-9 && *c < to_m - 1e-9 {
                points.push(*p);
            }
        }
        points.extend(self.point_at(to_m));
        Self::new(file, name, title, false, self.width_m, points)
    }

    /// Whether a robot of `robot_radius_m` centred at `p` is inside the
    /// borders (the thesis's point robot on the shrunk track, line 1426).
    pub fn contains(&self, p: Point, robot_radius_m: f64) -> bool {
        self.project(p)
            .is_some_and(|q| q.lateral_m.abs() <= self.width_m / 2.0 - robot_radius_m)
    }

    /// Number of centreline segments (a closed track has one more, back to
    /// the first point).
    pub fn segment_count(&self) -> usize {
        let n = self.centreline_m.len();
        if self.closed { n } else { n - 1 }
    }

    /// Segment `s`'s end points.
    fn segment(&self, s: usize) -> (Point, Point) {
        let n = self.centreline_m.len();
        (self.centreline_m[s], self.centreline_m[(s + 1) % n])
    }

    /// Unit left normal at vertex `i` (the mitre direction) and the mitre
    /// scale (1 / cos of half the turn, at most 2).
    fn vertex_normal(&self, i: usize) -> (f64, f64, f64) {
        let n = self.centreline_m.len();
        let segs = self.segment_count();
        let dir = |s: usize| {
            let (a, b) = self.segment(s);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = (dx * dx + dy * dy).sqrt();
            (dx / l, dy / l)
        };
        let before = if i > 0 {
            Some(i - 1)
        } else if self.closed {
            Some(n - 1)
        } else {
            None
        };
        let after = if i < segs { Some(i) } else { None };
        let (ux, uy) = match (before, after) {
            (Some(p), Some(q)) => {
                let (a, b) = (dir(p), dir(q));
                let (sx, sy) = (a.0 + b.0, a.1 + b.1);
                let l = (sx * sx + sy * sy).sqrt();
                if l < 1e-9 { a } else { (sx / l, sy / l) }
            }
            (Some(p), None) => dir(p),
            (None, Some(q)) => dir(q),
            (None, None) => (1.0, 0.0),
        };
        let scale = match (before, after) {
            (Some(p), Some(_)) => {
                let a = dir(p);
                let cos_half = (a.0 * ux + a.1 * uy).clamp(0.5, 1.0);
                1.0 / cos_half
            }
            _ => 1.0,
        };
        (-uy, ux, scale)
    }

    /// The geometric checks of [`Track::new`].
    fn check_geometry(&self) -> Result<(), String> {
        let segs = self.segment_count();
        for s in 0..segs {
            let (a, b) = self.segment(s);
            if dist(a, b) < 1e-6 {
                return Err(format!(
                    "centreline points {s} and {} are the same point ({}, {}): \
                     remove the repeat{}",
                    (s + 1) % self.centreline_m.len(),
                    a[0],
                    a[1],
                    if self.closed && s + 1 == segs {
                        " (a closed track joins its last point to its first by itself)"
                    } else {
                        ""
                    }
                ));
            }
        }
        let half = self.width_m / 2.0;
        // A fold: the inner border turns inside out where the centreline
        // bends tighter than half the width (the circle through a point
        // and its two neighbours).
        let n = self.centreline_m.len();
        let inner = if self.closed { 0..n } else { 1..n - 1 };
        for i in inner {
            let prev = self.centreline_m[(i + n - 1) % n];
            let next = self.centreline_m[(i + 1) % n];
            let r = circumradius(prev, self.centreline_m[i], next);
            if r < half * (1.0 - 1e-9) {
                return Err(format!(
                    "the centreline bends at point {i} ({:.3}, {:.3}) with a radius of {r:.3} m, \
                     tighter than half the width ({half} m): the inner border folds over itself",
                    self.centreline_m[i][0], self.centreline_m[i][1]
                ));
            }
        }
        // Crossing and overlap: two stretches of the track that are far
        // apart along it must be at least a width apart across it. A
        // circle of radius width / 2 comes back to exactly a width after
        // half a turn, pi * width / 2 along it; nearer stretches are
        // neighbours, and the bend check above covers them.
        let neighbours_m = std::f64::consts::PI * half;
        let total = self.length_m();
        for i in 0..segs {
            for j in i + 1..segs {
                let mut gap = self.cumulative_m[j] - self.cumulative_m[i + 1];
                if self.closed {
                    gap = gap.min(total - (self.cumulative_m[j + 1] - self.cumulative_m[i]));
                }
                if gap < neighbours_m {
                    continue;
                }
                let (a, b) = self.segment(i);
                let (c, d) = self.segment(j);
                let d_m = segment_distance(a, b, c, d);
                if d_m < 1e-12 {
                    return Err(format!(
                        "the centreline crosses itself: segment {i} (from point {i}) and segment \
                         {j} (from point {j}) meet near ({:.3}, {:.3})",
                        c[0], c[1]
                    ));
                }
                if d_m < self.width_m * (1.0 - 1e-9) {
                    return Err(format!(
                        "the track overlaps itself: segments {i} and {j} (from points {i} and \
                         {j}, {gap:.2} m apart along the track) come within {d_m:.3} m of each \
                         other, less than the width ({} m)",
                        self.width_m
                    ));
                }
            }
        }
        Ok(())
    }
}

fn cumulative(points: &[Point], closed: bool) -> Vec<f64> {
    let mut out = Vec::with_capacity(points.len() + 1);
    let mut s = 0.0;
    out.push(0.0);
    for w in points.windows(2) {
        s += dist(w[0], w[1]);
        out.push(s);
    }
    if closed && let (Some(first), Some(last)) = (points.first(), points.last()) {
        s += dist(*last, *first);
        out.push(s);
    }
    out
}

pub(crate) fn dist(a: Point, b: Point) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Parameter in [0, 1] and point of the nearest point of segment `ab` to `p`.
fn closest_on_segment(p: Point, a: Point, b: Point) -> (f64, Point) {
    let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = ux * ux + uy * uy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * ux + (p[1] - a[1]) * uy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (t, [a[0] + t * ux, a[1] + t * uy])
}

fn point_segment_distance(p: Point, a: Point, b: Point) -> f64 {
    dist(p, closest_on_segment(p, a, b).1)
}

fn cross(o: Point, a: Point, b: Point) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Whether segments `ab` and `cd` properly cross (touching is caught by
/// the end-point distances of [`segment_distance`]).
fn segments_cross(a: Point, b: Point, c: Point, d: Point) -> bool {
    cross(c, d, a) * cross(c, d, b) < 0.0 && cross(a, b, c) * cross(a, b, d) < 0.0
}

/// Least distance between segments `ab` and `cd` (0 when they meet).
pub(crate) fn segment_distance(a: Point, b: Point, c: Point, d: Point) -> f64 {
    if segments_cross(a, b, c, d) {
        return 0.0;
    }
    point_segment_distance(a, c, d)
        .min(point_segment_distance(b, c, d))
        .min(point_segment_distance(c, a, b))
        .min(point_segment_distance(d, a, b))
}

/// Radius of the circle through three points (infinite when collinear).
fn circumradius(a: Point, b: Point, c: Point) -> f64 {
    let area2 = cross(a, b, c).abs();
    if area2 < 1e-15 {
        return f64::INFINITY;
    }
    dist(a, b) * dist(b, c) * dist(c, a) / (2.0 * area2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distance_is_zero_for_crossings_and_exact_for_parallels() {
        assert_eq!(
            segment_distance([0.0, 0.0], [2.0, 2.0], [0.0, 2.0], [2.0, 0.0]),
            0.0
        );
        let d = segment_distance([0.0, 0.0], [1.0, 0.0], [0.0, 0.5], [1.0, 0.5]);
        assert!((d - 0.5).abs() < 1e-12, "{d}");
        let d = segment_distance([0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]);
        assert!((d - 1.0).abs() < 1e-12, "{d}");
        // Touching at an end point.
        assert_eq!(
            segment_distance([0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]),
            0.0
        );
    }

    #[test]
    fn circumradius_of_a_right_angle_and_a_line() {
        let r = circumradius([0.0, 0.0], [1.0, 0.0], [1.0, 1.0]);
        assert!((r - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12, "{r}");
        assert!(circumradius([0.0, 0.0], [1.0, 0.0], [2.0, 0.0]).is_infinite());
    }
}
