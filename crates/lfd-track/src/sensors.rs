//! What a simulated robot on a track senses: the distance along a ray to
//! the nearest border (the three range-finders of the simplified racetrack,
//! thesis line 1790) and the border points a forward camera sees (the
//! racetrack's camera, line 1424: 130 degrees, 5 m, "a set of points, with
//! each point corresponding to a single image pixel projected into the
//! ground plane").
//!
//! The thesis treats the robot as a point on a track whose borders are
//! moved towards the centreline by the robot's radius (line 1426), so every
//! function here takes an `inset_m` (a world passes the robot's radius,
//! [`crate::THESIS_ROBOT_RADIUS_M`]): the sensed borders are the centreline
//! offset by `±(width_m / 2 - inset_m)` ([`Track::offsets`], mitred joins).
//! An `inset_m` that is not finite, is negative, or leaves no track between
//! the borders (`inset_m >= width_m / 2`) senses nothing. The start and
//! finish lines of an open track are not borders; a closed track's borders
//! include the segment back to the first point.
//!
//! Borders are lines on the ground, so nothing here tests occlusion: a ray
//! stops at the first border it crosses, and the camera sees every border
//! point in its field of view, whichever border is nearer. Sensor noise is
//! the caller's (the world's seeded stream): this module is geometry only,
//! and never panics, whatever the input (NaN and infinities included).

use crate::{Point, Track};

/// The field of view of the racetrack's forward camera (thesis line 1424:
/// 130 degrees), rad.
pub const THESIS_CAMERA_FOV_RAD: f64 = 130.0 * std::f64::consts::PI / 180.0;

/// The range of the racetrack's forward camera (thesis line 1424), m.
pub const THESIS_CAMERA_RANGE_M: f64 = 5.0;

/// The least spacing [`Track::border_samples`] lays samples at, m: a
/// spacing below it (or not finite) is taken as this.
pub const MIN_SAMPLE_SPACING_M: f64 = 1.0e-3;

/// The most samples [`Track::border_samples`] lays along both borders
/// together (24 MB of samples): when the asked spacing would lay more, the
/// spacing is widened to fit, evenly along the whole track, and
/// [`BorderSamples::spacing_m`] reports the spacing used.
pub const MAX_BORDER_SAMPLES: usize = 1_000_000;

/// A border of a track, seen driving from start to finish (the sides of
/// [`crate::Projection::lateral_m`] and [`Track::borders_m`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Border {
    /// The border on the driver's left (positive lateral offset).
    Left,
    /// The border on the driver's right (negative lateral offset).
    Right,
}

/// Where a range-finder's ray first meets a border.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeHit {
    /// Distance from the ray's origin to the border along the ray, m (0
    /// when the origin is on the border).
    pub range_m: f64,
    /// The border the ray meets.
    pub border: Border,
}

/// Points laid along both (inset) borders of a track, each tagged with its
/// border: the ground-plane points a simulated camera can see, made once
/// per track by [`Track::border_samples`] and filtered every step by
/// [`BorderSamples::visible_into`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BorderSamples {
    samples: Vec<(Point, Border)>,
    spacing_m: f64,
}

/// Relative slack on a segment's parameter, so a ray through the vertex
/// shared by two segments does not slip between them by rounding.
const SEGMENT_SLACK: f64 = 1.0e-9;

/// Relative tolerance of "on the border" and "collinear", per metre of
/// distance from the ray's origin (rounding grows with the coordinates).
const ON_LINE_SLACK: f64 = 1.0e-9;

/// The sine of the angle below which a ray and a segment are parallel.
const PARALLEL_SINE: f64 = 1.0e-12;

