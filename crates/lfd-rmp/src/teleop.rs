//! Incremental teleoperation, the thesis's way of driving a demonstration:
//! keys raise or lower the translational and rotational speed setpoints in
//! fixed increments, space stops. Plus a small text format of timed inputs
//! ([`TeleopScript`]) for tests and programmed teachers.
//!
//! Pure: the state machine is fed inputs and hands back the setpoint; the
//! caller decides when to send it. `lfd-teleop` drives the bus through it and
//! the simulated teachers drive the in-process plant through it, so a
//! programmed teacher is held to what a person at the keyboard can do.
//!
//! # Script format
//!
//! One event per line, `#` starts a comment, blank lines are ignored. Each
//! event is a time in seconds from the start (non-negative, never earlier
//! than the previous event) and an action:
//!
//! ```text
//! # drive forward, turn left a little, stop
//! 0.0  key up          # up|down|left|right|space, as on the keyboard
//! 0.5  key up
//! 2.0  key left
//! 3.0  set 0.30 -0.20  # absolute setpoint: v (m/s), omega (rad/s)
//! 5.0  key space       # stop (zero setpoint)
//! 6.0  end             # send zero and finish
//! ```
//!
//! `end` is optional; without it the last setpoint is held until the caller
//! stops (a duration or a signal). Nothing may follow `end`.

use serde::{Deserialize, Serialize};

use crate::command::MotionCommand;
use crate::profile::RobotProfile;

/// Why a teleoperation setting or script was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TeleopError {
    /// A script line did not parse or broke an ordering rule.
    #[error("{source_name}:{line}: {message}")]
    Script {
        /// Where the script came from (a path), for the message.
        source_name: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// An increment or limit out of range.
    #[error("teleop setting `{field}` = {value} is invalid: {reason}")]
    InvalidSetting {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
}

/// A key of the incremental teleoperation interface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TeleopKey {
    /// Raise translational speed by one increment.
    Up,
    /// Lower translational speed by one increment (below zero is reverse).
    Down,
    /// Raise rotational speed (counter-clockwise) by one increment.
    Left,
    /// Lower rotational speed (towards clockwise) by one increment.
    Right,
    /// Stop: both setpoints to zero.
    Space,
}

impl TeleopKey {
    /// The key's name in scripts and logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Up => "up",
            Self::Down => "down",
            Self::Left => "left",
            Self::Right => "right",
            Self::Space => "space",
        }
    }

    fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "up" => Self::Up,
            "down" => Self::Down,
            "left" => Self::Left,
            "right" => Self::Right,
            "space" => Self::Space,
            _ => return None,
        })
    }
}

/// One input to the teleoperation state machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TeleopInput {
    /// A key press.
    Key(TeleopKey),
    /// An absolute setpoint (clamped to the limits).
    Set(MotionCommand),
    /// The teacher is done: stop and finish.
    End,
}

/// The fixed step sizes of the keys.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TeleopIncrements {
    /// Translational step (m/s) of up/down.
    pub dv_mps: f64,
    /// Rotational step (rad/s) of left/right.
    pub domega_radps: f64,
}

impl Default for TeleopIncrements {
    /// 0.05 m/s and 0.1 rad/s, the defaults of `lfd-teleop`.
    fn default() -> Self {
        Self {
            dv_mps: 0.05,
            domega_radps: 0.1,
        }
    }
}

/// The setpoint ranges. Zero must lie inside both, so stop means stop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TeleopLimits {
    /// Lowest translational setpoint (m/s), at most 0.
    pub min_velocity_mps: f64,
    /// Highest translational setpoint (m/s), at least 0.
    pub max_velocity_mps: f64,
    /// Lowest rotational setpoint (rad/s), at most 0.
    pub min_turn_radps: f64,
    /// Highest rotational setpoint (rad/s), at least 0.
    pub max_turn_radps: f64,
}

