//! Sensor geometry: range-finder rays meet the inset borders where a hand
//! calculation says, border samples are laid at the asked spacing, and the
//! camera keeps exactly the samples in its field of view, in the robot
//! frame.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use lfd_track::generate::{Piece, lay_out};
use lfd_track::sensors::{
    MAX_BORDER_SAMPLES, MIN_SAMPLE_SPACING_M, THESIS_CAMERA_FOV_RAD, THESIS_CAMERA_RANGE_M,
};
use lfd_track::shipped::SHIPPED_TRACKS;
use lfd_track::{Border, BorderSamples, Point, RangeHit, THESIS_ROBOT_RADIUS_M, Track};

const WIDTH_M: f64 = 1.5;
const INSET_M: f64 = THESIS_ROBOT_RADIUS_M;
/// Half the width less the inset: how far each sensed border is from the
/// centreline on a straight, m.
const HALF_M: f64 = WIDTH_M / 2.0 - INSET_M;

fn track(closed: bool, centreline_m: Vec<Point>) -> Track {
    Track::new("test", "test", "", closed, WIDTH_M, centreline_m).expect("valid track")
}

/// A 20 m straight along +x from the origin.
fn straight() -> Track {
    track(false, vec![[0.0, 0.0], [20.0, 0.0]])
}

/// 10 m along +x, a sharp left quarter turn at (10, 0), 10 m along +y.
fn sharp_left_turn() -> Track {
    track(false, vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
}

/// A 10 m square loop driven counter-clockwise (its left border inside).
fn square_loop() -> Track {
    track(
        true,
        vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]],
    )
}

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// Checks a ray's hit: the border and the range to `1e-9` m.
fn check_hit(track: &Track, origin: Point, direction_rad: f64, want: Option<(f64, Border)>) {
    let got = track.range_m(origin, direction_rad, 50.0, INSET_M);
    match (got, want) {
        (None, None) => {}
        (Some(RangeHit { range_m, border }), Some((want_m, want_border))) => {
            assert_eq!(
                border, want_border,
                "ray from {origin:?} at {direction_rad} rad"
            );
            assert!(
                (range_m - want_m).abs() < 1e-9,
                "ray from {origin:?} at {direction_rad} rad: {range_m} m, want {want_m} m"
            );
        }
        _ => panic!("ray from {origin:?} at {direction_rad} rad: got {got:?}, want {want:?}"),
    }
}

#[test]
fn side_rays_on_a_straight_meet_the_inset_borders() {
    let t = straight();
    for x in [0.0, 0.1, 5.0, 19.9, 20.0] {
        check_hit(&t, [x, 0.0], FRAC_PI_2, Some((HALF_M, Border::Left)));
        check_hit(&t, [x, 0.0], -FRAC_PI_2, Some((HALF_M, Border::Right)));
    }
    // Off the centreline the nearer border is nearer.
    check_hit(
        &t,
        [5.0, 0.2],
        FRAC_PI_2,
        Some((HALF_M - 0.2, Border::Left)),
    );
    check_hit(
        &t,
        [5.0, 0.2],
        -FRAC_PI_2,
        Some((HALF_M + 0.2, Border::Right)),
    );
    // At 45 degrees the ray runs sqrt(2) times as far.
    let diagonal_m = HALF_M * 2f64.sqrt();
    check_hit(&t, [5.0, 0.0], FRAC_PI_4, Some((diagonal_m, Border::Left)));
    check_hit(
        &t,
        [5.0, 0.0],
        -FRAC_PI_4,
        Some((diagonal_m, Border::Right)),
    );
    check_hit(
        &t,
        [5.0, 0.0],
        3.0 * FRAC_PI_4,
        Some((diagonal_m, Border::Left)),
    );
    // From outside the track, the ray meets the near border first.
    check_hit(
        &t,
        [5.0, 3.0],
        -FRAC_PI_2,
        Some((3.0 - HALF_M, Border::Left)),
    );
}

