//! Tracks from pieces, and the seeded generator of open tracks.
//!
//! A track is laid out as a chain of [`Piece`]s (straights and circular
//! arcs, as a track builder lays one) sampled every [`SAMPLE_STEP_M`]
//! along the centreline. [`generate`] draws the chain from a ChaCha8
//! stream of the seed: pieces are drawn one at a time from the ranges of
//! [`GenerateOptions`], and a piece that would make the track fold, cross
//! or overlap itself is drawn again (at most [`MAX_DRAWS_PER_PIECE`] times,
//! after which the track so far ends with a straight it can take, or the
//! generator starts over from the seed's next stream). The same seed and
//! options give the same track on every machine.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};

use crate::{Error, Point, Track};

/// Centreline sample spacing of laid-out tracks, m.
pub const SAMPLE_STEP_M: f64 = 0.05;

/// Redraws of one piece before the generator gives up on it.
pub const MAX_DRAWS_PER_PIECE: usize = 50;

/// A piece of track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Piece {
    /// A straight, m.
    Straight {
        /// Length, m.
        length_m: f64,
    },
    /// A circular arc: positive angles turn left (counter-clockwise).
    Arc {
        /// Centreline radius, m.
        radius_m: f64,
        /// Turn, rad (positive left).
        angle_rad: f64,
    },
}

impl Piece {
    /// Centreline length of the piece, m.
    pub fn length_m(&self) -> f64 {
        match *self {
            Piece::Straight { length_m } => length_m,
            Piece::Arc {
                radius_m,
                angle_rad,
            } => radius_m * angle_rad.abs(),
        }
    }
}

/// Samples a chain of pieces from `start` heading `heading_rad`: the start
/// point, then a point every [`SAMPLE_STEP_M`] or less (each piece ends on
/// a sample).
pub fn lay_out(start: Point, heading_rad: f64, pieces: &[Piece]) -> Vec<Point> {
    let mut out = vec![start];
    let (mut x, mut y, mut h) = (start[0], start[1], heading_rad);
    for piece in pieces {
        let len = piece.length_m();
        let n = (len / SAMPLE_STEP_M).ceil().max(1.0) as usize;
        match *piece {
            Piece::Straight { length_m } => {
                let (x0, y0) = (x, y);
                for k in 1..=n {
                    let s = length_m * k as f64 / n as f64;
                    out.push([x0 + s * h.cos(), y0 + s * h.sin()]);
                }
                x = x0 + length_m * h.cos();
                y = y0 + length_m * h.sin();
            }
            Piece::Arc {
                radius_m,
                angle_rad,
            } => {
                let side = angle_rad.signum();
                // Centre of the turn, to the left for a left turn.
                let cx = x - side * radius_m * h.sin();
                let cy = y + side * radius_m * h.cos();
                let h0 = h;
                for k in 1..=n {
                    let a = angle_rad * k as f64 / n as f64;
                    let hk = h0 + a;
                    out.push([
                        cx + side * radius_m * hk.sin(),
                        cy - side * radius_m * hk.cos(),
                    ]);
                }
                h = h0 + angle_rad;
                x = cx + side * radius_m * h.sin();
                y = cy - side * radius_m * h.cos();
            }
        }
    }
    out
}

/// What [`generate`] draws from.
#[derive(Debug, Clone, PartialEq)]
pub struct GenerateOptions {
    /// Centreline length to reach, m (the last straight is trimmed to it).
    pub length_m: f64,
    /// Border-to-border width, m.
    pub width_m: f64,
    /// Straights' lengths, m.
    pub straight_m: (f64, f64),
    /// Arcs' centreline radii, m (the lower bound at least half the width).
    pub radius_m: (f64, f64),
    /// Arcs' turns, rad (either way).
    pub turn_rad: (f64, f64),
}

impl Default for GenerateOptions {
    /// Tracks like the thesis's racetrack (1.5 m wide, line 1426): about
    /// 20 m of straights of 1-3 m and arcs of 1.2-3 m radius turning
    /// 30-120 degrees either way (a project choice: the thesis gives no
    /// generator; these are the sizes of its primitives' right, straight
    /// and left stretches, ALGORITHMS 10.4).
    fn default() -> Self {
        Self {
            length_m: 20.0,
            width_m: 1.5,
            straight_m: (1.0, 3.0),
            radius_m: (1.2, 3.0),
            turn_rad: (30f64.to_radians(), 120f64.to_radians()),
        }
    }
}

