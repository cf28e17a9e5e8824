//! Annotation files: the teacher's feedback on one execution.
//!
//! A file names the execution (the SHA-256 of its log and the episode
//! number), the teacher, optionally the task and operator set it was written
//! for, and a list of items. Each item is a segment, either
//! `steps = [first, last]` (step indices, inclusive) or
//! `time_s = [from, to]` (seconds since the episode's start, inclusive),
//! plus exactly one of `critique = true`, `credit = true` or
//! `operator = "name"` with `param = "..."` when the operator takes one.
//! An optional `note` carries the teacher's words and changes nothing.
//!
//! ```toml
//! version = 1
//! teacher = "alice"
//! operator_set = "positioning-table-5-3"
//!
//! [execution]
//! log_sha256 = "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08"
//! episode = 3
//!
//! [[item]]
//! steps = [40, 95]
//! operator = "turn_tightness"
//! param = "more"
//!
//! [[item]]
//! time_s = [4.0, 6.5]
//! credit = true
//! ```
//!
//! [`AnnotationFile::parse`] checks everything that can be checked without
//! the execution (shape, types, exactly-one rules, duplicate items) and
//! keeps the line of every field, so that the checks against the execution
//! and the operator set ([`crate::FeedbackSession::apply`]) can name the
//! line too. [`Annotation::to_toml`] writes the canonical form; the
//! annotation's content hash is the SHA-256 of that form, so reformatting a
//! file or editing its comments does not change the ids of the points it
//! makes.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use crate::error::{Error, Location};
use crate::ids::{is_sha256_hex, sha256_hex};
use crate::operators::malformed;

/// Version of the annotation file format this build reads and writes.
pub const ANNOTATION_VERSION: i64 = 1;

/// Which execution an annotation is about.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExecutionRef {
    /// SHA-256 (lowercase hex) of the log file holding the execution.
    pub log_sha256: String,
    /// Episode number within the log (`episode` in the file).
    pub episode_id: u64,
}

/// The part of an execution an item applies to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    /// Step indices `first..=last`.
    Steps {
        /// First step index.
        first: u64,
        /// Last step index (inclusive).
        last: u64,
    },
    /// Steps whose time since the episode start lies in `from_s..=to_s`.
    Time {
        /// Start, s.
        from_s: f64,
        /// End, s (inclusive).
        to_s: f64,
    },
}

impl std::fmt::Display for Segment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Steps { first, last } => write!(f, "steps [{first}, {last}]"),
            Self::Time { from_s, to_s } => {
                write!(f, "time_s [{}, {}]", toml_float(*from_s), toml_float(*to_s))
            }
        }
    }
}

/// One piece of feedback.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Feedback {
    /// The segment was bad (Binary Critiquing): raise the critique scales of
    /// the points that predicted it.
    Critique,
    /// The segment was good: add its points unchanged.
    Credit,
    /// Correct the segment with an advice-operator.
    Operator {
        /// Operator name.
        name: String,
        /// Its parameter, if it takes one.
        param: Option<String>,
    },
}

impl Feedback {
    /// The policy kinds that use this feedback: a critique only `bc`
    /// (Binary Critiquing raises critique scales), credit and corrections
    /// every kind but `bc` (they add points).
    pub fn policy_kinds(&self) -> Vec<lfd_policy::PolicyKind> {
        lfd_policy::PolicyKind::ALL
            .into_iter()
            .filter(|k| match self {
                Self::Critique => k.uses_critique(),
                Self::Credit | Self::Operator { .. } => k.uses_points(),
            })
            .collect()
    }

    /// `critique`, `credit` or `operator`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Self::Critique => "critique",
            Self::Credit => "credit",
            Self::Operator { .. } => "operator",
        }
    }
}

/// One item: a segment and its feedback.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    /// Where.
    pub segment: Segment,
    /// What.
    pub feedback: Feedback,
    /// The teacher's remark, if any (no effect on the result).
    pub note: Option<String>,
}