#[test]
fn rays_along_a_straight_meet_nothing_not_even_the_start_or_finish_line() {
    let t = straight();
    assert_eq!(t.range_m([1.0, 0.0], 0.0, 5.0, INSET_M), None);
    // The finish line (at 20 m) and the start line are not borders.
    assert_eq!(t.range_m([1.0, 0.0], 0.0, 1000.0, INSET_M), None);
    assert_eq!(t.range_m([1.0, 0.0], PI, 1000.0, INSET_M), None);
    // A border beyond the range is not seen; one at the range is.
    assert_eq!(
        t.range_m([5.0, 0.0], FRAC_PI_2, HALF_M - 1e-6, INSET_M),
        None
    );
    assert!(t.range_m([5.0, 0.0], FRAC_PI_2, HALF_M, INSET_M).is_some());
}

#[test]
fn a_ray_that_starts_on_a_border_meets_it_at_zero() {
    let t = straight();
    for direction_rad in [FRAC_PI_2, -FRAC_PI_2, 0.0, PI, 1.0] {
        check_hit(&t, [5.0, HALF_M], direction_rad, Some((0.0, Border::Left)));
        check_hit(
            &t,
            [5.0, -HALF_M],
            direction_rad,
            Some((0.0, Border::Right)),
        );
    }
    // Along a border from before its start: it meets the border's end.
    check_hit(&t, [-2.0, HALF_M], 0.0, Some((2.0, Border::Left)));
}

#[test]
fn the_forward_ray_before_a_left_turn_meets_the_outer_border() {
    // The inset borders of the sharp turn, mitred: the right (outer) one
    // runs (0, -h) to (10 + h, -h) to (10 + h, 10), the left (inner) one
    // (0, h) to (10 - h, h) to (10 - h, 10). Along y = 0 from x = 5 the ray
    // passes under the inner corner and meets the outer side at 10 + h.
    let t = sharp_left_turn();
    check_hit(&t, [5.0, 0.0], 0.0, Some((5.0 + HALF_M, Border::Right)));
    check_hit(&t, [2.0, 0.2], 0.0, Some((8.0 + HALF_M, Border::Right)));
    // After the turn, left is -x and right is +x.
    check_hit(&t, [10.0, 5.0], PI, Some((HALF_M, Border::Left)));
    check_hit(&t, [10.0, 5.0], 0.0, Some((HALF_M, Border::Right)));
    // At 45 degrees from (10 - 2h, 0) the ray runs into the inner corner,
    // the left border's vertex (10 - h, h), sqrt(2) h away.
    check_hit(
        &t,
        [10.0 - 2.0 * HALF_M, 0.0],
        FRAC_PI_4,
        Some((HALF_M * 2f64.sqrt(), Border::Left)),
    );
}

#[test]
fn the_forward_ray_before_a_round_left_bend_meets_the_outer_arc() {
    // A 2 m straight along +x from the origin, then a left arc of radius
    // 1.5 m about (2, 1.5). The outer (right) border is the circle of
    // radius 1.5 + h about that centre; y = 0 crosses it at
    // x = 2 + sqrt((1.5 + h)^2 - 1.5^2). The border is a mitred polyline
    // of 5 cm chords, within 0.3 mm of the circle.
    let radius_m: f64 = 1.5;
    let centreline = lay_out(
        [0.0, 0.0],
        0.0,
        &[
            Piece::Straight { length_m: 2.0 },
            Piece::Arc {
                radius_m,
                angle_rad: FRAC_PI_2,
            },
            Piece::Straight { length_m: 2.0 },
        ],
    );
    let t = track(false, centreline);
    let outer_m = radius_m + HALF_M;
    let want_m = 2.0 + (outer_m * outer_m - radius_m * radius_m).sqrt();
    let hit = t
        .range_m([0.0, 0.0], 0.0, 10.0, INSET_M)
        .expect("meets the bend");
    assert_eq!(hit.border, Border::Right);
    assert!(
        (hit.range_m - want_m).abs() < 1e-3,
        "{} m, want {want_m} m",
        hit.range_m
    );
}

#[test]
fn a_closed_track_includes_its_closing_segment() {
    // The square's last centreline segment runs from (0, 10) down to the
    // origin; driving it, left is +x (inside the loop).
    let t = square_loop();
    check_hit(&t, [0.0, 5.0], 0.0, Some((HALF_M, Border::Left)));
    check_hit(&t, [0.0, 5.0], PI, Some((HALF_M, Border::Right)));
    // Across the loop from the first side: the inside of the far side.
    check_hit(&t, [5.0, 0.0], FRAC_PI_2, Some((HALF_M, Border::Left)));
    check_hit(&t, [5.0, 0.0], -FRAC_PI_2, Some((HALF_M, Border::Right)));
    check_hit(
        &t,
        [5.0, 1.0],
        FRAC_PI_2,
        Some((10.0 - HALF_M - 1.0, Border::Left)),
    );
}

