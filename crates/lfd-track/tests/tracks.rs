//! Track files: the shipped ones are fresh and valid, bad files are
//! refused with the file and the reason, the geometry answers right, and
//! the generator is seeded.

use std::path::PathBuf;

use lfd_track::generate::{GenerateOptions, generate};
use lfd_track::schema::{TRACK_SCHEMA_PATH, schema_text, track_schema};
use lfd_track::shipped::{
    SHIPPED_TRACKS, SIMPLIFIED_RACETRACK_LENGTH_M, header, simplified_racetrack, thesis_racetrack,
};
use lfd_track::{Error, THESIS_ROBOT_RADIUS_M, Track};

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fresh(path: &str, want: &str) {
    let file = repo_root().join(path);
    if std::env::var_os("LFD_UPDATE_TRACKS").is_some() {
        let tmp = file.with_extension("tmp");
        std::fs::write(&tmp, want).expect("write temp");
        std::fs::rename(&tmp, &file).expect("rename into place");
    }
    let got = std::fs::read_to_string(&file).unwrap_or_default();
    assert!(
        got == want,
        "{path} is stale; regenerate with LFD_UPDATE_TRACKS=1 cargo test -p lfd-track --test tracks"
    );
}

#[test]
fn shipped_tracks_and_the_schema_are_fresh() {
    let thesis = thesis_racetrack().expect("thesis track");
    let simple = simplified_racetrack().expect("simplified track");
    fresh(
        "tracks/thesis-racetrack.toml",
        &thesis.to_toml(&header("The racetrack of thesis 6.2 (ALGORITHMS 10.4).")),
    );
    fresh(
        "tracks/simplified-racetrack.toml",
        &simple.to_toml(&header(
            "The simplified racetrack of thesis 7.2 (ALGORITHMS 10.5).",
        )),
    );
    for (k, path) in lfd_track::shipped::THESIS_PRIMITIVE_PATHS
        .iter()
        .enumerate()
    {
        let t = lfd_track::shipped::thesis_primitive_track(k)
            .expect("three primitives")
            .expect("section");
        fresh(
            path,
            &t.to_toml(&header(
                "A primitive's subset of the thesis 6.2 racetrack (ALGORITHMS 10.4).",
            )),
        );
    }
    fresh(TRACK_SCHEMA_PATH, &schema_text(&track_schema()));
}

#[test]
fn shipped_tracks_parse_validate_and_fit_the_thesis_robot() {
    let schema = track_schema();
    for (path, text) in SHIPPED_TRACKS {
        let track = Track::parse(path, text).unwrap_or_else(|e| panic!("{e}"));
        track
            .check_robot(path, THESIS_ROBOT_RADIUS_M)
            .expect("fits the robot");
        let doc: toml::Value = toml::from_str(text).expect("TOML");
        let json = serde_json::to_value(&doc).expect("JSON");
        let errors = lfd_testkit::errors(&schema, &json);
        assert!(errors.is_empty(), "{path}: {errors:?}");
        // The file is the track to 0.1 mm: writing it again changes nothing.
        let again = Track::parse(path, &track.to_toml("x")).expect("round trip");
        assert_eq!(again.to_toml("x"), track.to_toml("x"));
    }
    let simple = Track::parse(SHIPPED_TRACKS[4].0, SHIPPED_TRACKS[4].1).expect("parse");
    assert!(
        (simple.length_m() - SIMPLIFIED_RACETRACK_LENGTH_M).abs() < 1e-3,
        "{}",
        simple.length_m()
    );
    let thesis = Track::parse(SHIPPED_TRACKS[0].0, SHIPPED_TRACKS[0].1).expect("parse");
    let want = 10.0 + 3.5 * std::f64::consts::PI;
    assert!(
        (thesis.length_m() - want).abs() < 0.01,
        "{}",
        thesis.length_m()
    );
    let (_, heading) = thesis.start_pose();
    assert!(
        (heading.abs() - std::f64::consts::PI).abs() < 1e-9,
        "{heading}"
    );
}

fn text(width_m: f64, points: &str) -> String {
    format!("version = 1\nname = \"t\"\nwidth_m = {width_m}\ncentreline_m = {points}\n")
}

