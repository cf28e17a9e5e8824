//! The tracks the studies use, laid out by this code and written to
//! `tracks/` (a test checks the files are what this code lays out;
//! regenerate with `LFD_UPDATE_TRACKS=1 cargo test -p lfd-track --test tracks`).
//!
//! Neither shape is given in the thesis's text (its Figs. 6.2 and 7.1 are
//! not in `reference/thesis.txt`), so both are project choices made from
//! what the text does say, written down in ARCHITECTURE.md:
//! - [`thesis_racetrack`] (chapter 6, line 1426): 1.5 m wide for the
//!   robot radius of 0.3 m; an open track with right turns, straights and
//!   left turns, the three primitives the study demonstrates (line 1457),
//!   driven "right to left" (line 1475), so it starts heading -x.
//! - [`simplified_racetrack`] (chapter 7, line 1788): 10.34 m long, "a
//!   simplified, earlier version" of the chapter 6 track: a straight, one
//!   left and one right bend, a straight; the width is not given, and is
//!   taken as chapter 6's 1.5 m.

use std::f64::consts::FRAC_PI_2;

use crate::generate::{Piece, lay_out};
use crate::{Error, Track};

/// Repository path of the thesis racetrack's file.
pub const THESIS_RACETRACK_PATH: &str = "tracks/thesis-racetrack.toml";
/// Repository paths of the thesis racetrack's primitive subsets (thesis
/// Fig. 6.2, left), in [`THESIS_PRIMITIVES`] order.
pub const THESIS_PRIMITIVE_PATHS: [&str; 3] = [
    "tracks/thesis-racetrack-right.toml",
    "tracks/thesis-racetrack-straight.toml",
    "tracks/thesis-racetrack-left.toml",
];

/// The chapter 6 study's motion primitives (thesis line 1457): turn right,
/// go straight, turn left.
pub const THESIS_PRIMITIVES: [&str; 3] = ["right", "straight", "left"];

/// How far a turn's subset reaches along the straights either side of its
/// bend, m (project choice: room to line up before the bend and to
/// straighten after it).
pub const PRIMITIVE_LEAD_M: f64 = 0.5;

/// Repository path of the simplified racetrack's file.
pub const SIMPLIFIED_RACETRACK_PATH: &str = "tracks/simplified-racetrack.toml";

/// Length of the simplified racetrack (thesis line 1788), m.
pub const SIMPLIFIED_RACETRACK_LENGTH_M: f64 = 10.34;

/// Width of the thesis's racetrack (line 1426), m.
pub const THESIS_TRACK_WIDTH_M: f64 = 1.5;

/// The shipped track files, compiled in: (path, text).
pub const SHIPPED_TRACKS: [(&str, &str); 5] = [
    (
        THESIS_RACETRACK_PATH,
        include_str!("../../../tracks/thesis-racetrack.toml"),
    ),
    (
        THESIS_PRIMITIVE_PATHS[0],
        include_str!("../../../tracks/thesis-racetrack-right.toml"),
    ),
    (
        THESIS_PRIMITIVE_PATHS[1],
        include_str!("../../../tracks/thesis-racetrack-straight.toml"),
    ),
    (
        THESIS_PRIMITIVE_PATHS[2],
        include_str!("../../../tracks/thesis-racetrack-left.toml"),
    ),
    (
        SIMPLIFIED_RACETRACK_PATH,
        include_str!("../../../tracks/simplified-racetrack.toml"),
    ),
];

fn straight(length_m: f64) -> Piece {
    Piece::Straight { length_m }
}

fn arc(radius_m: f64, angle_rad: f64) -> Piece {
    Piece::Arc {
        radius_m,
        angle_rad,
    }
}

/// The pieces of the chapter 6 racetrack: about 21 m, two right and two
/// left quarter turns between straights.
pub fn thesis_racetrack_pieces() -> Vec<Piece> {
    vec![
        straight(2.5),
        arc(2.0, -FRAC_PI_2),
        straight(2.0),
        arc(2.0, FRAC_PI_2),
        straight(1.5),
        arc(1.5, FRAC_PI_2),
        straight(1.5),
        arc(1.5, -FRAC_PI_2),
        straight(2.5),
    ]
}