impl GenerateOptions {
    fn check(&self) -> Result<(), String> {
        let range = |name: &str, (lo, hi): (f64, f64), min: f64| {
            if lo.is_finite() && hi.is_finite() && lo >= min && hi >= lo {
                Ok(())
            } else {
                Err(format!(
                    "`{name}` range [{lo}, {hi}] must be finite, ordered and from {min} up"
                ))
            }
        };
        if !(self.length_m.is_finite() && (1.0..=1000.0).contains(&self.length_m)) {
            return Err(format!(
                "length {} m: a generated track is 1 to 1000 m long",
                self.length_m
            ));
        }
        if !(self.width_m.is_finite() && self.width_m > 0.0) {
            return Err(format!("width {} m must be above 0", self.width_m));
        }
        range("straight_m", self.straight_m, SAMPLE_STEP_M)?;
        range("radius_m", self.radius_m, self.width_m / 2.0)?;
        range("turn_rad", self.turn_rad, 0.0)?;
        if self.turn_rad.1 > std::f64::consts::PI {
            return Err("`turn_rad` above pi: an arc turns at most half a circle".into());
        }
        Ok(())
    }
}

/// A uniform draw in `[0, 1)` (53 random bits).
fn unit(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

fn draw(rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)) -> f64 {
    lo + (hi - lo) * unit(rng)
}

/// The pieces of a generated track and the track; the track is named `generated-<seed>`.
pub fn generate(seed: u64, options: &GenerateOptions) -> Result<(Vec<Piece>, Track), Error> {
    let name = format!("generated-{seed}");
    let fail = |reason: String| Error::Invalid {
        file: name.clone(),
        reason,
    };
    options.check().map_err(fail)?;
    let title = format!(
        "Generated by `lfd track generate --seed {seed} --length-m {}`",
        options.length_m
    );
    for attempt in 0..100u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(attempt);
        if let Some(pieces) = try_generate(&mut rng, options, &name, &title) {
            let points = lay_out([0.0, 0.0], 0.0, &pieces);
            let track = Track::new(&name, &name, &title, false, options.width_m, points)?;
            return Ok((pieces, track));
        }
    }
    Err(fail(
        "no track of this length fits these options after 100 attempts: \
         allow longer straights, wider arcs or a shorter track"
            .into(),
    ))
}

fn try_generate(
    rng: &mut ChaCha8Rng,
    o: &GenerateOptions,
    name: &str,
    title: &str,
) -> Option<Vec<Piece>> {
    let valid = |pieces: &[Piece]| {
        Track::new(
            name,
            name,
            title,
            false,
            o.width_m,
            lay_out([0.0, 0.0], 0.0, pieces),
        )
        .is_ok()
    };
    // Start with a straight, so a run starts on one; an arc is always
    // followed by a straight; a piece past the length becomes the straight
    // that ends the track exactly at it.
    let mut pieces = vec![Piece::Straight {
        length_m: draw(rng, o.straight_m).min(o.length_m),
    }];
    let mut length: f64 = pieces[0].length_m();
    while length < o.length_m - 1e-9 {
        let last_is_arc = matches!(pieces.last(), Some(Piece::Arc { .. }));
        let mut placed = false;
        for _ in 0..MAX_DRAWS_PER_PIECE {
            let mut piece = if !last_is_arc && unit(rng) < 0.6 {
                let side = if unit(rng) < 0.5 { 1.0 } else { -1.0 };
                Piece::Arc {
                    radius_m: draw(rng, o.radius_m),
                    angle_rad: side * draw(rng, o.turn_rad),
                }
            } else {
                Piece::Straight {
                    length_m: draw(rng, o.straight_m),
                }
            };
            let remaining = o.length_m - length;
            if piece.length_m() > remaining {
                piece = Piece::Straight {
                    length_m: remaining,
                };
            }
            pieces.push(piece);
            if valid(&pieces) {
                length += piece.length_m();
                placed = true;
                break;
            }
            pieces.pop();
        }
        if !placed {
            return None;
        }
    }
    Some(pieces)
}