#[test]
fn bad_ray_inputs_give_none() {
    let t = straight();
    let o = [5.0, 0.0];
    let up = FRAC_PI_2;
    assert_eq!(t.range_m(o, up, 0.0, INSET_M), None);
    assert_eq!(t.range_m(o, up, -1.0, INSET_M), None);
    assert_eq!(t.range_m(o, up, f64::NAN, INSET_M), None);
    assert_eq!(t.range_m(o, up, f64::INFINITY, INSET_M), None);
    assert_eq!(t.range_m([f64::NAN, 0.0], up, 5.0, INSET_M), None);
    assert_eq!(t.range_m([5.0, f64::INFINITY], up, 5.0, INSET_M), None);
    assert_eq!(t.range_m(o, f64::NAN, 5.0, INSET_M), None);
    assert_eq!(t.range_m(o, f64::NEG_INFINITY, 5.0, INSET_M), None);
    for inset_m in [f64::NAN, f64::INFINITY, -0.1, WIDTH_M / 2.0, 2.0] {
        assert_eq!(t.range_m(o, up, 5.0, inset_m), None, "inset {inset_m}");
    }
    // Far-off and huge finite inputs answer without panicking.
    assert_eq!(t.range_m([f64::MAX, -f64::MAX], up, f64::MAX, 0.0), None);
    let any = t.range_m(o, 1.0e300, 5.0, INSET_M);
    assert!(any.is_none_or(|hit| hit.range_m.is_finite()), "{any:?}");
    // No inset: the borders themselves.
    check_hit_inset(&t, o, up, 0.0, WIDTH_M / 2.0);
}

fn check_hit_inset(t: &Track, o: Point, direction_rad: f64, inset_m: f64, want_m: f64) {
    let hit = t.range_m(o, direction_rad, 5.0, inset_m).expect("a hit");
    assert!((hit.range_m - want_m).abs() < 1e-9, "{hit:?}");
}

#[test]
fn from_the_start_pose_of_the_shipped_tracks_both_sides_are_half_the_width_less_the_robot() {
    for (path, text) in SHIPPED_TRACKS {
        let t = Track::parse(path, text).unwrap_or_else(|e| panic!("{e}"));
        let want_m = t.width_m() / 2.0 - THESIS_ROBOT_RADIUS_M;
        let (start, heading_rad) = t.start_pose();
        for (side_rad, border) in [(FRAC_PI_2, Border::Left), (-FRAC_PI_2, Border::Right)] {
            let hit = t
                .range_m(start, heading_rad + side_rad, 5.0, THESIS_ROBOT_RADIUS_M)
                .unwrap_or_else(|| panic!("{path}: no {border:?} border"));
            assert_eq!(hit.border, border, "{path}");
            assert!(
                (hit.range_m - want_m).abs() < 1e-6,
                "{path}: {border:?} at {} m, want {want_m} m",
                hit.range_m
            );
        }
    }
}

/// Distances between consecutive samples of one border.
fn gaps_m(samples: &[(Point, Border)], border: Border) -> Vec<f64> {
    let points: Vec<Point> = samples
        .iter()
        .filter(|(_, b)| *b == border)
        .map(|(p, _)| *p)
        .collect();
    points
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .collect()
}

#[test]
fn border_samples_on_a_straight_are_at_the_spacing_and_include_both_ends() {
    let t = straight();
    let samples = t.border_samples(0.5, INSET_M);
    // 20 m / 0.5 m = 40 gaps, 41 samples a border.
    assert_eq!(samples.len(), 2 * 41);
    assert!(!samples.is_empty());
    assert_eq!(samples.spacing_m(), 0.5);
    let all = samples.samples();
    assert_eq!(all.len(), samples.len());
    for (k, (p, border)) in all.iter().enumerate() {
        let (want_border, i) = if k < 41 {
            (Border::Left, k)
        } else {
            (Border::Right, k - 41)
        };
        let want_y = if want_border == Border::Left {
            HALF_M
        } else {
            -HALF_M
        };
        assert_eq!(*border, want_border, "sample {k}");
        assert!(
            (p[0] - 0.5 * i as f64).abs() < 1e-9 && (p[1] - want_y).abs() < 1e-12,
            "sample {k}: {p:?}"
        );
    }
    for border in [Border::Left, Border::Right] {
        for gap in gaps_m(all, border) {
            assert!((gap - 0.5).abs() < 1e-9, "{border:?}: gap {gap}");
        }
    }
    // A spacing that does not divide the length: the last gap is short.
    let samples = t.border_samples(0.3, INSET_M);
    assert_eq!(samples.len(), 2 * ((20.0f64 / 0.3).ceil() as usize + 1));
    let gaps = gaps_m(samples.samples(), Border::Left);
    let (last, rest) = gaps.split_last().expect("gaps");
    assert!(rest.iter().all(|g| (g - 0.3).abs() < 1e-9), "{rest:?}");
    assert!((last - (20.0 - 66.0 * 0.3)).abs() < 1e-9, "{last}");
}