impl TeleopLimits {
    /// The profile's symmetric limits: +-`max_speed_mps`, +-`max_turn_rate_radps`.
    pub fn from_profile(profile: &RobotProfile) -> Self {
        Self {
            min_velocity_mps: -profile.max_speed_mps,
            max_velocity_mps: profile.max_speed_mps,
            min_turn_radps: -profile.max_turn_rate_radps,
            max_turn_radps: profile.max_turn_rate_radps,
        }
    }

    /// Clamps a command into the ranges; NaN becomes 0.
    pub fn clamp(&self, cmd: MotionCommand) -> MotionCommand {
        let c = |x: f64, lo: f64, hi: f64| if x.is_nan() { 0.0 } else { x.clamp(lo, hi) };
        MotionCommand {
            velocity_mps: c(
                cmd.velocity_mps,
                self.min_velocity_mps,
                self.max_velocity_mps,
            ),
            turn_radps: c(cmd.turn_radps, self.min_turn_radps, self.max_turn_radps),
        }
    }

    fn validate(&self) -> Result<(), TeleopError> {
        let checks: [(&'static str, f64, bool); 4] = [
            ("min_velocity_mps", self.min_velocity_mps, true),
            ("max_velocity_mps", self.max_velocity_mps, false),
            ("min_turn_radps", self.min_turn_radps, true),
            ("max_turn_radps", self.max_turn_radps, false),
        ];
        for (field, value, is_min) in checks {
            let ok = value.is_finite() && if is_min { value <= 0.0 } else { value >= 0.0 };
            if !ok {
                return Err(TeleopError::InvalidSetting {
                    field,
                    value,
                    reason: if is_min {
                        "must be finite and at most 0"
                    } else {
                        "must be finite and at least 0"
                    },
                });
            }
        }
        Ok(())
    }
}

/// The incremental teleoperation state machine: a setpoint moved by keys in
/// fixed increments, always within the limits.
///
/// Keys move the setpoint along the lattice of whole increments: from a
/// setpoint between two steps (after a `set`), up goes to the next step above
/// and down to the next step below, so repeated presses never accumulate
/// rounding and down after up returns exactly to where it was (zero is
/// exactly zero).
#[derive(Debug, Clone, PartialEq)]
pub struct IncrementalTeleop {
    limits: TeleopLimits,
    increments: TeleopIncrements,
    setpoint: MotionCommand,
}

/// Relative slack when deciding whether a value is on the lattice.
const LATTICE_EPS: f64 = 1e-9;

fn step_up(value: f64, step: f64) -> f64 {
    ((value / step + LATTICE_EPS).floor() + 1.0) * step
}

fn step_down(value: f64, step: f64) -> f64 {
    ((value / step - LATTICE_EPS).ceil() - 1.0) * step
}

impl IncrementalTeleop {
    /// A stopped teleop with the given ranges and step sizes.
    pub fn new(limits: TeleopLimits, increments: TeleopIncrements) -> Result<Self, TeleopError> {
        limits.validate()?;
        for (field, value) in [
            ("dv_mps", increments.dv_mps),
            ("domega_radps", increments.domega_radps),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(TeleopError::InvalidSetting {
                    field,
                    value,
                    reason: "must be a positive finite number",
                });
            }
        }
        Ok(Self {
            limits,
            increments,
            setpoint: MotionCommand::default(),
        })
    }

    /// A stopped teleop within the profile's limits.
    pub fn for_profile(
        profile: &RobotProfile,
        increments: TeleopIncrements,
    ) -> Result<Self, TeleopError> {
        Self::new(TeleopLimits::from_profile(profile), increments)
    }

    /// The current setpoint, always within the limits.
    pub fn setpoint(&self) -> MotionCommand {
        self.setpoint
    }

    /// The ranges.
    pub fn limits(&self) -> TeleopLimits {
        self.limits
    }

    /// The step sizes.
    pub fn increments(&self) -> TeleopIncrements {
        self.increments
    }