/// The chapter 6 racetrack, laid out from (0, 0) heading -x.
pub fn thesis_racetrack() -> Result<Track, Error> {
    Track::new(
        THESIS_RACETRACK_PATH,
        "thesis-racetrack",
        "The racetrack of thesis 6.2 as the text allows (1.5 m wide; right, straight and left \
         stretches; driven right to left): a project choice, see ARCHITECTURE.md",
        false,
        THESIS_TRACK_WIDTH_M,
        lay_out([0.0, 0.0], std::f64::consts::PI, &thesis_racetrack_pieces()),
    )
}

/// The subset of the chapter 6 racetrack where primitive `k`
/// ([`THESIS_PRIMITIVES`]) is demonstrated and evaluated (thesis lines
/// 1461 and 1475, Fig. 6.2, whose figure the text does not hold; project
/// choice): right, the first (right) bend with [`PRIMITIVE_LEAD_M`] of
/// straight either side; straight, the first straight, where every run
/// starts; left, the first left bend with the same lead. `None` for `k`
/// beyond the three.
pub fn thesis_primitive_track(k: usize) -> Option<Result<Track, Error>> {
    let name = THESIS_PRIMITIVES.get(k)?;
    let pieces = thesis_racetrack_pieces();
    // Where each piece starts along the track.
    let mut starts = vec![0.0];
    for p in &pieces {
        starts.push(starts[starts.len() - 1] + p.length_m());
    }
    let (from_m, to_m) = match k {
        0 => (starts[1] - PRIMITIVE_LEAD_M, starts[2] + PRIMITIVE_LEAD_M),
        1 => (starts[0], starts[1]),
        _ => (starts[3] - PRIMITIVE_LEAD_M, starts[4] + PRIMITIVE_LEAD_M),
    };
    Some(thesis_racetrack().and_then(|t| {
        t.section(
            THESIS_PRIMITIVE_PATHS[k],
            &format!("thesis-racetrack-{name}"),
            &format!(
                "The `{name}` primitive's subset of the thesis 6.2 racetrack ({from_m:.2} m to \
                 {to_m:.2} m along it; Fig. 6.2): a project choice, see ARCHITECTURE.md"
            ),
            from_m,
            to_m,
        )
    }))
}

/// The pieces of the chapter 7 track; the last straight makes the laid-out
/// centreline exactly [`SIMPLIFIED_RACETRACK_LENGTH_M`] long.
pub fn simplified_racetrack_pieces() -> Vec<Piece> {
    let mut pieces = vec![
        straight(2.0),
        arc(1.5, FRAC_PI_2),
        straight(1.5),
        arc(1.5, -FRAC_PI_2),
    ];
    let so_far = polyline_length(&lay_out([0.0, 0.0], 0.0, &pieces));
    pieces.push(straight(SIMPLIFIED_RACETRACK_LENGTH_M - so_far));
    pieces
}

/// The chapter 7 track, laid out from (0, 0) heading +x.
pub fn simplified_racetrack() -> Result<Track, Error> {
    Track::new(
        SIMPLIFIED_RACETRACK_PATH,
        "simplified-racetrack",
        "The simplified racetrack of thesis 7.2 (10.34 m; one left and one right bend): a \
         project choice of shape, see ARCHITECTURE.md",
        false,
        THESIS_TRACK_WIDTH_M,
        lay_out([0.0, 0.0], 0.0, &simplified_racetrack_pieces()),
    )
}

fn polyline_length(points: &[crate::Point]) -> f64 {
    points.windows(2).map(|w| crate::dist(w[0], w[1])).sum()
}

/// The header comment of a shipped file.
pub fn header(what: &str) -> String {
    format!(
        "{what}\nLaid out by crates/lfd-track/src/shipped.rs; do not edit: regenerate with\n\
         LFD_UPDATE_TRACKS=1 cargo test -p lfd-track --test tracks"
    )
}
