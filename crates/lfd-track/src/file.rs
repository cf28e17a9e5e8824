//! The track file: TOML, one table, the schema of [`crate::schema`].
//!
//! ```toml
//! version = 1
//! name = "simplified-racetrack"
//! title = "..."
//! closed = false          # an open track: start at the first point, finish at the last
//! width_m = 1.5           # border to border
//! centreline_m = [[0.0, 0.0], [0.05, 0.0], ...]   # world frame, driving order
//! ```

use serde::Deserialize;
use toml::Spanned;

use crate::{Error, Point, Track};

/// The track file format's version.
pub const TRACK_FILE_VERSION: u32 = 1;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTrack {
    version: Spanned<u32>,
    name: String,
    #[serde(default)]
    title: String,
    #[serde(default)]
    closed: bool,
    width_m: f64,
    centreline_m: Vec<Spanned<Vec<f64>>>,
}

fn line_of(text: &str, byte: usize) -> usize {
    text.as_bytes()[..byte.min(text.len())]
        .iter()
        .filter(|&&c| c == b'\n')
        .count()
        + 1
}

pub(crate) fn parse(file: &str, text: &str) -> Result<Track, Error> {
    let raw: RawTrack = toml::from_str(text).map_err(|e| Error::Malformed {
        file: file.to_owned(),
        line: e.span().map_or(0, |s| line_of(text, s.start)),
        message: e.message().trim().to_owned(),
    })?;
    if *raw.version.get_ref() != TRACK_FILE_VERSION {
        return Err(Error::Malformed {
            file: file.to_owned(),
            line: line_of(text, raw.version.span().start),
            message: format!(
                "`version` = {}: this build reads track files of version {TRACK_FILE_VERSION}",
                raw.version.get_ref()
            ),
        });
    }
    let mut points: Vec<Point> = Vec::with_capacity(raw.centreline_m.len());
    for (i, p) in raw.centreline_m.iter().enumerate() {
        match p.get_ref().as_slice() {
            &[x, y] => points.push([x, y]),
            other => {
                return Err(Error::Malformed {
                    file: file.to_owned(),
                    line: line_of(text, p.span().start),
                    message: format!(
                        "centreline point {i} has {} coordinate(s): a point is [x, y]",
                        other.len()
                    ),
                });
            }
        }
    }
    Track::new(file, &raw.name, &raw.title, raw.closed, raw.width_m, points)
}

/// A coordinate to 0.1 mm, never `-0.0000`.
fn coordinate(x: f64) -> String {
    let s = format!("{x:.4}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0.0000".to_owned()
    } else {
        s
    }
}

fn quoted(s: &str) -> String {
    // TOML basic strings share JSON's escapes for the characters a name
    // or a title can hold.
    serde_json::Value::String(s.to_owned()).to_string()
}

pub(crate) fn render(track: &Track, header_comment: &str) -> String {
    let mut out = String::new();
    for line in header_comment.lines() {
        out.push_str("# ");
        out.push_str(line);
        out.push('\n');
    }
    out.push_str(&format!("version = {TRACK_FILE_VERSION}\n"));
    out.push_str(&format!("name = {}\n", quoted(track.name())));
    out.push_str(&format!("title = {}\n", quoted(track.title())));
    out.push_str(&format!("closed = {}\n", track.closed()));
    out.push_str(&format!("width_m = {:?}\n", track.width_m()));
    out.push_str("centreline_m = [\n");
    for p in track.centreline_m() {
        out.push_str(&format!(
            "  [{}, {}],\n",
            coordinate(p[0]),
            coordinate(p[1])
        ));
    }
    out.push_str("]\n");
    out
}