impl Track {
    /// The first border a ray from `origin` in direction `direction_rad`
    /// (counter-clockwise from +x, world frame) meets, and how far along the
    /// ray, m: a range-finder on the robot (thesis line 1790). The borders
    /// are inset by `inset_m` (the robot's radius; see the module docs), and
    /// every segment of both is tried (a closed track's closing segment
    /// too; an open track's start and finish lines are not borders). A ray
    /// that starts on a border meets it at 0 m, and a ray along a border
    /// meets it where it first touches it.
    ///
    /// `None` when no border is within `max_range_m`, when any input is not
    /// finite, when `max_range_m <= 0`, or when `inset_m` leaves no track.
    pub fn range_m(
        &self,
        origin: Point,
        direction_rad: f64,
        max_range_m: f64,
        inset_m: f64,
    ) -> Option<RangeHit> {
        if !(origin[0].is_finite()
            && origin[1].is_finite()
            && direction_rad.is_finite()
            && max_range_m.is_finite()
            && max_range_m > 0.0)
        {
            return None;
        }
        let (left, right) = self.inset_borders(inset_m)?;
        let direction = [direction_rad.cos(), direction_rad.sin()];
        let mut best: Option<RangeHit> = None;
        for (points, border) in [(&left, Border::Left), (&right, Border::Right)] {
            for (a, b) in polyline_segments(points, self.closed) {
                let Some(t) = ray_meets_segment(origin, direction, a, b) else {
                    continue;
                };
                if t <= max_range_m && best.is_none_or(|hit| t < hit.range_m) {
                    best = Some(RangeHit { range_m: t, border });
                }
            }
        }
        best
    }

    /// Points every `spacing_m` of arc length along each inset border
    /// (`inset_m`, the robot's radius; see the module docs), left border
    /// first, each from the border's start: an open track's borders also
    /// end on a sample (the last gap is shorter when the length is not a
    /// multiple of the spacing), a closed track's wrap round to their first
    /// sample. A `spacing_m` that is not finite or is below
    /// [`MIN_SAMPLE_SPACING_M`] is taken as that minimum, and one that
    /// would lay more than [`MAX_BORDER_SAMPLES`] is widened to fit
    /// ([`BorderSamples::spacing_m`] is the spacing used). An `inset_m`
    /// that leaves no track gives no samples.
    pub fn border_samples(&self, spacing_m: f64, inset_m: f64) -> BorderSamples {
        let Some((left, right)) = self.inset_borders(inset_m) else {
            return BorderSamples::default();
        };
        let lengths = [
            polyline_length(&left, self.closed),
            polyline_length(&right, self.closed),
        ];
        let mut spacing = if spacing_m.is_finite() && spacing_m >= MIN_SAMPLE_SPACING_M {
            spacing_m
        } else {
            MIN_SAMPLE_SPACING_M
        };
        // Each border takes at most ceil(length / spacing) + 1 samples, so
        // spreading the cap less two per border over the total fits it.
        let wanted: f64 = lengths.iter().map(|l| (l / spacing).ceil() + 1.0).sum();
        if wanted > MAX_BORDER_SAMPLES as f64 {
            spacing = (lengths[0] + lengths[1]) / (MAX_BORDER_SAMPLES - 4) as f64;
        }
        let capacity = (wanted as usize).min(MAX_BORDER_SAMPLES);
        let mut samples = Vec::with_capacity(capacity);
        for (points, border) in [(&left, Border::Left), (&right, Border::Right)] {
            sample_polyline(points, self.closed, spacing, border, &mut samples);
        }
        BorderSamples {
            samples,
            spacing_m: spacing,
        }
    }

    /// Both borders offset `width_m / 2 - inset_m` from the centreline, or
    /// `None` when `inset_m` is not finite, is negative, or leaves no track.
    fn inset_borders(&self, inset_m: f64) -> Option<(Vec<Point>, Vec<Point>)> {
        let offset_m = self.width_m / 2.0 - inset_m;
        if !(inset_m.is_finite() && inset_m >= 0.0 && offset_m > 0.0) {
            return None;
        }
        Some(self.offsets(offset_m))
    }
}

impl BorderSamples {
    /// Number of samples on both borders.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether there are no samples (the inset left no track).
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The samples in the world frame, m, each with its border: the left
    /// border's in driving order, then the right border's.
    pub fn samples(&self) -> &[(Point, Border)] {
        &self.samples
    }