#[test]
fn border_samples_of_a_loop_wrap_round_without_repeating_the_first() {
    // The square's inset borders: the inside (left) one is 4 * (10 - 2h)
    // long, the outside (right) one 4 * (10 + 2h).
    let t = square_loop();
    let spacing_m = 0.2;
    let samples = t.border_samples(spacing_m, INSET_M);
    let left_m = 4.0 * (10.0 - 2.0 * HALF_M);
    let right_m = 4.0 * (10.0 + 2.0 * HALF_M);
    let left_n = samples
        .samples()
        .iter()
        .filter(|(_, b)| *b == Border::Left)
        .count();
    assert_eq!(left_n, (left_m / spacing_m).round() as usize);
    assert_eq!(
        samples.len() - left_n,
        (right_m / spacing_m).round() as usize
    );
    // The inside starts at its corner (h, h); its last sample is one
    // spacing back up the closing side.
    let lefts: Vec<Point> = samples
        .samples()
        .iter()
        .filter(|(_, b)| *b == Border::Left)
        .map(|(p, _)| *p)
        .collect();
    let (first, last) = (lefts[0], lefts[lefts.len() - 1]);
    assert!((first[0] - HALF_M).abs() < 1e-9 && (first[1] - HALF_M).abs() < 1e-9);
    assert!(
        (last[0] - HALF_M).abs() < 1e-9 && (last[1] - (HALF_M + spacing_m)).abs() < 1e-9,
        "{last:?}"
    );
}

#[test]
fn border_sample_spacing_is_guarded_and_the_count_capped() {
    let t = straight();
    for spacing_m in [f64::NAN, 0.0, -1.0, 1.0e-9, f64::INFINITY] {
        let samples = t.border_samples(spacing_m, INSET_M);
        assert_eq!(samples.spacing_m(), MIN_SAMPLE_SPACING_M, "{spacing_m}");
        assert_eq!(samples.len(), 2 * (20_000 + 1), "{spacing_m}");
    }
    for inset_m in [f64::NAN, -0.1, WIDTH_M / 2.0] {
        assert!(t.border_samples(0.5, inset_m).is_empty(), "{inset_m}");
    }
    // 2,000 km of straight at 1 mm would be 4e9 samples.
    let long = track(false, vec![[-1.0e6, 0.0], [1.0e6, 0.0]]);
    let samples = long.border_samples(1.0e-3, INSET_M);
    assert!(samples.len() <= MAX_BORDER_SAMPLES, "{}", samples.len());
    assert!(samples.len() > MAX_BORDER_SAMPLES - 10, "{}", samples.len());
    assert!(samples.spacing_m() >= 4.0e6 / MAX_BORDER_SAMPLES as f64);
    // Still end to end: the last sample is the right border's end.
    let (last, border) = samples.samples()[samples.len() - 1];
    assert_eq!(border, Border::Right);
    assert_eq!(last, [1.0e6, -HALF_M]);
}

/// The samples a camera should see, by atan2 and hypot: an oracle written
/// independently of `visible_into`.
fn visible_by_bearing(
    samples: &BorderSamples,
    robot: Point,
    heading_rad: f64,
    fov_rad: f64,
    range_m: f64,
) -> Vec<([f64; 2], Border)> {
    samples
        .samples()
        .iter()
        .filter_map(|&(p, border)| {
            let (dx, dy) = (p[0] - robot[0], p[1] - robot[1]);
            let bearing_rad = (dy.atan2(dx) - heading_rad + PI).rem_euclid(2.0 * PI) - PI;
            let r_m = dx.hypot(dy);
            (r_m <= range_m && bearing_rad.abs() <= fov_rad / 2.0)
                .then(|| ([r_m * bearing_rad.cos(), r_m * bearing_rad.sin()], border))
        })
        .collect()
}