fn refused(file_text: &str) -> String {
    match Track::parse("bad.toml", file_text) {
        Ok(t) => panic!("accepted: {t:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn malformed_files_are_refused_with_file_and_line() {
    let e =
        refused("version = 1\nname = \"t\"\nwidth_m = 1.5\ncentreline_m = [[0, \"a\"], [1, 0]]\n");
    assert!(e.starts_with("bad.toml:4:"), "{e}");
    let e = refused("version = 1\nname = \"t\"\nwidth = 1.5\n");
    assert!(e.starts_with("bad.toml:3:") && e.contains("width"), "{e}");
    let e = refused(
        "version = 7\nname = \"t\"\nwidth_m = 1.5\ncentreline_m = [[0.0, 0.0], [1.0, 0.0]]\n",
    );
    assert!(
        e.starts_with("bad.toml:1:") && e.contains("version 1"),
        "{e}"
    );
    let e = refused("version = 1\nname = \"t\"\nwidth_m = 1.5\ncentreline_m = [[0.0, 0.0, 3.0]]\n");
    assert!(e.starts_with("bad.toml:4:"), "{e}");
    let e = refused("not toml [");
    assert!(e.starts_with("bad.toml:1:"), "{e}");
}

#[test]
fn invalid_geometry_is_refused_naming_the_point() {
    let e = refused(&text(1.5, "[[0.0, 0.0]]"));
    assert!(e.contains("at least 2"), "{e}");
    let e = refused(&text(0.0, "[[0.0, 0.0], [1.0, 0.0]]"));
    assert!(e.contains("width_m"), "{e}");
    let e = refused(&text(1.5, "[[0.0, 0.0], [nan, 0.0]]"));
    assert!(e.contains("point 1") && e.contains("not finite"), "{e}");
    let e = refused(&text(
        1.5,
        "[[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0]]",
    ));
    assert!(e.contains("points 1 and 2 are the same point"), "{e}");
    // A right-angle corner of 0.2 m legs bends tighter than 0.75 m.
    let e = refused(&text(1.5, "[[0.0, 0.0], [0.2, 0.0], [0.2, 0.2]]"));
    assert!(e.contains("bends at point 1") && e.contains("folds"), "{e}");
    // A figure crossing itself (long legs, gentle corners).
    let e = refused(&text(
        0.5,
        "[[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [5.0, 5.0], [5.0, -5.0]]",
    ));
    assert!(e.contains("crosses itself"), "{e}");
    // A spiral whose last leg runs 1 m beside its first on a 1.5 m track.
    let e = refused(&text(
        1.5,
        "[[0.0, 0.0], [10.0, 0.0], [10.0, 3.0], [0.0, 3.0], [0.0, 1.0], [8.0, 1.0]]",
    ));
    assert!(
        e.contains("overlaps itself") && e.contains("less than the width"),
        "{e}"
    );
    // Closed tracks may not repeat their first point.
    let closed = "version = 1\nname = \"t\"\nclosed = true\nwidth_m = 1.0\n\
                  centreline_m = [[0.0, 0.0], [5.0, 0.0], [5.0, 5.0], [0.0, 0.0]]\n";
    let e = refused(closed);
    assert!(e.contains("joins its last point to its first"), "{e}");
}

#[test]
fn a_track_narrower_than_the_robot_is_refused() {
    let t = Track::parse("narrow.toml", &text(0.6, "[[0.0, 0.0], [3.0, 0.0]]")).expect("parse");
    let e = t
        .check_robot("narrow.toml", THESIS_ROBOT_RADIUS_M)
        .expect_err("0.6 m is not wider than 0.6 m");
    assert!(
        matches!(&e, Error::Invalid { file, .. } if file == "narrow.toml"),
        "{e:?}"
    );
    assert!(e.to_string().contains("not wider than the robot"), "{e}");
    t.check_robot("narrow.toml", 0.29)
        .expect("a smaller robot fits");
}

#[test]
fn projection_progress_side_and_containment() {
    let t =
        Track::parse("s.toml", &text(1.5, "[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]]")).expect("parse");
    assert!((t.length_m() - 8.0).abs() < 1e-12);
    let p = t.project([1.0, 0.5]).expect("finite");
    assert!(
        (p.progress_m - 1.0).abs() < 1e-12 && (p.lateral_m - 0.5).abs() < 1e-12,
        "{p:?}"
    );
    let p = t.project([4.5, 2.0]).expect("finite");
    // Driving north along x = 4, x = 4.5 is on the right.
    assert!(
        (p.progress_m - 6.0).abs() < 1e-12 && (p.lateral_m + 0.5).abs() < 1e-12,
        "{p:?}"
    );
    assert!(t.project([f64::NAN, 0.0]).is_none());
    // 0.75 m half width less the 0.3 m radius leaves 0.45 m either side.
    assert!(t.contains([2.0, 0.44], THESIS_ROBOT_RADIUS_M));
    assert!(!t.contains([2.0, -0.46], THESIS_ROBOT_RADIUS_M));
    let (left, right) = t.borders_m();
    assert_eq!(left[0], [0.0, 0.75]);
    assert_eq!(right[0], [0.0, -0.75]);
    // At the corner the mitre sits on the diagonal.
    assert!(
        (left[1][0] - 3.25).abs() < 1e-12 && (left[1][1] - 0.75).abs() < 1e-12,
        "{left:?}"
    );
}

#[test]
fn a_closed_circle_is_a_loop() {
    let n = 120;
    let points: Vec<String> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            format!("[{:?}, {:?}]", 3.0 * a.cos(), 3.0 * a.sin())
        })
        .collect();
    let file = format!(
        "version = 1\nname = \"ring\"\nclosed = true\nwidth_m = 1.5\ncentreline_m = [{}]\n",
        points.join(", ")
    );
    let t = Track::parse("ring.toml", &file).expect("a ring is a track");
    assert!((t.length_m() - std::f64::consts::TAU * 3.0).abs() < 0.01);
    let p = t.project([0.0, -3.0]).expect("finite");
    assert!(p.lateral_m.abs() < 1e-3 && (p.progress_m - 0.75 * t.length_m()).abs() < 0.01);
    // Inside the ring is the left of a counter-clockwise loop.
    assert!(t.project([2.5, 0.1]).expect("finite").lateral_m > 0.0);
}