    /// The spacing the samples were laid at, m (the asked spacing, raised
    /// to [`MIN_SAMPLE_SPACING_M`] or widened to fit
    /// [`MAX_BORDER_SAMPLES`]; 0 when there are no samples).
    pub fn spacing_m(&self) -> f64 {
        self.spacing_m
    }

    /// What a forward camera on a robot at `robot` heading `heading_rad`
    /// (counter-clockwise from +x) sees: clears `out`, then pushes every
    /// sample within `range_m` of the robot and within `fov_rad / 2` either
    /// side of the heading (bounds included), in the robot frame (m, x
    /// forward, y left), in sample order. No occlusion test: the borders
    /// are lines on the ground plane and do not hide each other. Reusing
    /// `out` from step to step allocates nothing once it has grown.
    ///
    /// `fov_rad` is clamped into [0, 2 pi]; `range_m` may be infinite (no
    /// limit). `out` is left empty when the pose is not finite, `fov_rad`
    /// or `range_m` is NaN, or `range_m <= 0`.
    pub fn visible_into(
        &self,
        robot: Point,
        heading_rad: f64,
        fov_rad: f64,
        range_m: f64,
        out: &mut Vec<([f64; 2], Border)>,
    ) {
        out.clear();
        if !(robot[0].is_finite()
            && robot[1].is_finite()
            && heading_rad.is_finite()
            && !fov_rad.is_nan()
            && range_m > 0.0)
        {
            return;
        }
        let half_fov_rad = (fov_rad / 2.0).clamp(0.0, std::f64::consts::PI);
        // A point at bearing b (|b| <= pi) from the heading is in view when
        // |b| <= half_fov_rad, that is when cos b >= cos half_fov_rad
        // (cosine falls over [0, pi]): x >= r cos half_fov_rad, no atan2.
        let cos_half = half_fov_rad.cos();
        let range2 = range_m * range_m;
        let (sin_h, cos_h) = heading_rad.sin_cos();
        for &(p, border) in &self.samples {
            let (dx, dy) = (p[0] - robot[0], p[1] - robot[1]);
            let r2 = dx * dx + dy * dy;
            if r2 > range2 {
                continue;
            }
            let x = cos_h * dx + sin_h * dy;
            let y = -sin_h * dx + cos_h * dy;
            if x >= r2.sqrt() * cos_half && x.is_finite() && y.is_finite() {
                out.push(([x, y], border));
            }
        }
    }
}

/// The segments of a polyline, with the closing one when `closed`.
fn polyline_segments(points: &[Point], closed: bool) -> impl Iterator<Item = (Point, Point)> + '_ {
    let closing = match (closed, points.first(), points.last()) {
        (true, Some(&first), Some(&last)) if points.len() > 1 => Some((last, first)),
        _ => None,
    };
    points.windows(2).map(|w| (w[0], w[1])).chain(closing)
}

fn polyline_length(points: &[Point], closed: bool) -> f64 {
    polyline_segments(points, closed)
        .map(|(a, b)| crate::dist(a, b))
        .sum()
}

/// Distance along the unit ray `origin + t direction` (t >= 0) to the
/// nearest point of segment `ab` it meets, if it meets it.
fn ray_meets_segment(origin: Point, direction: [f64; 2], a: Point, b: Point) -> Option<f64> {
    let e = [b[0] - a[0], b[1] - a[1]];
    let w = [a[0] - origin[0], a[1] - origin[1]];
    let cross = |p: [f64; 2], q: [f64; 2]| p[0] * q[1] - p[1] * q[0];
    let dot = |p: [f64; 2], q: [f64; 2]| p[0] * q[0] + p[1] * q[1];
    let length = e[0].hypot(e[1]);
    let slack_m = ON_LINE_SLACK * (1.0 + w[0].hypot(w[1]));
    if !slack_m.is_finite() {
        // The segment is further away than an f64 can say.
        return None;
    }
    let denom = cross(direction, e);
    let t = if denom.abs() <= PARALLEL_SINE * length {
        // Parallel: the ray meets the segment only if it runs along it,
        // and then first at its nearer end (or at once, if it starts on it).
        if cross(direction, w).abs() > slack_m {
            return None;
        }
        let ta = dot(w, direction);
        let tb = ta + dot(e, direction);
        let (near, far) = if ta <= tb { (ta, tb) } else { (tb, ta) };
        if far < -slack_m {
            return None;
        }
        near
    } else {
        // origin + t direction = a + u e, for u in [0, 1].
        let u = cross(w, direction) / denom;
        if !(-SEGMENT_SLACK..=1.0 + SEGMENT_SLACK).contains(&u) {
            return None;
        }
        let t = cross(w, e) / denom;
        if t < -slack_m {
            return None;
        }
        t
    };
    // A ray starting on the segment (to rounding) meets it at 0.
    t.is_finite().then_some(t.max(0.0))
}