fn assert_same(got: &[([f64; 2], Border)], want: &[([f64; 2], Border)], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: {got:?} vs {want:?}");
    for (g, w) in got.iter().zip(want) {
        assert_eq!(g.1, w.1, "{what}");
        assert!(
            (g.0[0] - w.0[0]).abs() < 1e-9 && (g.0[1] - w.0[1]).abs() < 1e-9,
            "{what}: {g:?} vs {w:?}"
        );
    }
}

#[test]
fn the_camera_sees_64_degrees_off_the_heading_but_not_66() {
    // Samples every metre along the straight's borders: (k, +-h). The robot
    // stands on the centreline where the samples at x = 10 are 64 (then 66)
    // degrees off its heading.
    let samples = straight().border_samples(1.0, INSET_M);
    let mut out = Vec::new();
    for (bearing_deg, seen) in [(64.0, true), (66.0, false)] {
        let ahead_m = HALF_M / deg(bearing_deg).tan();
        let robot = [10.0 - ahead_m, 0.0];
        samples.visible_into(
            robot,
            0.0,
            THESIS_CAMERA_FOV_RAD,
            THESIS_CAMERA_RANGE_M,
            &mut out,
        );
        for border in [Border::Left, Border::Right] {
            let y = if border == Border::Left {
                HALF_M
            } else {
                -HALF_M
            };
            let found = out.iter().any(|&(p, b)| {
                b == border && (p[0] - ahead_m).abs() < 1e-9 && (p[1] - y).abs() < 1e-9
            });
            assert_eq!(found, seen, "{bearing_deg} degrees, {border:?}");
        }
        // Behind the robot: nothing; beyond 5 m: nothing. Ahead the samples
        // at x = 11..=14 on both borders are in view.
        assert!(out.iter().all(|(p, _)| p[0] > 0.0), "{out:?}");
        assert!(out.iter().all(|(p, _)| p[0].hypot(p[1]) <= 5.0), "{out:?}");
        assert_eq!(out.len(), if seen { 10 } else { 8 }, "{out:?}");
        assert_same(
            &out,
            &visible_by_bearing(&samples, robot, 0.0, THESIS_CAMERA_FOV_RAD, 5.0),
            "oracle",
        );
    }
}

#[test]
fn the_camera_reports_points_in_the_robot_frame() {
    // Facing the left border square on from the centreline: the sample
    // straight ahead is at (h, 0); its neighbours 1 m either side are
    // beyond 65 degrees, and the right border is behind.
    let samples = straight().border_samples(1.0, INSET_M);
    let mut out = Vec::new();
    samples.visible_into([5.0, 0.0], FRAC_PI_2, THESIS_CAMERA_FOV_RAD, 5.0, &mut out);
    assert_same(&out, &[([HALF_M, 0.0], Border::Left)], "facing left");
    // A wide view of the same: world +x is the robot's right (y < 0).
    samples.visible_into([5.0, 0.0], FRAC_PI_2, deg(140.0), 5.0, &mut out);
    let want = [
        ([HALF_M, 1.0], Border::Left),
        ([HALF_M, 0.0], Border::Left),
        ([HALF_M, -1.0], Border::Left),
    ];
    assert_same(&out, &want, "wide");
    // Looking along the left border from on it: the sample d ahead is at
    // (d, 0).
    samples.visible_into([2.0, HALF_M], 0.0, THESIS_CAMERA_FOV_RAD, 3.5, &mut out);
    let ahead: Vec<_> = out.iter().filter(|(_, b)| *b == Border::Left).collect();
    assert_eq!(ahead.len(), 4, "{out:?}");
    for (d, (p, _)) in ahead.iter().enumerate() {
        assert!((p[0] - d as f64).abs() < 1e-9 && p[1].abs() < 1e-9, "{p:?}");
    }
}