    /// Applies one key press; returns the new setpoint.
    pub fn press(&mut self, key: TeleopKey) -> MotionCommand {
        let MotionCommand {
            velocity_mps: v,
            turn_radps: w,
        } = self.setpoint;
        let TeleopIncrements {
            dv_mps,
            domega_radps,
        } = self.increments;
        let next = match key {
            TeleopKey::Up => MotionCommand {
                velocity_mps: step_up(v, dv_mps),
                turn_radps: w,
            },
            TeleopKey::Down => MotionCommand {
                velocity_mps: step_down(v, dv_mps),
                turn_radps: w,
            },
            TeleopKey::Left => MotionCommand {
                velocity_mps: v,
                turn_radps: step_up(w, domega_radps),
            },
            TeleopKey::Right => MotionCommand {
                velocity_mps: v,
                turn_radps: step_down(w, domega_radps),
            },
            TeleopKey::Space => MotionCommand::default(),
        };
        self.setpoint = self.limits.clamp(next);
        self.setpoint
    }

    /// Sets an absolute setpoint (clamped; NaN becomes 0); returns it.
    pub fn set(&mut self, cmd: MotionCommand) -> MotionCommand {
        self.setpoint = self.limits.clamp(cmd);
        self.setpoint
    }

    /// Zero setpoint.
    pub fn stop(&mut self) {
        self.setpoint = MotionCommand::default();
    }

    /// Applies any input; returns `false` for [`TeleopInput::End`] (after
    /// stopping), `true` otherwise.
    pub fn apply(&mut self, input: TeleopInput) -> bool {
        match input {
            TeleopInput::Key(k) => {
                self.press(k);
                true
            }
            TeleopInput::Set(cmd) => {
                self.set(cmd);
                true
            }
            TeleopInput::End => {
                self.stop();
                false
            }
        }
    }
}

/// One timed input of a script.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptEvent {
    /// When, from the start of the script (ns).
    pub offset_ns: u64,
    /// 1-based source line, for messages.
    pub line: usize,
    /// What happens.
    pub input: TeleopInput,
}

/// A parsed teleoperation script: events in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TeleopScript {
    events: Vec<ScriptEvent>,
}

/// The longest script offset accepted (s): about 11.5 days.
const MAX_OFFSET_S: f64 = 1.0e6;

impl TeleopScript {
    /// Parses a script (format in the module documentation). `source_name`
    /// (a path) only appears in errors, which also name the line.
    pub fn parse(text: &str, source_name: &str) -> Result<Self, TeleopError> {
        let mut events: Vec<ScriptEvent> = Vec::new();
        let mut ended = false;
        for (idx, raw_line) in text.lines().enumerate() {
            let line = idx + 1;
            let err = |message: String| TeleopError::Script {
                source_name: source_name.to_string(),
                line,
                message,
            };
            let content = raw_line.split('#').next().unwrap_or("");
            let mut words = content.split_whitespace();
            let Some(time_word) = words.next() else {
                continue;
            };
            if ended {
                return Err(err("event after `end`".into()));
            }
            let t_s: f64 = time_word
                .parse()
                .map_err(|_| err(format!("`{time_word}` is not a time in seconds")))?;
            if !(t_s.is_finite() && (0.0..=MAX_OFFSET_S).contains(&t_s)) {
                return Err(err(format!(
                    "time {time_word} s must be between 0 and {MAX_OFFSET_S} s"
                )));
            }
            let offset_ns = (t_s * 1e9).round() as u64;
            if let Some(prev) = events.last()
                && offset_ns < prev.offset_ns
            {
                return Err(err(format!(
                    "time {time_word} s is earlier than the previous event (line {})",
                    prev.line
                )));
            }
            let input = match words.next() {
                Some("key") => {
                    let name = words
                        .next()
                        .ok_or_else(|| err("`key` needs up|down|left|right|space".into()))?;
                    TeleopInput::Key(TeleopKey::from_name(name).ok_or_else(|| {
                        err(format!(
                            "unknown key `{name}` (expected up|down|left|right|space)"
                        ))
                    })?)
                }
                Some("set") => {
                    let mut number = |what: &str| -> Result<f64, TeleopError> {
                        let w = words
                            .next()
                            .ok_or_else(|| err(format!("`set` needs {what}")))?;
                        let x: f64 = w
                            .parse()
                            .map_err(|_| err(format!("{what}: `{w}` is not a number")))?;
                        if x.is_finite() {
                            Ok(x)
                        } else {
                            Err(err(format!("{what}: `{w}` is not finite")))
                        }
                    };
                    let velocity_mps = number("v_mps")?;
                    let turn_radps = number("omega_radps")?;
                    TeleopInput::Set(MotionCommand {
                        velocity_mps,
                        turn_radps,
                    })
                }
                Some("end") => {
                    ended = true;
                    TeleopInput::End
                }
                Some(other) => {
                    return Err(err(format!(
                        "unknown action `{other}` (expected key, set or end)"
                    )));
                }
                None => return Err(err("missing action after the time".into())),
            };
            if let Some(extra) = words.next() {
                return Err(err(format!("unexpected `{extra}` at end of line")));
            }
            events.push(ScriptEvent {
                offset_ns,
                line,
                input,
            });
        }
        Ok(Self { events })
    }