/// Pushes a sample every `spacing_m` of arc length along `points` from its
/// first point, and its last point for an open polyline; never more than
/// [`MAX_BORDER_SAMPLES`] in `out`.
fn sample_polyline(
    points: &[Point],
    closed: bool,
    spacing_m: f64,
    border: Border,
    out: &mut Vec<(Point, Border)>,
) {
    let length_m = polyline_length(points, closed);
    // A sample within a billionth of a spacing of the end is the end.
    let end_m = length_m - spacing_m * 1.0e-9;
    let mut k = 0usize;
    let mut walked_m = 0.0;
    for (a, b) in polyline_segments(points, closed) {
        let segment_m = crate::dist(a, b);
        loop {
            let s_m = k as f64 * spacing_m;
            if s_m >= end_m || s_m > walked_m + segment_m || out.len() >= MAX_BORDER_SAMPLES {
                break;
            }
            let t = if segment_m > 0.0 {
                ((s_m - walked_m) / segment_m).clamp(0.0, 1.0)
            } else {
                0.0
            };
            out.push(([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])], border));
            k += 1;
        }
        walked_m += segment_m;
    }
    if !closed
        && let Some(&last) = points.last()
        && out.len() < MAX_BORDER_SAMPLES
    {
        out.push((last, border));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_meets_a_segment_across_along_and_not_behind() {
        let o = [0.0, 0.0];
        let ahead = ray_meets_segment(o, [1.0, 0.0], [2.0, -1.0], [2.0, 1.0]);
        assert_eq!(ahead, Some(2.0));
        assert_eq!(
            ray_meets_segment(o, [-1.0, 0.0], [2.0, -1.0], [2.0, 1.0]),
            None
        );
        // Along a collinear segment: its nearer end, or 0 when on it.
        assert_eq!(
            ray_meets_segment(o, [1.0, 0.0], [3.0, 0.0], [5.0, 0.0]),
            Some(3.0)
        );
        assert_eq!(
            ray_meets_segment(o, [1.0, 0.0], [-1.0, 0.0], [5.0, 0.0]),
            Some(0.0)
        );
        assert_eq!(
            ray_meets_segment(o, [1.0, 0.0], [-3.0, 0.0], [-1.0, 0.0]),
            None
        );
        // Parallel and apart.
        assert_eq!(
            ray_meets_segment(o, [1.0, 0.0], [1.0, 1.0], [5.0, 1.0]),
            None
        );
        // Through a shared vertex: both segments meet it.
        assert_eq!(
            ray_meets_segment(o, [0.0, 1.0], [-1.0, 1.0], [0.0, 1.0]),
            Some(1.0)
        );
        assert_eq!(
            ray_meets_segment(o, [0.0, 1.0], [0.0, 1.0], [1.0, 1.0]),
            Some(1.0)
        );
    }

    #[test]
    fn overflowing_coordinates_meet_nothing() {
        let far = [f64::MAX, -f64::MAX];
        assert_eq!(
            ray_meets_segment(far, [1.0, 0.0], [0.0, 0.0], [1.0, 0.0]),
            None
        );
    }
}