#[test]
fn the_camera_agrees_with_the_bearing_oracle_round_a_shipped_track() {
    let (path, text) = SHIPPED_TRACKS[SHIPPED_TRACKS.len() - 1];
    let t = Track::parse(path, text).unwrap_or_else(|e| panic!("{e}"));
    let samples = t.border_samples(0.01, THESIS_ROBOT_RADIUS_M);
    let centreline = t.centreline_m();
    let mut out = Vec::new();
    let mut seen_any = 0;
    for i in (0..centreline.len() - 1).step_by(17) {
        let (a, b) = (centreline[i], centreline[i + 1]);
        let heading_rad = (b[1] - a[1]).atan2(b[0] - a[0]) + 0.1;
        let robot = [a[0] + 0.01, a[1] - 0.1];
        samples.visible_into(
            robot,
            heading_rad,
            THESIS_CAMERA_FOV_RAD,
            THESIS_CAMERA_RANGE_M,
            &mut out,
        );
        let want = visible_by_bearing(
            &samples,
            robot,
            heading_rad,
            THESIS_CAMERA_FOV_RAD,
            THESIS_CAMERA_RANGE_M,
        );
        assert_same(&out, &want, &format!("pose {i}"));
        seen_any += usize::from(!out.is_empty());
    }
    assert!(seen_any > 5, "{seen_any}");
}

#[test]
fn reusing_the_buffer_gives_what_a_fresh_one_does_without_growing_it() {
    let t = sharp_left_turn();
    let samples = t.border_samples(0.05, INSET_M);
    let pose = ([8.0, 0.1], 0.3);
    let mut fresh = Vec::new();
    samples.visible_into(pose.0, pose.1, THESIS_CAMERA_FOV_RAD, 5.0, &mut fresh);
    assert!(!fresh.is_empty());
    let mut reused = vec![([99.0, 99.0], Border::Right); 3];
    samples.visible_into([1.0, 0.0], 0.0, THESIS_CAMERA_FOV_RAD, 5.0, &mut reused);
    samples.visible_into(pose.0, pose.1, THESIS_CAMERA_FOV_RAD, 5.0, &mut reused);
    assert_eq!(reused, fresh);
    let (capacity, ptr) = (reused.capacity(), reused.as_ptr());
    samples.visible_into(pose.0, pose.1, THESIS_CAMERA_FOV_RAD, 5.0, &mut reused);
    assert_eq!(reused, fresh);
    assert_eq!((reused.capacity(), reused.as_ptr()), (capacity, ptr));
}

#[test]
fn bad_camera_inputs_leave_the_buffer_empty() {
    let samples = straight().border_samples(0.5, INSET_M);
    let junk = vec![([1.0, 1.0], Border::Left); 4];
    let fov = THESIS_CAMERA_FOV_RAD;
    let cases: [(Point, f64, f64, f64); 8] = [
        ([f64::NAN, 0.0], 0.0, fov, 5.0),
        ([0.0, f64::INFINITY], 0.0, fov, 5.0),
        ([5.0, 0.0], f64::NAN, fov, 5.0),
        ([5.0, 0.0], f64::INFINITY, fov, 5.0),
        ([5.0, 0.0], 0.0, f64::NAN, 5.0),
        ([5.0, 0.0], 0.0, fov, f64::NAN),
        ([5.0, 0.0], 0.0, fov, 0.0),
        ([5.0, 0.0], 0.0, fov, -1.0),
    ];
    for (robot, heading_rad, fov_rad, range_m) in cases {
        let mut out = junk.clone();
        samples.visible_into(robot, heading_rad, fov_rad, range_m, &mut out);
        assert!(
            out.is_empty(),
            "{robot:?} {heading_rad} {fov_rad} {range_m}: {out:?}"
        );
    }
    // A full circle with no range limit sees every sample; no view, only
    // what is dead ahead (none here); a far-off robot sees nothing.
    let mut out = Vec::new();
    samples.visible_into([5.0, 0.0], 0.0, 10.0, f64::INFINITY, &mut out);
    assert_eq!(out.len(), samples.len());
    samples.visible_into([5.0, 0.0], 0.0, -1.0, 5.0, &mut out);
    assert!(out.is_empty(), "{out:?}");
    samples.visible_into([f64::MAX, f64::MAX], 0.0, fov, f64::INFINITY, &mut out);
    assert!(
        out.iter()
            .all(|(p, _)| p[0].is_finite() && p[1].is_finite())
    );
    assert!(BorderSamples::default().is_empty());
}