#[test]
fn the_generator_is_seeded_and_its_tracks_are_valid() {
    let o = GenerateOptions::default();
    let (_, a) = generate(7, &o).expect("seed 7");
    let (_, b) = generate(7, &o).expect("seed 7 again");
    let (_, c) = generate(8, &o).expect("seed 8");
    assert_eq!(a.to_toml(""), b.to_toml(""));
    assert_ne!(a.to_toml(""), c.to_toml(""));
    for seed in 0..40 {
        let (pieces, t) = generate(seed, &o).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert!(
            (t.length_m() - o.length_m).abs() < 0.01,
            "seed {seed}: {}",
            t.length_m()
        );
        assert!(pieces.len() >= 3, "seed {seed}: {pieces:?}");
        // What it writes reads back as a track that fits the thesis robot.
        let again = Track::parse("g.toml", &t.to_toml("g")).expect("reads back");
        again
            .check_robot("g.toml", THESIS_ROBOT_RADIUS_M)
            .expect("fits");
    }
    let bad = GenerateOptions {
        radius_m: (0.5, 1.0),
        ..GenerateOptions::default()
    };
    let e = generate(1, &bad).expect_err("radius below half the width");
    assert!(e.to_string().contains("radius_m"), "{e}");
}

#[test]
fn points_along_the_centreline_follow_its_arc_length() {
    let t = lfd_track::Track::new(
        "t",
        "l",
        "",
        false,
        1.5,
        vec![[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]],
    )
    .expect("track");
    assert_eq!(t.point_at(0.0), Some([0.0, 0.0]));
    assert_eq!(t.point_at(2.5), Some([2.5, 0.0]));
    assert_eq!(t.point_at(4.0), Some([4.0, 0.0]));
    assert_eq!(t.point_at(5.5), Some([4.0, 1.5]));
    // Clamped to the ends of an open track; nothing for NaN.
    assert_eq!(t.point_at(-1.0), Some([0.0, 0.0]));
    assert_eq!(t.point_at(100.0), Some([4.0, 3.0]));
    assert_eq!(t.point_at(f64::NAN), None);
    // A point's own progress comes back from the projection.
    for s in [0.3, 1.7, 4.2, 6.9] {
        let p = t.point_at(s).expect("point");
        let q = t.project(p).expect("projects");
        assert!(
            (q.progress_m - s).abs() < 1e-9 && q.lateral_m.abs() < 1e-9,
            "{s}: {q:?}"
        );
    }
    // A closed loop wraps round.
    let square = lfd_track::Track::new(
        "s",
        "square",
        "",
        true,
        1.5,
        vec![[0.0, 0.0], [5.0, 0.0], [5.0, 5.0], [0.0, 5.0]],
    )
    .expect("loop");
    assert_eq!(square.point_at(21.0), Some([1.0, 0.0]));
    assert_eq!(square.point_at(-1.0), Some([0.0, 1.0]));
}

/// The primitives' subsets (thesis Fig. 6.2) are stretches of the thesis
/// racetrack: every point lies on its centreline, in order, over the
/// stretch chosen; a section outside the track is refused.
#[test]
fn the_primitive_subsets_are_stretches_of_the_thesis_racetrack() {
    let full = thesis_racetrack().expect("thesis track");
    let lengths = [1.0 + std::f64::consts::PI, 2.5, 1.0 + std::f64::consts::PI];
    for (k, want) in lengths.iter().enumerate() {
        let t = lfd_track::shipped::thesis_primitive_track(k)
            .expect("three")
            .expect("section");
        assert!(!t.closed());
        assert!((t.length_m() - want).abs() < 0.01, "{k}: {}", t.length_m());
        let mut last = -1.0;
        for p in t.centreline_m() {
            let q = full.project(*p).expect("finite");
            assert!(q.lateral_m.abs() < 1e-6, "{k}: {p:?} {q:?}");
            assert!(q.progress_m > last - 1e-9, "{k}: in order");
            last = q.progress_m;
        }
    }
    assert!(lfd_track::shipped::thesis_primitive_track(3).is_none());
    for (a, b) in [(-1.0, 2.0), (3.0, 2.0), (0.0, 100.0), (f64::NAN, 1.0)] {
        let e = full
            .section("x.toml", "x", "x", a, b)
            .expect_err("outside")
            .to_string();
        assert!(e.contains("x.toml") && e.contains("section"), "{e}");
    }
}