/// The content of an annotation file.
#[derive(Debug, Clone, PartialEq)]
pub struct Annotation {
    /// Who gave the feedback (recorded on every point it makes).
    pub teacher: String,
    /// Task the annotation was written for, if stated (checked when applied).
    pub task: Option<String>,
    /// Operator set the operator names refer to, if stated (checked when
    /// applied).
    pub operator_set: Option<String>,
    /// Whether operator items may overlap each other (each then adds its own
    /// corrected point for the shared steps). Other overlaps are always
    /// refused, except an operator over a critique.
    pub allow_operator_overlap: bool,
    /// The execution.
    pub execution: ExecutionRef,
    /// The items, in order (the order critiques are applied in).
    pub items: Vec<Item>,
}

/// Lines of an item's parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct ItemLines {
    pub(crate) header: usize,
    pub(crate) segment: usize,
    pub(crate) feedback: usize,
}

#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub(crate) struct Lines {
    pub(crate) task: usize,
    pub(crate) operator_set: usize,
    pub(crate) log_sha256: usize,
    pub(crate) episode: usize,
    pub(crate) items: Vec<ItemLines>,
}

/// A parsed annotation file: its content, its name and hashes, and where
/// each field was written.
#[derive(Debug, Clone, PartialEq)]
pub struct AnnotationFile {
    file: String,
    annotation: Annotation,
    file_sha256: String,
    content_sha256: String,
    lines: Lines,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAnnotation {
    version: Spanned<i64>,
    teacher: Spanned<String>,
    #[serde(default)]
    task: Option<Spanned<String>>,
    #[serde(default)]
    operator_set: Option<Spanned<String>>,
    #[serde(default)]
    allow_operator_overlap: Option<Spanned<bool>>,
    execution: Spanned<RawExecution>,
    #[serde(default)]
    item: Vec<Spanned<RawItem>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExecution {
    log_sha256: Spanned<String>,
    episode: Spanned<u64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawItem {
    #[serde(default)]
    steps: Option<Spanned<Vec<i64>>>,
    #[serde(default)]
    time_s: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    critique: Option<Spanned<bool>>,
    #[serde(default)]
    credit: Option<Spanned<bool>>,
    #[serde(default)]
    operator: Option<Spanned<String>>,
    #[serde(default)]
    param: Option<Spanned<String>>,
    #[serde(default)]
    note: Option<Spanned<String>>,
}

impl AnnotationFile {
    /// Parses and checks an annotation file. `file` is the name errors show.
    pub fn parse(file: &str, text: &str) -> Result<Self, Error> {
        let raw: RawAnnotation = toml::from_str(text).map_err(|e| malformed(file, text, &e))?;
        let line = |span: std::ops::Range<usize>| crate::error::line_of(text, span.start);
        let at = |span: std::ops::Range<usize>| Location::new(file, line(span));
        if *raw.version.get_ref() != ANNOTATION_VERSION {
            return Err(Error::UnsupportedVersion {
                at: at(raw.version.span()),
                what: "annotation",
                found: *raw.version.get_ref(),
                supported: ANNOTATION_VERSION,
            });
        }
        let non_empty = |s: &Spanned<String>, field: &'static str| {
            if s.get_ref().trim().is_empty() {
                Err(Error::InvalidValue {
                    at: at(s.span()),
                    field,
                    reason: "must not be empty".to_owned(),
                })
            } else {
                Ok(s.get_ref().clone())
            }
        };
        let teacher = non_empty(&raw.teacher, "teacher")?;
        let task = raw
            .task
            .as_ref()
            .map(|t| non_empty(t, "task"))
            .transpose()?;
        let operator_set = raw
            .operator_set
            .as_ref()
            .map(|t| non_empty(t, "operator_set"))
            .transpose()?;
        let exec = raw.execution.get_ref();
        let hash = exec.log_sha256.get_ref();
        if !is_sha256_hex(hash) {
            return Err(Error::InvalidValue {
                at: at(exec.log_sha256.span()),
                field: "log_sha256",
                reason: format!("`{hash}` is not a SHA-256 (64 hex digits)"),
            });
        }
        let mut lines = Lines {
            task: raw.task.as_ref().map_or(0, |t| line(t.span())),
            operator_set: raw.operator_set.as_ref().map_or(0, |t| line(t.span())),
            log_sha256: line(exec.log_sha256.span()),
            episode: line(exec.episode.span()),
            items: Vec::with_capacity(raw.item.len()),
        };
        let mut items = Vec::with_capacity(raw.item.len());
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for sitem in &raw.item {
            let header = line(sitem.span());
            let hat = Location::new(file, header);
            let (item, item_lines) = parse_item(sitem.get_ref(), &hat, &line, &at)?;
            let key = format!("{}|{:?}", item.segment, item.feedback);
            if let Some(&first_line) = seen.get(&key) {
                return Err(Error::DuplicateItem {
                    at: hat,
                    first_line,
                });
            }
            seen.insert(key, header);
            items.push(item);
            lines.items.push(ItemLines {
                header,
                ..item_lines
            });
        }
        let annotation = Annotation {
            teacher,
            task,
            operator_set,
            allow_operator_overlap: raw
                .allow_operator_overlap
                .as_ref()
                .is_some_and(|b| *b.get_ref()),
            execution: ExecutionRef {
                log_sha256: hash.to_ascii_lowercase(),
                episode_id: *exec.episode.get_ref(),
            },
            items,
        };
        let content_sha256 = sha256_hex(annotation.to_toml().as_bytes());
        Ok(Self {
            file: file.to_owned(),
            annotation,
            file_sha256: sha256_hex(text.as_bytes()),
            content_sha256,
            lines,
        })
    }

    /// Writes `annotation` in canonical form and parses it back under the
    /// name `file`: the path a program (review page, programmed teacher)
    /// takes, so its annotations pass exactly the checks a hand-written
    /// file does.
    pub fn from_annotation(file: &str, annotation: &Annotation) -> Result<Self, Error> {
        Self::parse(file, &annotation.to_toml())
    }

    /// The content.
    pub fn annotation(&self) -> &Annotation {
        &self.annotation
    }

    /// The file name given to the parser.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// SHA-256 (hex) of the file's bytes, as read.
    pub fn file_sha256(&self) -> &str {
        &self.file_sha256
    }

    /// SHA-256 (hex) of the canonical form ([`Annotation::to_toml`]): the
    /// annotation's identity, from which point ids are derived.
    pub fn content_sha256(&self) -> &str {
        &self.content_sha256
    }

    /// Line of item `index`'s `[[item]]` header (0 if there is no such item).
    pub fn item_line(&self, index: usize) -> usize {
        self.lines.items.get(index).map_or(0, |l| l.header)
    }

    pub(crate) fn lines(&self) -> &Lines {
        &self.lines
    }

    pub(crate) fn at(&self, line: usize) -> Location {
        Location::new(&self.file, line)
    }
}

fn parse_item(
    raw: &RawItem,
    hat: &Location,
    line: &dyn Fn(std::ops::Range<usize>) -> usize,
    at: &dyn Fn(std::ops::Range<usize>) -> Location,
) -> Result<(Item, ItemLines), Error> {
    let present = |names: &[(&'static str, bool)]| {
        let found: Vec<&str> = names.iter().filter(|(_, p)| *p).map(|(n, _)| *n).collect();
        if found.is_empty() {
            "none".to_owned()
        } else {
            found.join(", ")
        }
    };
    let segment_found = present(&[
        ("steps", raw.steps.is_some()),
        ("time_s", raw.time_s.is_some()),
    ]);
    let (segment, segment_line) = match (&raw.steps, &raw.time_s) {
        (Some(s), None) => {
            let v = s.get_ref();
            if v.len() != 2 || v[0] < 0 || v[1] < 0 || v[0] > v[1] {
                return Err(Error::InvalidValue {
                    at: at(s.span()),
                    field: "steps",
                    reason: format!(
                        "needs [first, last], step indices with 0 <= first <= last; found {v:?}"
                    ),
                });
            }
            (
                Segment::Steps {
                    first: v[0] as u64,
                    last: v[1] as u64,
                },
                line(s.span()),
            )
        }
        (None, Some(t)) => {
            let v = t.get_ref();
            let ok = v.len() == 2 && v.iter().all(|x| x.is_finite() && *x >= 0.0) && v[0] <= v[1];
            if !ok {
                return Err(Error::InvalidValue {
                    at: at(t.span()),
                    field: "time_s",
                    reason: format!(
                        "needs [from, to], seconds since the episode start with 0 <= from <= to; \
                         found {v:?}"
                    ),
                });
            }
            // -0.0 is written as 0.0, so the canonical form is unique.
            (
                Segment::Time {
                    from_s: v[0] + 0.0,
                    to_s: v[1] + 0.0,
                },
                line(t.span()),
            )
        }
        _ => {
            return Err(Error::SegmentChoice {
                at: hat.clone(),
                found: segment_found,
            });
        }
    };
    let flag = |f: &Spanned<bool>, field: &'static str| {
        if *f.get_ref() {
            Ok(line(f.span()))
        } else {
            Err(Error::InvalidValue {
                at: at(f.span()),
                field,
                reason: format!("write `{field} = true`, or leave the item out"),
            })
        }
    };
    let (feedback, feedback_line) = match (&raw.critique, &raw.credit, &raw.operator) {
        (Some(c), None, None) => (Feedback::Critique, flag(c, "critique")?),
        (None, Some(c), None) => (Feedback::Credit, flag(c, "credit")?),
        (None, None, Some(op)) => {
            if op.get_ref().trim().is_empty() {
                return Err(Error::InvalidValue {
                    at: at(op.span()),
                    field: "operator",
                    reason: "must not be empty".to_owned(),
                });
            }
            (
                Feedback::Operator {
                    name: op.get_ref().clone(),
                    param: raw.param.as_ref().map(|p| p.get_ref().clone()),
                },
                line(op.span()),
            )
        }
        _ => {
            return Err(Error::FeedbackChoice {
                at: hat.clone(),
                found: present(&[
                    ("critique", raw.critique.is_some()),
                    ("credit", raw.credit.is_some()),
                    ("operator", raw.operator.is_some()),
                ]),
            });
        }
    };
    if let (Some(p), false) = (&raw.param, matches!(feedback, Feedback::Operator { .. })) {
        return Err(Error::UnexpectedParameter {
            at: at(p.span()),
            operator: feedback.kind_name().to_owned(),
            param: p.get_ref().clone(),
        });
    }
    Ok((
        Item {
            segment,
            feedback,
            note: raw.note.as_ref().map(|n| n.get_ref().clone()),
        },
        ItemLines {
            header: hat.line,
            segment: segment_line,
            feedback: feedback_line,
        },
    ))
}

/// A TOML basic string.
fn quote(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", u32::from(c))),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A finite float as TOML: Rust's shortest round-trip form, which is always
/// a valid TOML float (`1.0`, `0.25`, `1e-7`).
fn toml_float(v: f64) -> String {
    format!("{v:?}")
}

impl Annotation {
    /// The canonical file: fixed field order, one `[[item]]` table per item,
    /// no comments beyond a fixed header line. Parsing it gives back an equal
    /// annotation (when the annotation is valid).
    pub fn to_toml(&self) -> String {
        let mut s = String::new();
        s.push_str(
            "# lfd annotation: feedback on one execution (schemas/annotation.schema.json)\n",
        );
        s.push_str(&format!("version = {ANNOTATION_VERSION}\n"));
        s.push_str(&format!("teacher = {}\n", quote(&self.teacher)));
        if let Some(task) = &self.task {
            s.push_str(&format!("task = {}\n", quote(task)));
        }
        if let Some(set) = &self.operator_set {
            s.push_str(&format!("operator_set = {}\n", quote(set)));
        }
        if self.allow_operator_overlap {
            s.push_str("allow_operator_overlap = true\n");
        }
        s.push_str("\n[execution]\n");
        s.push_str(&format!(
            "log_sha256 = {}\n",
            quote(&self.execution.log_sha256)
        ));
        s.push_str(&format!("episode = {}\n", self.execution.episode_id));
        for item in &self.items {
            s.push_str("\n[[item]]\n");
            match item.segment {
                Segment::Steps { first, last } => {
                    s.push_str(&format!("steps = [{first}, {last}]\n"));
                }
                Segment::Time { from_s, to_s } => s.push_str(&format!(
                    "time_s = [{}, {}]\n",
                    toml_float(from_s),
                    toml_float(to_s)
                )),
            }
            match &item.feedback {
                Feedback::Critique => s.push_str("critique = true\n"),
                Feedback::Credit => s.push_str("credit = true\n"),
                Feedback::Operator { name, param } => {
                    s.push_str(&format!("operator = {}\n", quote(name)));
                    if let Some(p) = param {
                        s.push_str(&format!("param = {}\n", quote(p)));
                    }
                }
            }
            if let Some(note) = &item.note {
                s.push_str(&format!("note = {}\n", quote(note)));
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn critiques_are_bc_only_and_points_are_everything_else() {
        use lfd_policy::PolicyKind;
        assert_eq!(Feedback::Critique.policy_kinds(), [PolicyKind::Bc]);
        let op = Feedback::Operator {
            name: "turn_tightness".into(),
            param: None,
        };
        for f in [Feedback::Credit, op] {
            assert_eq!(
                f.policy_kinds(),
                [PolicyKind::Lwr, PolicyKind::Fps, PolicyKind::Dwl]
            );
        }
    }
    use proptest::prelude::*;

    const HASH: &str = "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08";

    fn sample() -> Annotation {
        Annotation {
            teacher: "alice \"the\" teacher\\".to_owned(),
            task: Some("positioning".to_owned()),
            operator_set: Some("positioning-table-5-3".to_owned()),
            allow_operator_overlap: false,
            execution: ExecutionRef {
                log_sha256: HASH.to_owned(),
                episode_id: 3,
            },
            items: vec![
                Item {
                    segment: Segment::Steps {
                        first: 40,
                        last: 95,
                    },
                    feedback: Feedback::Operator {
                        name: "turn_tightness".to_owned(),
                        param: Some("more".to_owned()),
                    },
                    note: Some("too wide\nat the end".to_owned()),
                },
                Item {
                    segment: Segment::Time {
                        from_s: 4.0,
                        to_s: 6.5,
                    },
                    feedback: Feedback::Credit,
                    note: None,
                },
                Item {
                    segment: Segment::Steps { first: 0, last: 0 },
                    feedback: Feedback::Critique,
                    note: None,
                },
                Item {
                    segment: Segment::Steps {
                        first: 100,
                        last: 120,
                    },
                    feedback: Feedback::Operator {
                        name: "stop_all_motion".to_owned(),
                        param: None,
                    },
                    note: None,
                },
            ],
        }
    }

    #[test]
    fn canonical_form_round_trips_and_is_stable() {
        let a = sample();
        let text = a.to_toml();
        let parsed = AnnotationFile::parse("a.toml", &text).expect("canonical parses");
        assert_eq!(parsed.annotation(), &a);
        assert_eq!(
            parsed.annotation().to_toml(),
            text,
            "writer is a fixed point"
        );
        assert_eq!(parsed.file_sha256(), parsed.content_sha256());
        assert_eq!(parsed.item_line(0), 11);
        assert_eq!(parsed.item_line(1), 17);
        assert_eq!(parsed.item_line(9), 0);
        let expected_start = "# lfd annotation: feedback on one execution (schemas/annotation.schema.json)\n\
version = 1\n\
teacher = \"alice \\\"the\\\" teacher\\\\\"\n\
task = \"positioning\"\n\
operator_set = \"positioning-table-5-3\"\n\
\n\
[execution]\n\
log_sha256 = \"9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08\"\n\
episode = 3\n\
\n\
[[item]]\n\
steps = [40, 95]\n\
operator = \"turn_tightness\"\n\
param = \"more\"\n\
note = \"too wide\\nat the end\"\n\
\n\
[[item]]\n\
time_s = [4.0, 6.5]\n\
credit = true\n";
        assert!(text.starts_with(expected_start), "{text}");
    }

    #[test]
    fn reformatting_keeps_the_content_hash() {
        let canonical = AnnotationFile::parse("a.toml", &sample().to_toml()).expect("ok");
        let hand = format!(
            "# written by hand\nversion = 1\noperator_set = \"positioning-table-5-3\"\n\
             task = \"positioning\"\nteacher = 'alice \"the\" teacher\\'\n\
             [execution]\nepisode = 3\nlog_sha256 = \"{}\"\n\
             [[item]]\nparam = \"more\"\noperator = \"turn_tightness\"\nsteps = [40, 95]\n\
             note = \"\"\"too wide\nat the end\"\"\"\n\
             [[item]]\ntime_s = [4, 6.50]\ncredit = true\n\
             [[item]]\nsteps = [0, 0]\ncritique = true  # first step\n\
             [[item]]\nsteps = [100, 120]\noperator = \"stop_all_motion\"\n",
            HASH.to_ascii_uppercase()
        );
        let parsed = AnnotationFile::parse("hand.toml", &hand).expect("hand-written parses");
        assert_eq!(parsed.annotation(), canonical.annotation());
        assert_eq!(parsed.content_sha256(), canonical.content_sha256());
        assert_ne!(parsed.file_sha256(), canonical.file_sha256());
    }

    fn check_err(body: &str, line: usize, needle: &str) {
        let text = format!(
            "version = 1\nteacher = \"t\"\n[execution]\nlog_sha256 = \"{HASH}\"\nepisode = 1\n{body}"
        );
        match AnnotationFile::parse("x.toml", &text) {
            Ok(_) => panic!("expected an error for:\n{text}"),
            Err(e) => {
                let msg = e.to_string();
                assert!(
                    msg.starts_with(&format!("x.toml:{line}: ")),
                    "wrong line in `{msg}` for:\n{text}"
                );
                assert!(msg.contains(needle), "`{needle}` not in `{msg}`");
            }
        }
    }

    #[test]
    fn bad_files_name_the_line_and_the_reason() {
        check_err("[[item]]\nsteps = [1, 2]\n", 6, "exactly one of `critique`");
        check_err(
            "[[item]]\nsteps = [1, 2]\ncredit = true\ncritique = true\n",
            6,
            "found critique, credit",
        );
        check_err("[[item]]\ncredit = true\n", 6, "exactly one of `steps`");
        check_err(
            "[[item]]\nsteps = [1, 2]\ntime_s = [0.0, 1.0]\ncredit = true\n",
            6,
            "found steps, time_s",
        );
        check_err(
            "[[item]]\nsteps = [5, 2]\ncredit = true\n",
            7,
            "first <= last",
        );
        check_err("[[item]]\nsteps = [-1, 2]\ncredit = true\n", 7, "steps");
        check_err("[[item]]\nsteps = [1]\ncredit = true\n", 7, "steps");
        check_err(
            "[[item]]\ntime_s = [2.0, 1.0]\ncredit = true\n",
            7,
            "from <= to",
        );
        check_err(
            "[[item]]\nsteps = [1, 2]\ncredit = false\n",
            8,
            "credit = true",
        );
        check_err(
            "[[item]]\nsteps = [1, 2]\ncritique = true\nparam = \"inc\"\n",
            9,
            "`critique` takes no parameter",
        );
        check_err(
            "[[item]]\nsteps = [1, 2]\noperator = \"\"\n",
            8,
            "must not be empty",
        );
        check_err(
            "[[item]]\nsteps = [1, 2]\ncredit = true\n\n[[item]]\nsteps = [1, 2]\ncredit = true\n",
            10,
            "duplicate item: same segment and feedback as the item at line 6",
        );
        check_err(
            "[[item]]\nsteps = [1, 2]\nflag = true\n",
            8,
            "unknown field `flag`",
        );
        check_err(
            "[[item]]\nsteps = [1, \"a\"]\ncredit = true\n",
            7,
            "invalid type",
        );
        check_err("[[item]]\nsteps = [1 2]\ncredit = true\n", 7, "expected");
        // Missing fields: the table that lacks them.
        match AnnotationFile::parse(
            "m.toml",
            "version = 1\nteacher = \"t\"\n\n[execution]\nepisode = 1\n",
        ) {
            Err(Error::Malformed { at, message }) => {
                assert_eq!(at.line, 4);
                assert!(message.contains("missing field `log_sha256`"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        match AnnotationFile::parse(
            "m.toml",
            &format!("version = 1\n[execution]\nlog_sha256 = \"{HASH}\"\nepisode = 1\n"),
        ) {
            Err(e) => assert!(
                e.to_string()
                    .starts_with("m.toml:1: missing field `teacher`"),
                "{e}"
            ),
            Ok(_) => panic!("accepted"),
        }
        match AnnotationFile::parse(
            "m.toml",
            "version = 1\nteacher = \"t\"\n[execution]\nlog_sha256 = \"abc\"\nepisode = 1\n",
        ) {
            Err(e) => assert!(e.to_string().starts_with("m.toml:4: `log_sha256`"), "{e}"),
            Ok(_) => panic!("accepted"),
        }
        match AnnotationFile::parse(
            "m.toml",
            &format!(
                "version = 7\nteacher = \"t\"\n[execution]\nlog_sha256 = \"{HASH}\"\nepisode = 1\n"
            ),
        ) {
            Err(e) => assert!(
                e.to_string().starts_with("m.toml:1: annotation version 7"),
                "{e}"
            ),
            Ok(_) => panic!("accepted"),
        }
    }

    fn arb_name() -> impl Strategy<Value = String> {
        "[a-z_]{1,12}"
    }

    fn arb_item() -> impl Strategy<Value = Item> {
        let segment = prop_oneof![
            (0u64..1000, 0u64..1000).prop_map(|(a, b)| Segment::Steps {
                first: a.min(b),
                last: a.max(b),
            }),
            (0.0f64..100.0, 0.0f64..100.0).prop_map(|(a, b)| Segment::Time {
                from_s: a.min(b),
                to_s: a.max(b),
            }),
        ];
        let feedback = prop_oneof![
            Just(Feedback::Critique),
            Just(Feedback::Credit),
            (arb_name(), proptest::option::of(arb_name()))
                .prop_map(|(name, param)| Feedback::Operator { name, param }),
        ];
        (segment, feedback, proptest::option::of(any::<String>())).prop_map(
            |(segment, feedback, note)| Item {
                segment,
                feedback,
                note,
            },
        )
    }

    proptest! {
        #[test]
        fn any_valid_annotation_round_trips(
            teacher in "[^\u{0}]{1,20}".prop_filter("not blank", |t| !t.trim().is_empty()),
            task in proptest::option::of("[a-z-]{1,20}"),
            episode in any::<u64>(),
            overlap in any::<bool>(),
            items in proptest::collection::vec(arb_item(), 0..8),
        ) {
            // Duplicates are refused by design; keep the first of each.
            let mut unique: Vec<Item> = Vec::new();
            for item in items {
                if !unique.iter().any(|u| u.segment == item.segment && u.feedback == item.feedback) {
                    unique.push(item);
                }
            }
            let a = Annotation {
                teacher,
                task,
                operator_set: None,
                allow_operator_overlap: overlap,
                execution: ExecutionRef { log_sha256: HASH.to_owned(), episode_id: episode },
                items: unique,
            };
            let parsed = AnnotationFile::from_annotation("p.toml", &a)
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(parsed.annotation(), &a);
            prop_assert_eq!(parsed.annotation().to_toml(), a.to_toml());
        }
    }
}