    /// All events in time order.
    pub fn events(&self) -> &[ScriptEvent] {
        &self.events
    }

    /// Offset of the `end` event, if the script has one.
    pub fn end_offset_ns(&self) -> Option<u64> {
        self.events
            .last()
            .filter(|e| e.input == TeleopInput::End)
            .map(|e| e.offset_ns)
    }

    /// The events due by `elapsed_ns` that were not yet returned, advancing
    /// `cursor` (start it at 0) past them.
    pub fn due(&self, cursor: &mut usize, elapsed_ns: u64) -> &[ScriptEvent] {
        let start = (*cursor).min(self.events.len());
        let n = self.events[start..]
            .iter()
            .take_while(|e| e.offset_ns <= elapsed_ns)
            .count();
        *cursor = start + n;
        &self.events[start..start + n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::command::{TURN_COMMAND_LIMIT_COUNTS, VELOCITY_COMMAND_LIMIT_COUNTS, motion_counts};
    use proptest::prelude::*;

    fn teleop() -> IncrementalTeleop {
        IncrementalTeleop::for_profile(&RobotProfile::rmp200(), TeleopIncrements::default())
            .expect("valid defaults")
    }

    /// Presses keys and checks the final setpoint.
    fn check(keys: &[TeleopKey], expected_v_mps: f64, expected_w_radps: f64) {
        let mut t = teleop();
        for &k in keys {
            t.press(k);
        }
        let s = t.setpoint();
        assert!(
            (s.velocity_mps - expected_v_mps).abs() < 1e-12
                && (s.turn_radps - expected_w_radps).abs() < 1e-12,
            "{keys:?}: got {s:?}, expected ({expected_v_mps}, {expected_w_radps})"
        );
    }

    use TeleopKey::{Down, Left, Right, Space, Up};

    #[test]
    fn keys_move_in_increments() {
        check(&[], 0.0, 0.0);
        check(&[Up], 0.05, 0.0);
        check(&[Up, Up, Up], 0.15, 0.0);
        check(&[Down, Down], -0.10, 0.0);
        check(&[Left], 0.0, 0.1);
        check(&[Right, Right, Right], 0.0, -0.3);
        check(&[Up, Left, Up, Right, Right], 0.10, -0.1);
        check(&[Up, Up, Left, Space], 0.0, 0.0);
    }

    #[test]
    fn down_after_up_returns_exactly_to_zero() {
        let mut t = teleop();
        for _ in 0..12 {
            t.press(Up);
            t.press(Left);
        }
        for _ in 0..12 {
            t.press(Down);
            t.press(Right);
        }
        assert_eq!(t.setpoint(), MotionCommand::default());
    }

    #[test]
    fn keys_saturate_at_profile_limits() {
        let p = RobotProfile::rmp200();
        check(&[Up; 100], p.max_speed_mps, 0.0);
        check(&[Down; 100], -p.max_speed_mps, 0.0);
        check(&[Left; 100], 0.0, p.max_turn_rate_radps);
        check(&[Right; 100], 0.0, -p.max_turn_rate_radps);
        // Off the saturation, one press is one step back.
        let mut keys = vec![Up; 100];
        keys.push(Down);
        check(&keys, p.max_speed_mps - 0.05, 0.0);
    }

    #[test]
    fn set_is_clamped_and_keys_step_to_the_lattice() {
        let mut t = teleop();
        assert_eq!(
            t.set(MotionCommand {
                velocity_mps: 9.0,
                turn_radps: f64::NAN
            }),
            MotionCommand {
                velocity_mps: 1.2,
                turn_radps: 0.0
            }
        );
        t.set(MotionCommand {
            velocity_mps: 0.12,
            turn_radps: -0.05,
        });
        let up = t.press(Up);
        assert!((up.velocity_mps - 0.15).abs() < 1e-12, "{up:?}");
        t.set(MotionCommand {
            velocity_mps: 0.12,
            turn_radps: -0.05,
        });
        let s = t.press(Down);
        assert!((s.velocity_mps - 0.10).abs() < 1e-12, "{s:?}");
        let s = t.press(Left);
        assert!(s.turn_radps.abs() < 1e-12, "{s:?}");
    }

    #[test]
    fn asymmetric_limits_of_the_racetrack() {
        // v in [0, 3], omega in [-5, 5] (thesis 6.2).
        let limits = TeleopLimits {
            min_velocity_mps: 0.0,
            max_velocity_mps: 3.0,
            min_turn_radps: -5.0,
            max_turn_radps: 5.0,
        };
        let mut t = IncrementalTeleop::new(
            limits,
            TeleopIncrements {
                dv_mps: 0.5,
                domega_radps: 1.0,
            },
        )
        .expect("valid");
        assert_eq!(t.press(Down).velocity_mps, 0.0);
        for _ in 0..10 {
            t.press(Up);
        }
        assert_eq!(t.setpoint().velocity_mps, 3.0);
    }

    #[test]
    fn bad_settings_are_rejected() {
        let p = RobotProfile::rmp200();
        let e = IncrementalTeleop::for_profile(
            &p,
            TeleopIncrements {
                dv_mps: 0.0,
                domega_radps: 0.1,
            },
        )
        .expect_err("zero increment");
        assert!(e.to_string().contains("dv_mps"), "{e}");
        let mut limits = TeleopLimits::from_profile(&p);
        limits.min_turn_radps = 0.5;
        let e = IncrementalTeleop::new(limits, TeleopIncrements::default())
            .expect_err("positive minimum");
        assert!(e.to_string().contains("min_turn_radps"), "{e}");
        limits.min_turn_radps = f64::NEG_INFINITY;
        assert!(IncrementalTeleop::new(limits, TeleopIncrements::default()).is_err());
    }

    #[test]
    fn end_stops() {
        let mut t = teleop();
        assert!(t.apply(TeleopInput::Key(Up)));
        assert!(!t.apply(TeleopInput::End));
        assert_eq!(t.setpoint(), MotionCommand::default());
    }

    const EXAMPLE: &str = "\
# drive forward, turn left a little, stop
0.0  key up          # comment after an event

0.5  key up
2.0  key left
3.0  set 0.30 -0.20
5.0  key space
6    end
";

    #[test]
    fn parses_the_documented_example() {
        let s = TeleopScript::parse(EXAMPLE, "ex.txt").expect("parses");
        let got: Vec<(u64, usize, TeleopInput)> = s
            .events()
            .iter()
            .map(|e| (e.offset_ns, e.line, e.input))
            .collect();
        assert_eq!(
            got,
            vec![
                (0, 2, TeleopInput::Key(Up)),
                (500_000_000, 4, TeleopInput::Key(Up)),
                (2_000_000_000, 5, TeleopInput::Key(Left)),
                (
                    3_000_000_000,
                    6,
                    TeleopInput::Set(MotionCommand {
                        velocity_mps: 0.30,
                        turn_radps: -0.20
                    })
                ),
                (5_000_000_000, 7, TeleopInput::Key(Space)),
                (6_000_000_000, 8, TeleopInput::End),
            ]
        );
        assert_eq!(s.end_offset_ns(), Some(6_000_000_000));
    }

    #[test]
    fn due_returns_each_event_once() {
        let s = TeleopScript::parse(EXAMPLE, "ex.txt").expect("parses");
        let mut cursor = 0;
        assert_eq!(s.due(&mut cursor, 0).len(), 1);
        assert_eq!(s.due(&mut cursor, 0).len(), 0);
        assert_eq!(s.due(&mut cursor, 2_999_999_999).len(), 2);
        assert_eq!(s.due(&mut cursor, 3_000_000_000).len(), 1);
        assert_eq!(s.due(&mut cursor, u64::MAX).len(), 2);
        assert!(s.due(&mut cursor, u64::MAX).is_empty());
        let mut past_end = 99;
        assert!(s.due(&mut past_end, u64::MAX).is_empty());
    }

    /// Parses `text` and checks the error names the file, the line and a
    /// fragment of the reason.
    fn check_error(text: &str, line: usize, fragment: &str) {
        let e = TeleopScript::parse(text, "bad.txt").expect_err(text);
        let msg = e.to_string();
        assert!(
            msg.starts_with(&format!("bad.txt:{line}: ")) && msg.contains(fragment),
            "{text:?}: {msg}"
        );
    }

    #[test]
    fn errors_name_file_and_line() {
        check_error("soon key up\n", 1, "not a time");
        check_error("# c\n-1 key up\n", 2, "between 0");
        check_error("NaN key up\n", 1, "between 0");
        check_error(
            "1 key up\n0.5 key down\n",
            2,
            "earlier than the previous event (line 1)",
        );
        check_error("1 key sideways\n", 1, "unknown key `sideways`");
        check_error("1 key\n", 1, "needs up");
        check_error("1 set 0.1\n", 1, "needs omega_radps");
        check_error("1 set x 0\n", 1, "v_mps: `x`");
        check_error("1 set inf 0\n", 1, "not finite");
        check_error("1 jump\n", 1, "unknown action `jump`");
        check_error("1\n", 1, "missing action");
        check_error("1 end now\n", 1, "unexpected `now`");
        check_error("1 end\n\n2 key up\n", 3, "after `end`");
    }

    #[test]
    fn script_without_end_holds() {
        let s = TeleopScript::parse("0 set 0.2 0\n", "s").expect("parses");
        assert_eq!(s.end_offset_ns(), None);
        assert!(
            TeleopScript::parse("", "s")
                .expect("parses")
                .events()
                .is_empty()
        );
    }

    fn key_strategy() -> impl Strategy<Value = TeleopInput> {
        prop_oneof![
            Just(TeleopInput::Key(Up)),
            Just(TeleopInput::Key(Down)),
            Just(TeleopInput::Key(Left)),
            Just(TeleopInput::Key(Right)),
            Just(TeleopInput::Key(Space)),
            (any::<f64>(), any::<f64>()).prop_map(|(v, w)| TeleopInput::Set(MotionCommand {
                velocity_mps: v,
                turn_radps: w
            })),
        ]
    }

    proptest! {
        #[test]
        fn setpoint_always_within_limits(inputs in proptest::collection::vec(key_strategy(), 0..200)) {
            let p = RobotProfile::rmp200();
            let mut t = teleop();
            for i in inputs {
                t.apply(i);
                let s = t.setpoint();
                prop_assert!(s.velocity_mps.abs() <= p.max_speed_mps);
                prop_assert!(s.turn_radps.abs() <= p.max_turn_rate_radps);
                let (vc, tc) = motion_counts(s, &p);
                prop_assert!(vc.abs() <= VELOCITY_COMMAND_LIMIT_COUNTS);
                prop_assert!(tc.abs() <= TURN_COMMAND_LIMIT_COUNTS);
            }
        }

        #[test]
        fn parser_never_panics(text in "[ -~\n]{0,200}") {
            let _ = TeleopScript::parse(&text, "fuzz");
        }
    }
}
