//! The advice-operator language (thesis 4.2; ALGORITHMS section 6).
//!
//! # Baseline operators
//!
//! For every action dimension `d` of a task's [`ActionSpec`] five operators
//! exist without being written down (thesis 4.2.1, plus two this language
//! adds for the hand-made tables):
//!
//! | name                         | result for executed value `a_i`         | parameters        |
//! |------------------------------|-----------------------------------------|-------------------|
//! | `static.<d>`                 | `a_i + s * delta_d`                     | `dec` `inc` `zero`|
//! | `fractional.<d>`             | `a_i + s * alpha * a_i`                 | `dec` `inc` `zero`|
//! | `incremental_fractional.<d>` | `a_i + s * (i / n) * beta * a_i`        | `dec` `inc`       |
//! | `zero.<d>`                   | `0`                                     | none              |
//! | `ramp.<d>`                   | `inc`: `a_i + sgn(a_i) * i * delta_d`; `dec`: `sgn(a_i) * max(abs(a_i) - i * delta_d, 0)` | `dec` `inc` |
//!
//! `s` is -1 for `dec` and +1 for `inc`; `zero` sets the value to 0 (the
//! racetrack tables' third parameter, thesis Tables 6.1 and 7.1).
//! `delta_d = standard_accel_d * dt`, `alpha = 1/3`, `beta = 1/2`; `i = 1..n`
//! counts the points the operator is applied to, in order, and `n` is their
//! number. `dec`/`inc` are signed for `static` (`inc` adds `+delta`, so on a
//! counter-clockwise-positive turn rate `inc` turns counter-clockwise) and
//! change the magnitude for the two fractional operators (`dec` moves the
//! value towards 0), exactly as the thesis's formulas do.
//!
//! `ramp` is not one of the thesis's baseline operators: it is a speed
//! change at the dimension's standard acceleration along the segment (the
//! `i`-th point is `i` control steps into the change), written for Table
//! 5.3's hand-made "Translational [ac/de]celeration", which must be able to
//! start a translation from rest. Like the fractional operators it works on
//! the magnitude: `inc` speeds up away from 0 in the direction of the
//! executed value (`sgn(0) = +1`: from rest it starts forwards or
//! counter-clockwise), `dec` slows down towards 0 and stops there, never
//! reversing.
//!
//! # Scaffolded operators
//!
//! An operator-set file (`schemas/operators.schema.json`) defines parents
//! from children (thesis 4.2.2): each child names an operator (baseline or
//! another parent of the file) and an application range in whole percent of
//! the segment; each named parameter of the parent picks one parameter per
//! child. Children are applied in file order, each to the values the
//! previous ones produced on its sub-range (composition: two `static`
//! children over the same range add `2 delta`), recursively down to baseline
//! operators. A child range `[p, q]` of an `n`-point segment covers positions
//! `round(p n / 100) .. round(q n / 100)` (half up, integer arithmetic), so
//! `[0, 100]` is the whole segment and adjacent ranges share no point.
//! References to unknown operators, cycles, bad parameters and ranges are
//! errors naming the file and line.
//!
//! # Constraints (thesis 4.2.2.1)
//!
//! Every set file states its [`Constraint`] (`constraint = "eta"` or
//! `"limits"`; a file without one is refused at its `version` line, since
//! the choice changes every synthesized point and has no neutral default).
//! Under [`Constraint::Eta`], for sets made by the principled approach of
//! thesis 4.2, the composed result, per dimension, is clamped to within
//! `eta_d = max_accel_d * dt` of the *executed* value (reachable in one
//! control step), then to the dimension's limits ([`ActionSpec::clamp`]).
//! Under [`Constraint::Limits`], for hand-made sets such as Table 5.3
//! (which the thesis says were "developed by hand, and not with our
//! principled development approach"), only the limits apply: "stop all
//! motion" gives exactly 0. Either way only the final result is
//! constrained, not each intermediate step, and a non-finite value falls
//! back to the executed one. [`OperatorSet::baseline`] uses `Eta`.
//!
//! # The observation-modifying operator
//!
//! `observation = "reset_goal"` (thesis 5.3.1.2, operator 0) keeps the
//! executed actions and replaces the observations; it is applied by
//! [`crate::FeedbackSession`] because it needs the trace and the task. It
//! takes no parameter and cannot be a child.

use std::collections::BTreeMap;

use lfd_task::ActionSpec;
use serde::Deserialize;
use toml::Spanned;

use crate::error::{Error, Location};
use crate::ids::sha256_hex;

/// `alpha` of the fractional operator (thesis 4.2.1).
pub const ALPHA: f64 = 1.0 / 3.0;
/// `beta` of the incremental fractional operator (thesis 4.2.1).
pub const BETA: f64 = 0.5;
/// Version of the operator-set file format this build reads.
pub const OPERATOR_SET_VERSION: i64 = 1;
/// The largest number of baseline applications one operator may expand to;
/// a set whose operators nest deeper is refused rather than left to run
/// for an unbounded time.
pub const MAX_EXPANSION: u64 = 4096;

/// The baseline operator kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum BaselineKind {
    /// `a + s * delta`.
    Static,
    /// `a + s * alpha * a`.
    Fractional,
    /// `a + s * (i/n) * beta * a`.
    IncrementalFractional,
    /// `0`.
    Zero,
    /// A speed change of `i * delta` in magnitude at the `i`-th point
    /// (module documentation).
    Ramp,
}

impl BaselineKind {
    /// All kinds, in the order their operators are listed.
    pub const ALL: [Self; 5] = [
        Self::Static,
        Self::Fractional,
        Self::IncrementalFractional,
        Self::Zero,
        Self::Ramp,
    ];

    /// The name prefix (`static` in `static.v`).
    pub fn prefix(self) -> &'static str {
        match self {
            Self::Static => "static",
            Self::Fractional => "fractional",
            Self::IncrementalFractional => "incremental_fractional",
            Self::Zero => "zero",
            Self::Ramp => "ramp",
        }
    }

    /// The parameters this kind takes, in order.
    pub fn params(self) -> &'static [&'static str] {
        match self {
            Self::Static | Self::Fractional => &["dec", "inc", "zero"],
            Self::IncrementalFractional | Self::Ramp => &["dec", "inc"],
            Self::Zero => &[],
        }
    }

    fn from_prefix(prefix: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.prefix() == prefix)
    }
}

/// What bounds a synthesized action (thesis 4.2.2.1; module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Constraint {
    /// Within `eta = max_accel * dt` of the executed action, then within the
    /// limits: sets made by the principled approach of thesis 4.2.
    Eta,
    /// Within the limits only: hand-made sets (thesis Tables 5.1 and 5.3).
    Limits,
}

impl Constraint {
    /// Both constraints, in the order errors list them.
    pub const ALL: [Self; 2] = [Self::Eta, Self::Limits];

    /// The name a set file writes (`eta`, `limits`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Eta => "eta",
            Self::Limits => "limits",
        }
    }

    /// The constraint a set file names, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.as_str() == name)
    }

    /// Constrains `proposed` (the operator's result for one step) given the
    /// `executed` action of that step. Values beyond the spec's dimensions
    /// are left alone.
    pub fn apply(self, spec: &ActionSpec, executed: &[f64], proposed: &mut [f64]) {
        match self {
            Self::Eta => constrain_action(spec, executed, proposed),
            Self::Limits => {
                for (value, exec) in proposed.iter_mut().zip(executed) {
                    if !value.is_finite() {
                        *value = *exec;
                    }
                }
                spec.clamp(proposed);
            }
        }
    }
}

/// Whether an operator changes actions or observations (thesis Algorithm 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum OperatorKind {
    /// Keeps `z`, changes `a`.
    ActionModifying,
    /// Keeps `a`, changes `z` (only `reset_goal` in this build).
    ObservationModifying,
}

/// What a teacher (or a review page) needs to know about one operator.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OperatorInfo {
    /// Name, as written in annotations.
    pub name: String,
    /// Human label (the thesis's wording for table operators).
    pub label: String,
    /// Number in the thesis's table, if it has one.
    pub number: Option<u32>,
    /// Parameter names, in order; empty if the operator takes none.
    pub params: Vec<String>,
    /// Action- or observation-modifying.
    pub kind: OperatorKind,
    /// Line of the definition in the set file (0 for a baseline operator).
    pub line: usize,
}

#[derive(Debug, Clone, PartialEq)]
struct Child {
    op: usize,
    from_percent: u32,
    to_percent: u32,
    /// The parameter index a parameterless parent always passes.
    fixed: Option<usize>,
    line: usize,
}

#[derive(Debug, Clone, PartialEq)]
enum Body {
    Baseline {
        kind: BaselineKind,
        dim: usize,
    },
    /// `combos[p][c]` is the parameter index passed to child `c` when the
    /// parent is applied with parameter `p` (`None` for a parameterless child).
    Scaffold {
        children: Vec<Child>,
        combos: Vec<Vec<Option<usize>>>,
    },
    ResetGoal,
}

#[derive(Debug, Clone, PartialEq)]
struct OperatorDef {
    name: String,
    label: String,
    number: Option<u32>,
    params: Vec<String>,
    body: Body,
    line: usize,
    offered: bool,
}

impl OperatorDef {
    fn kind(&self) -> OperatorKind {
        match self.body {
            Body::ResetGoal => OperatorKind::ObservationModifying,
            _ => OperatorKind::ActionModifying,
        }
    }

    fn info(&self) -> OperatorInfo {
        OperatorInfo {
            name: self.name.clone(),
            label: self.label.clone(),
            number: self.number,
            params: self.params.clone(),
            kind: self.kind(),
            line: self.line,
        }
    }
}

/// An operator chosen with its parameter, checked against a set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ResolvedOperator {
    pub(crate) op: usize,
    pub(crate) param: Option<usize>,
}

/// A compiled operator set: the baseline operators of an action spec plus
/// the scaffolded and observation operators of a file, ready to apply.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorSet {
    name: String,
    title: String,
    file: String,
    file_sha256: String,
    spec: ActionSpec,
    constraint: Constraint,
    ops: Vec<OperatorDef>,
    by_name: BTreeMap<String, usize>,
}

// ---------------------------------------------------------------------------
// File shape (serde), every value with its span.

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSet {
    version: Spanned<i64>,
    name: Spanned<String>,
    #[serde(default)]
    title: Option<Spanned<String>>,
    #[serde(default)]
    constraint: Option<Spanned<String>>,
    #[serde(default)]
    offer_baseline: Option<Spanned<bool>>,
    #[serde(default)]
    operator: Vec<Spanned<RawOperator>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOperator {
    name: Spanned<String>,
    #[serde(default)]
    label: Option<Spanned<String>>,
    #[serde(default)]
    number: Option<Spanned<u32>>,
    #[serde(default)]
    offered: Option<Spanned<bool>>,
    #[serde(default)]
    observation: Option<Spanned<String>>,
    #[serde(default)]
    children: Option<Spanned<Vec<Spanned<RawChild>>>>,
    #[serde(default)]
    params: Option<Spanned<Vec<Spanned<RawParam>>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawChild {
    operator: Spanned<String>,
    #[serde(default)]
    percent: Option<Spanned<Vec<Spanned<i64>>>>,
    #[serde(default)]
    param: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParam {
    name: Spanned<String>,
    children: Spanned<Vec<Spanned<String>>>,
}

/// Whether `s` is a name the files accept: lowercase ASCII letters, digits,
/// `_` and `-`, not empty. Dots are reserved for baseline operators.
pub(crate) fn is_slug(s: &str) -> bool {
    !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
}

fn join<'a>(names: impl IntoIterator<Item = &'a str>) -> String {
    let v: Vec<&str> = names.into_iter().collect();
    if v.is_empty() {
        "none".to_owned()
    } else {
        v.join(", ")
    }
}

/// Maps a TOML parser error to [`Error::Malformed`] at its line.
pub(crate) fn malformed(file: &str, text: &str, e: &toml::de::Error) -> Error {
    let line = e.span().map_or(0, |s| crate::error::line_of(text, s.start));
    Error::Malformed {
        at: Location::new(file, line),
        message: e.message().trim().to_owned(),
    }
}

fn check_spec(spec: &ActionSpec) -> Result<(), Error> {
    spec.validate().map_err(|e| Error::ActionSpec {
        reason: e.to_string(),
    })
}

/// What a set file's `constraint` may say, for errors.
const CONSTRAINT_HELP: &str = "use `eta` (a set made by the approach of thesis 4.2: each \
     corrected action within max_accel * dt of the executed one, then within the limits) or \
     `limits` (a hand-made set such as thesis Table 5.3: the limits only)";

/// Positions `lo..hi` of an `n`-point segment covered by `[from, to]` percent.
fn sub_range(from_percent: u32, to_percent: u32, n: usize) -> (usize, usize) {
    let n64 = n as u64;
    let at = |p: u32| ((u64::from(p) * n64 + 50) / 100) as usize;
    (at(from_percent).min(n), at(to_percent).min(n))
}

/// Clamps `proposed` to within `eta = max_accel * dt` of `executed`, per
/// dimension, then into the dimension's limits (thesis 4.2.2.1): the
/// [`Constraint::Eta`] of a set. A
/// non-finite proposal falls back to the executed value first. Values
/// beyond the spec's dimensions are left alone.
pub fn constrain_action(spec: &ActionSpec, executed: &[f64], proposed: &mut [f64]) {
    for ((value, exec), dim) in proposed.iter_mut().zip(executed).zip(&spec.dims) {
        let eta = dim.max_accel * spec.control_period_s;
        let v = if value.is_finite() { *value } else { *exec };
        let (lo, hi) = (exec - eta, exec + eta);
        *value = if lo <= hi { v.clamp(lo, hi) } else { *exec };
    }
    spec.clamp(proposed);
}

impl OperatorSet {
    /// Only the baseline operators of `spec`, all offered (for tasks without
    /// an operator-set file, and for tests).
    pub fn baseline(spec: &ActionSpec) -> Result<Self, Error> {
        check_spec(spec)?;
        let mut set = Self {
            name: "baseline".to_owned(),
            title: "Baseline operators of the task's action spec".to_owned(),
            file: "<baseline>".to_owned(),
            file_sha256: String::new(),
            spec: spec.clone(),
            constraint: Constraint::Eta,
            ops: Vec::new(),
            by_name: BTreeMap::new(),
        };
        set.add_baseline(true);
        Ok(set)
    }

    fn add_baseline(&mut self, offered: bool) {
        for (dim, d) in self.spec.dims.iter().enumerate() {
            for kind in BaselineKind::ALL {
                let name = format!("{}.{}", kind.prefix(), d.name);
                let label = match kind {
                    BaselineKind::Static => format!("Static {}", d.name),
                    BaselineKind::Fractional => format!("Fractional {}", d.name),
                    BaselineKind::IncrementalFractional => {
                        format!("Incremental fractional {}", d.name)
                    }
                    BaselineKind::Zero => format!("Zero {}", d.name),
                    BaselineKind::Ramp => format!("Ramp {}", d.name),
                };
                self.by_name.insert(name.clone(), self.ops.len());
                self.ops.push(OperatorDef {
                    name,
                    label,
                    number: None,
                    params: kind.params().iter().map(|p| (*p).to_owned()).collect(),
                    body: Body::Baseline { kind, dim },
                    line: 0,
                    offered,
                });
            }
        }
    }

    /// Compiles an operator-set file against a task's action spec. `file` is
    /// the name errors will show; `text` the file's content.
    pub fn parse(file: &str, text: &str, spec: &ActionSpec) -> Result<Self, Error> {
        check_spec(spec)?;
        let raw: RawSet = toml::from_str(text).map_err(|e| malformed(file, text, &e))?;
        let at = |span: std::ops::Range<usize>| Location::at_offset(file, text, span.start);
        if *raw.version.get_ref() != OPERATOR_SET_VERSION {
            return Err(Error::UnsupportedVersion {
                at: at(raw.version.span()),
                what: "operator set",
                found: *raw.version.get_ref(),
                supported: OPERATOR_SET_VERSION,
            });
        }
        if !is_slug(raw.name.get_ref()) {
            return Err(Error::InvalidValue {
                at: at(raw.name.span()),
                field: "name",
                reason: "use lowercase letters, digits, `_` and `-`".to_owned(),
            });
        }
        let constraint = match &raw.constraint {
            None => {
                return Err(Error::InvalidValue {
                    at: at(raw.version.span()),
                    field: "constraint",
                    reason: format!("the set states no constraint; {CONSTRAINT_HELP}"),
                });
            }
            Some(c) => Constraint::from_name(c.get_ref()).ok_or_else(|| Error::InvalidValue {
                at: at(c.span()),
                field: "constraint",
                reason: format!("`{}` is not a constraint; {CONSTRAINT_HELP}", c.get_ref()),
            })?,
        };
        let mut set = Self {
            name: raw.name.get_ref().clone(),
            title: raw
                .title
                .as_ref()
                .map_or_else(|| raw.name.get_ref().clone(), |t| t.get_ref().clone()),
            file: file.to_owned(),
            file_sha256: sha256_hex(text.as_bytes()),
            spec: spec.clone(),
            constraint,
            ops: Vec::new(),
            by_name: BTreeMap::new(),
        };
        let offer_baseline = raw.offer_baseline.as_ref().is_some_and(|b| *b.get_ref());
        set.add_baseline(offer_baseline);
        let first_defined = set.ops.len();

        // Pass 1: names, kinds and parameter names of every defined operator.
        for sop in &raw.operator {
            set.define_operator(file, text, sop)?;
        }
        // Pass 2: children and parameter combinations.
        for (k, sop) in raw.operator.iter().enumerate() {
            set.resolve_children(file, text, first_defined + k, sop.get_ref())?;
        }

        set.check_acyclic_and_bounded(file)?;
        Ok(set)
    }

    /// Pass 1 of [`OperatorSet::parse`]: one operator's name, kind and
    /// parameter names (children are resolved in pass 2, once every name is
    /// known).
    fn define_operator(
        &mut self,
        file: &str,
        text: &str,
        sop: &Spanned<RawOperator>,
    ) -> Result<(), Error> {
        let at = |span: std::ops::Range<usize>| Location::at_offset(file, text, span.start);
        let rop = sop.get_ref();
        let name = rop.name.get_ref();
        let line = Location::at_offset(file, text, sop.span().start).line;
        if !is_slug(name) {
            return Err(Error::InvalidOperator {
                at: at(rop.name.span()),
                operator: name.clone(),
                reason: "names use lowercase letters, digits, `_` and `-` (dots are \
                         reserved for baseline operators such as `static.v`)"
                    .to_owned(),
            });
        }
        if let Some(&first) = self.by_name.get(name) {
            return Err(Error::DuplicateOperator {
                at: at(rop.name.span()),
                name: name.clone(),
                first_line: self.ops[first].line,
            });
        }
        let body = match (&rop.observation, &rop.children) {
            (Some(obs), None) => {
                if obs.get_ref() != "reset_goal" {
                    return Err(Error::InvalidOperator {
                        at: at(obs.span()),
                        operator: name.clone(),
                        reason: format!(
                            "unknown observation operator `{}` (known: reset_goal)",
                            obs.get_ref()
                        ),
                    });
                }
                if let Some(p) = &rop.params {
                    return Err(Error::InvalidOperator {
                        at: at(p.span()),
                        operator: name.clone(),
                        reason: "`reset_goal` takes no parameter".to_owned(),
                    });
                }
                Body::ResetGoal
            }
            (None, Some(children)) => {
                if children.get_ref().is_empty() {
                    return Err(Error::InvalidOperator {
                        at: at(children.span()),
                        operator: name.clone(),
                        reason: "`children` is empty".to_owned(),
                    });
                }
                Body::Scaffold {
                    children: Vec::new(),
                    combos: Vec::new(),
                }
            }
            _ => {
                return Err(Error::InvalidOperator {
                    at: Location::new(file, line),
                    operator: name.clone(),
                    reason: "needs exactly one of `children` (a scaffolded operator) or \
                             `observation` (an observation-modifying operator)"
                        .to_owned(),
                });
            }
        };
        let mut params: Vec<String> = Vec::new();
        for p in rop.params.iter().flat_map(|p| p.get_ref()) {
            let pname = p.get_ref().name.get_ref();
            if !is_slug(pname) {
                return Err(Error::InvalidOperator {
                    at: at(p.get_ref().name.span()),
                    operator: name.clone(),
                    reason: format!(
                        "parameter name `{pname}`: use lowercase letters, digits, `_` and `-`"
                    ),
                });
            }
            if params.iter().any(|q| q == pname) {
                return Err(Error::InvalidOperator {
                    at: at(p.get_ref().name.span()),
                    operator: name.clone(),
                    reason: format!("parameter `{pname}` is defined twice"),
                });
            }
            params.push(pname.clone());
        }
        if let Some(p) = &rop.params
            && p.get_ref().is_empty()
        {
            return Err(Error::InvalidOperator {
                at: at(p.span()),
                operator: name.clone(),
                reason: "`params` is empty (leave it out for an operator without parameters)"
                    .to_owned(),
            });
        }
        self.by_name.insert(name.clone(), self.ops.len());
        self.ops.push(OperatorDef {
            name: name.clone(),
            label: rop
                .label
                .as_ref()
                .map_or_else(|| name.clone(), |l| l.get_ref().clone()),
            number: rop.number.as_ref().map(|n| *n.get_ref()),
            params,
            body,
            line,
            offered: rop.offered.as_ref().is_none_or(|o| *o.get_ref()),
        });
        Ok(())
    }

    /// Pass 2 of [`OperatorSet::parse`]: the children of the scaffolded
    /// operator at `index` and its parameter combinations.
    fn resolve_children(
        &mut self,
        file: &str,
        text: &str,
        index: usize,
        rop: &RawOperator,
    ) -> Result<(), Error> {
        let at = |span: std::ops::Range<usize>| Location::at_offset(file, text, span.start);
        let Some(raw_children) = &rop.children else {
            return Ok(());
        };
        let parent = self.ops[index].name.clone();
        let parent_has_params = !self.ops[index].params.is_empty();
        let mut children = Vec::new();
        for sc in raw_children.get_ref() {
            let rc = sc.get_ref();
            let cname = rc.operator.get_ref();
            let cat = at(rc.operator.span());
            let op = self.lookup_for_definition(cname, &cat)?;
            if self.ops[op].kind() == OperatorKind::ObservationModifying {
                return Err(Error::InvalidOperator {
                    at: cat,
                    operator: parent.clone(),
                    reason: format!(
                        "child `{cname}` is observation-modifying; only action-modifying \
                         operators can be children"
                    ),
                });
            }
            let (from_percent, to_percent) = match &rc.percent {
                None => (0, 100),
                Some(p) => {
                    let v = p.get_ref();
                    let ok = v.len() == 2
                        && (0..=100).contains(v[0].get_ref())
                        && (0..=100).contains(v[1].get_ref())
                        && v[0].get_ref() < v[1].get_ref();
                    if !ok {
                        return Err(Error::InvalidValue {
                            at: at(p.span()),
                            field: "percent",
                            reason: "needs [from, to], whole percent, 0 <= from < to <= 100"
                                .to_owned(),
                        });
                    }
                    (*v[0].get_ref() as u32, *v[1].get_ref() as u32)
                }
            };
            let child_params = &self.ops[op].params;
            let fixed = match &rc.param {
                None => {
                    if !parent_has_params && !child_params.is_empty() {
                        return Err(Error::MissingParameter {
                            at: cat,
                            operator: cname.clone(),
                            known: join(child_params.iter().map(String::as_str)),
                        });
                    }
                    None
                }
                Some(p) => {
                    let pat = at(p.span());
                    if parent_has_params {
                        return Err(Error::InvalidOperator {
                            at: pat,
                            operator: parent.clone(),
                            reason: "a child of an operator with `params` takes its \
                                     parameter from each entry's `children` list; remove \
                                     this `param`"
                                .to_owned(),
                        });
                    }
                    if child_params.is_empty() {
                        return Err(Error::UnexpectedParameter {
                            at: pat,
                            operator: cname.clone(),
                            param: p.get_ref().clone(),
                        });
                    }
                    Some(self.param_index(op, p.get_ref(), &pat)?)
                }
            };
            children.push(Child {
                op,
                from_percent,
                to_percent,
                fixed,
                line: cat.line,
            });
        }
        let mut combos = Vec::new();
        for sp in rop.params.iter().flat_map(|p| p.get_ref()) {
            let rp = sp.get_ref();
            let list = rp.children.get_ref();
            if list.len() != children.len() {
                return Err(Error::InvalidOperator {
                    at: at(rp.children.span()),
                    operator: parent.clone(),
                    reason: format!(
                        "parameter `{}` lists {} child parameters; the operator has {} children",
                        rp.name.get_ref(),
                        list.len(),
                        children.len()
                    ),
                });
            }
            let mut combo = Vec::with_capacity(list.len());
            for (child, entry) in children.iter().zip(list) {
                let eat = at(entry.span());
                let value = entry.get_ref();
                if self.ops[child.op].params.is_empty() {
                    if !value.is_empty() {
                        return Err(Error::UnexpectedParameter {
                            at: eat,
                            operator: self.ops[child.op].name.clone(),
                            param: value.clone(),
                        });
                    }
                    combo.push(None);
                } else {
                    combo.push(Some(self.param_index(child.op, value, &eat)?));
                }
            }
            combos.push(combo);
        }
        self.ops[index].body = Body::Scaffold { children, combos };
        Ok(())
    }

    /// Looks a child reference up while compiling, with the errors a file
    /// author needs.
    fn lookup_for_definition(&self, name: &str, at: &Location) -> Result<usize, Error> {
        if let Some(&op) = self.by_name.get(name) {
            return Ok(op);
        }
        if let Some(err) = self.missing_dimension(name, at) {
            return Err(err);
        }
        Err(Error::UnknownOperator {
            at: at.clone(),
            name: name.to_owned(),
            known: join(self.ops.iter().map(|o| o.name.as_str())),
        })
    }

    /// If `name` is a baseline operator on a dimension the spec lacks, the
    /// error saying so.
    fn missing_dimension(&self, name: &str, at: &Location) -> Option<Error> {
        let (prefix, dim) = name.split_once('.')?;
        BaselineKind::from_prefix(prefix)?;
        if self.spec.index_of(dim).is_some() {
            return None;
        }
        Some(Error::DimensionNotInTask {
            at: at.clone(),
            operator: name.to_owned(),
            dim: dim.to_owned(),
            task_dims: join(self.spec.dims.iter().map(|d| d.name.as_str())),
        })
    }

    fn param_index(&self, op: usize, param: &str, at: &Location) -> Result<usize, Error> {
        let def = &self.ops[op];
        def.params
            .iter()
            .position(|p| p == param)
            .ok_or_else(|| Error::UnknownParameter {
                at: at.clone(),
                operator: def.name.clone(),
                param: param.to_owned(),
                known: join(def.params.iter().map(String::as_str)),
            })
    }

    /// Depth-first search from every operator: a reference back into the
    /// current path is a cycle; expansion sizes are summed on the way out.
    fn check_acyclic_and_bounded(&self, file: &str) -> Result<(), Error> {
        #[derive(Clone, Copy, PartialEq)]
        enum Mark {
            New,
            OnPath,
            Done(u64),
        }
        let mut marks = vec![Mark::New; self.ops.len()];
        for root in 0..self.ops.len() {
            if marks[root] != Mark::New {
                continue;
            }
            // Explicit stack of (operator, next child to visit, leaves so far).
            let mut stack: Vec<(usize, usize, u64)> = vec![(root, 0, 0)];
            marks[root] = Mark::OnPath;
            while let Some(top) = stack.last_mut() {
                let (op, next, _) = *top;
                let children: &[Child] = match &self.ops[op].body {
                    Body::Scaffold { children, .. } => children,
                    _ => &[],
                };
                if next < children.len() {
                    top.1 += 1;
                    let child = &children[next];
                    match marks[child.op] {
                        Mark::OnPath => {
                            let start = stack.iter().position(|s| s.0 == child.op).unwrap_or(0);
                            let mut names: Vec<&str> = stack[start..]
                                .iter()
                                .map(|s| self.ops[s.0].name.as_str())
                                .collect();
                            names.push(self.ops[child.op].name.as_str());
                            return Err(Error::OperatorCycle {
                                at: Location::new(file, child.line),
                                cycle: names.join(" -> "),
                            });
                        }
                        Mark::Done(leaves) => {
                            if let Some(top) = stack.last_mut() {
                                top.2 = top.2.saturating_add(leaves);
                            }
                        }
                        Mark::New => {
                            marks[child.op] = Mark::OnPath;
                            stack.push((child.op, 0, 0));
                        }
                    }
                } else {
                    let leaves = match self.ops[op].body {
                        Body::Scaffold { .. } => top.2,
                        _ => 1,
                    };
                    if leaves > MAX_EXPANSION {
                        return Err(Error::InvalidOperator {
                            at: Location::new(file, self.ops[op].line),
                            operator: self.ops[op].name.clone(),
                            reason: format!(
                                "expands to {leaves} baseline applications (at most {MAX_EXPANSION})"
                            ),
                        });
                    }
                    marks[op] = Mark::Done(leaves);
                    stack.pop();
                    if let Some(parent) = stack.last_mut() {
                        parent.2 = parent.2.saturating_add(leaves);
                    }
                }
            }
        }
        Ok(())
    }

    /// Set name (`positioning-table-5-3`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Human title.
    pub fn title(&self) -> &str {
        &self.title
    }

    /// File name the set was parsed from.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// SHA-256 (hex) of the set file's text (empty for [`Self::baseline`]),
    /// for provenance records.
    pub fn file_sha256(&self) -> &str {
        &self.file_sha256
    }

    /// The constraint the set file states ([`Constraint::Eta`] for
    /// [`Self::baseline`]).
    pub fn constraint(&self) -> Constraint {
        self.constraint
    }

    /// The action spec the set was compiled against.
    pub fn action_spec(&self) -> &ActionSpec {
        &self.spec
    }

    /// The operators a teacher may choose, in order: the baseline operators
    /// if the file offers them, then the file's operators (unless marked
    /// `offered = false`).
    pub fn offered(&self) -> Vec<OperatorInfo> {
        self.ops
            .iter()
            .filter(|o| o.offered)
            .map(OperatorDef::info)
            .collect()
    }

    /// Every operator of the set, offered or not (baseline ones included).
    pub fn all(&self) -> Vec<OperatorInfo> {
        self.ops.iter().map(OperatorDef::info).collect()
    }

    /// The operator with this name, offered or not.
    pub fn get(&self, name: &str) -> Option<OperatorInfo> {
        self.by_name.get(name).map(|&i| self.ops[i].info())
    }

    /// Per action dimension, the static step `delta = standard_accel * dt`.
    pub fn delta(&self) -> Vec<f64> {
        self.spec
            .dims
            .iter()
            .map(|d| d.standard_accel * self.spec.control_period_s)
            .collect()
    }

    /// Per action dimension, the reachability bound `eta = max_accel * dt`
    /// (applied only under [`Constraint::Eta`]).
    pub fn eta(&self) -> Vec<f64> {
        self.spec
            .dims
            .iter()
            .map(|d| d.max_accel * self.spec.control_period_s)
            .collect()
    }

    /// Checks an offered operator and its parameter, with errors at `at`.
    pub(crate) fn resolve(
        &self,
        name: &str,
        param: Option<&str>,
        at: &Location,
    ) -> Result<ResolvedOperator, Error> {
        let offered = || {
            join(
                self.ops
                    .iter()
                    .filter(|o| o.offered)
                    .map(|o| o.name.as_str()),
            )
        };
        let op = match self.by_name.get(name) {
            Some(&op) if self.ops[op].offered => op,
            _ => {
                if let Some(err) = self.missing_dimension(name, at) {
                    return Err(err);
                }
                return Err(Error::UnknownOperator {
                    at: at.clone(),
                    name: name.to_owned(),
                    known: offered(),
                });
            }
        };
        let def = &self.ops[op];
        let param = match (param, def.params.is_empty()) {
            (None, true) => None,
            (Some(p), true) => {
                return Err(Error::UnexpectedParameter {
                    at: at.clone(),
                    operator: name.to_owned(),
                    param: p.to_owned(),
                });
            }
            (None, false) => {
                return Err(Error::MissingParameter {
                    at: at.clone(),
                    operator: name.to_owned(),
                    known: join(def.params.iter().map(String::as_str)),
                });
            }
            (Some(p), false) => Some(self.param_index(op, p, at)?),
        };
        Ok(ResolvedOperator { op, param })
    }

    pub(crate) fn kind_of(&self, r: ResolvedOperator) -> OperatorKind {
        self.ops[r.op].kind()
    }

    pub(crate) fn name_of(&self, r: ResolvedOperator) -> &str {
        &self.ops[r.op].name
    }

    pub(crate) fn param_name(&self, r: ResolvedOperator) -> Option<&str> {
        r.param
            .and_then(|p| self.ops[r.op].params.get(p))
            .map(String::as_str)
    }

    /// The corrected actions of a segment: operator `name` with `param`
    /// applied to the executed actions (one vector per step, in order),
    /// then constrained by the set's [`Constraint`]. Errors for an operator that
    /// is not offered, a wrong parameter, an observation-modifying operator,
    /// or an action of the wrong length.
    pub fn correct_actions(
        &self,
        name: &str,
        param: Option<&str>,
        executed: &[Vec<f64>],
    ) -> Result<Vec<Vec<f64>>, Error> {
        let at = Location::new(&format!("operator set `{}`", self.name), 0);
        let r = self.resolve(name, param, &at)?;
        if self.kind_of(r) != OperatorKind::ActionModifying {
            return Err(Error::NotApplicable {
                at,
                operator: name.to_owned(),
                reason: "it modifies observations; apply it through a FeedbackSession".to_owned(),
            });
        }
        if let Some((i, a)) = executed
            .iter()
            .enumerate()
            .find(|(_, a)| a.len() != self.spec.len() || a.iter().any(|v| !v.is_finite()))
        {
            return Err(Error::InvalidTrace {
                reason: format!(
                    "executed action {i} must have {} finite values, has {:?}",
                    self.spec.len(),
                    a
                ),
            });
        }
        Ok(self.apply_resolved(r, executed))
    }

    /// Applies a checked action operator to finite executed actions of the
    /// right length, then constrains the result.
    pub(crate) fn apply_resolved(
        &self,
        r: ResolvedOperator,
        executed: &[Vec<f64>],
    ) -> Vec<Vec<f64>> {
        let mut actions = executed.to_vec();
        self.apply(r.op, r.param, &mut actions);
        for (proposed, exec) in actions.iter_mut().zip(executed) {
            self.constraint.apply(&self.spec, exec, proposed);
        }
        actions
    }

    fn apply(&self, op: usize, param: Option<usize>, actions: &mut [Vec<f64>]) {
        match &self.ops[op].body {
            Body::Baseline { kind, dim } => {
                let delta = self.spec.dims[*dim].standard_accel * self.spec.control_period_s;
                let n = actions.len();
                for (i, a) in actions.iter_mut().enumerate() {
                    let Some(v) = a.get_mut(*dim) else { continue };
                    let sign = match param {
                        Some(0) => -1.0,
                        Some(1) => 1.0,
                        // `zero`, or the parameterless Zero kind.
                        _ => {
                            *v = 0.0;
                            continue;
                        }
                    };
                    *v = match kind {
                        BaselineKind::Static => *v + sign * delta,
                        BaselineKind::Fractional => *v + sign * ALPHA * *v,
                        BaselineKind::IncrementalFractional => {
                            let ramp = (i + 1) as f64 / n as f64;
                            *v + sign * ramp * BETA * *v
                        }
                        BaselineKind::Zero => 0.0,
                        BaselineKind::Ramp => {
                            let step = (i + 1) as f64 * delta;
                            let direction = if *v < 0.0 { -1.0 } else { 1.0 };
                            if sign > 0.0 {
                                *v + direction * step
                            } else {
                                direction * (v.abs() - step).max(0.0)
                            }
                        }
                    };
                }
            }
            Body::Scaffold { children, combos } => {
                let combo = param.and_then(|p| combos.get(p));
                for (c, child) in children.iter().enumerate() {
                    let (lo, hi) = sub_range(child.from_percent, child.to_percent, actions.len());
                    let child_param = child
                        .fixed
                        .or_else(|| combo.and_then(|combo| combo.get(c).copied().flatten()));
                    self.apply(child.op, child_param, &mut actions[lo..hi]);
                }
            }
            Body::ResetGoal => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfd_task::{Positioning, Task};

    fn spec() -> ActionSpec {
        Positioning::new().action_spec()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn sub_ranges_cover_the_segment_without_sharing_points() {
        assert_eq!(sub_range(0, 100, 10), (0, 10));
        assert_eq!(sub_range(0, 75, 4), (0, 3));
        assert_eq!(sub_range(50, 100, 4), (2, 4));
        assert_eq!(sub_range(25, 50, 10), (3, 5));
        assert_eq!(sub_range(0, 50, 1), (0, 1));
        assert_eq!(sub_range(50, 100, 1), (1, 1));
        assert_eq!(sub_range(0, 100, 0), (0, 0));
        for n in 0..50 {
            let (a, b) = sub_range(0, 30, n);
            let (c, d) = sub_range(30, 100, n);
            assert_eq!((a, b, d), (0, c, n));
        }
    }

    #[test]
    fn baseline_formulas() {
        let set = OperatorSet::baseline(&spec()).expect("valid spec");
        let dt = 1.0 / 30.0;
        let exec = vec![vec![0.6, -0.6]; 4];
        // static.v inc: +0.5 dt (inside eta = 1.0 dt).
        let out = set
            .correct_actions("static.v", Some("inc"), &exec)
            .expect("ok");
        assert!(
            out.iter()
                .all(|a| close(a[0], 0.6 + 0.5 * dt) && a[1] == -0.6)
        );
        // static.omega dec: -1.5 dt.
        let out = set
            .correct_actions("static.omega", Some("dec"), &exec)
            .expect("ok");
        assert!(out.iter().all(|a| close(a[1], -0.6 - 1.5 * dt)));
        // fractional.v dec: a - a/3 = 0.4, clamped to 0.6 - 1.0 dt.
        let out = set
            .correct_actions("fractional.v", Some("dec"), &exec)
            .expect("ok");
        assert!(out.iter().all(|a| close(a[0], 0.6 - dt)));
        // Small values: fractional within eta is exact.
        let small = vec![vec![0.03, 0.09]; 3];
        let out = set
            .correct_actions("fractional.omega", Some("inc"), &small)
            .expect("ok");
        assert!(out.iter().all(|a| close(a[1], 0.09 * (1.0 + ALPHA))));
        // Incremental: ramp i/n, i = 1..n.
        let out = set
            .correct_actions("incremental_fractional.v", Some("inc"), &small)
            .expect("ok");
        for (i, a) in out.iter().enumerate() {
            let ramp = (i + 1) as f64 / 3.0;
            assert!(close(a[0], 0.03 * (1.0 + ramp * BETA)), "{i}: {a:?}");
        }
        // Zero, and the `zero` parameter, move towards 0 by at most eta.
        let out = set.correct_actions("zero.v", None, &small).expect("ok");
        assert!(out.iter().all(|a| a[0] == 0.0 && a[1] == 0.09));
        let out = set
            .correct_actions("static.omega", Some("zero"), &exec)
            .expect("ok");
        assert!(out.iter().all(|a| close(a[1], -0.6 + 3.0 * dt)));
    }

    #[test]
    fn constraint_holds_eta_and_limits() {
        let s = spec();
        let mut a = vec![5.0, f64::NAN];
        constrain_action(&s, &[1.19, 0.2], &mut a);
        assert_eq!(a, vec![1.2, 0.2]);
        let mut a = vec![-5.0, -5.0];
        constrain_action(&s, &[0.0, 0.0], &mut a);
        assert!(close(a[0], -1.0 / 30.0) && close(a[1], -0.1));
    }

    #[test]
    fn limits_constraint_holds_only_the_limits() {
        let s = spec();
        let mut a = vec![0.0, -0.0];
        Constraint::Limits.apply(&s, &[0.8, 0.5], &mut a);
        assert_eq!(a, vec![0.0, 0.0]);
        let mut a = vec![5.0, f64::NAN];
        Constraint::Limits.apply(&s, &[0.8, 0.2], &mut a);
        assert_eq!(a, vec![1.2, 0.2]);
        let mut a = vec![-5.0, f64::INFINITY];
        Constraint::Limits.apply(&s, &[0.0, -0.3], &mut a);
        assert_eq!(a, vec![-1.2, -0.3]);
        // Eta on the same stop: one reachable step.
        let mut a = vec![0.0, 0.0];
        Constraint::Eta.apply(&s, &[0.8, 0.5], &mut a);
        assert!(
            close(a[0], 0.8 - 1.0 / 30.0) && close(a[1], 0.5 - 0.1),
            "{a:?}"
        );
        for c in Constraint::ALL {
            assert_eq!(Constraint::from_name(c.as_str()), Some(c));
        }
        assert_eq!(Constraint::from_name("ETA"), None);
    }

    #[test]
    fn ramp_changes_speed_at_the_standard_acceleration() {
        let set = OperatorSet::baseline(&spec()).expect("valid");
        let delta = 0.5 / 30.0;
        // From rest, inc ramps forwards: i * delta (within eta for i = 1, 2).
        let rest = vec![vec![0.0, 0.0]; 2];
        let out = set
            .correct_actions("ramp.v", Some("inc"), &rest)
            .expect("ok");
        assert!(
            close(out[0][0], delta) && close(out[1][0], 2.0 * delta),
            "{out:?}"
        );
        assert!(out.iter().all(|a| a[1] == 0.0));
        // Backwards motion speeds up backwards; dec slows towards 0 and stops.
        let back = vec![vec![-0.02, 0.0]; 2];
        let out = set
            .correct_actions("ramp.v", Some("inc"), &back)
            .expect("ok");
        assert!(close(out[0][0], -0.02 - delta) && close(out[1][0], -0.02 - 2.0 * delta));
        let out = set
            .correct_actions("ramp.v", Some("dec"), &back)
            .expect("ok");
        assert!(
            close(out[0][0], -0.02 + delta) && out[1][0] == 0.0,
            "{out:?}"
        );
        let out = set
            .correct_actions("ramp.v", Some("dec"), &rest)
            .expect("ok");
        assert!(out.iter().all(|a| a[0] == 0.0));
        // Under eta a longer ramp is held to one reachable step.
        let out = set
            .correct_actions("ramp.v", Some("inc"), &vec![vec![0.0, 0.0]; 5])
            .expect("ok");
        assert!(close(out[4][0], 1.0 / 30.0), "{out:?}");
        assert_eq!(
            set.get("ramp.omega").expect("baseline").params,
            ["dec", "inc"]
        );
    }

    #[test]
    fn the_constraint_key_is_required_and_checked() {
        let ops = "\n[[operator]]\nname = \"stop\"\nchildren = [{ operator = \"zero.v\" }]\n";
        let exec = vec![vec![0.8, 0.0]];
        for (name, want) in [("eta", 0.8 - 1.0 / 30.0), ("limits", 0.0)] {
            let set = parse(&format!(
                "version = 1\nname = \"t\"\nconstraint = \"{name}\"\n{ops}"
            ))
            .expect("valid");
            assert_eq!(set.constraint().as_str(), name);
            let out = set.correct_actions("stop", None, &exec).expect("ok");
            assert!(close(out[0][0], want), "{name}: {out:?}");
        }
        assert_eq!(
            OperatorSet::baseline(&spec()).expect("valid").constraint(),
            Constraint::Eta
        );
        // Missing: refused at the version line, naming both choices.
        let (line, text) = err_line(&format!("# a comment\nversion = 1\nname = \"t\"\n{ops}"));
        assert_eq!(line, 2, "{text}");
        assert!(
            text.starts_with("ops.toml:2: `constraint`: the set states no constraint"),
            "{text}"
        );
        assert!(
            text.contains("`eta`") && text.contains("`limits`"),
            "{text}"
        );
        // Unknown value: refused at its line.
        let (line, text) = err_line(&format!(
            "version = 1\nname = \"t\"\n\nconstraint = \"none\"\n{ops}"
        ));
        assert_eq!(line, 4, "{text}");
        assert!(text.contains("`none` is not a constraint"), "{text}");
        // Not a string: a parse error at its line.
        let (line, text) = err_line(&format!("version = 1\nname = \"t\"\nconstraint = 1\n{ops}"));
        assert_eq!(line, 3, "{text}");
    }

    #[test]
    fn wrong_calls_are_errors() {
        let set = OperatorSet::baseline(&spec()).expect("valid");
        let exec = vec![vec![0.0, 0.0]];
        assert!(matches!(
            set.correct_actions("static.heading", Some("inc"), &exec),
            Err(Error::DimensionNotInTask { .. })
        ));
        assert!(matches!(
            set.correct_actions("static.v", None, &exec),
            Err(Error::MissingParameter { .. })
        ));
        assert!(matches!(
            set.correct_actions("zero.v", Some("inc"), &exec),
            Err(Error::UnexpectedParameter { .. })
        ));
        assert!(matches!(
            set.correct_actions("static.v", Some("up"), &exec),
            Err(Error::UnknownParameter { .. })
        ));
        assert!(matches!(
            set.correct_actions("static.v", Some("inc"), &[vec![0.0]]),
            Err(Error::InvalidTrace { .. })
        ));
        assert!(matches!(
            set.correct_actions("wiggle", None, &exec),
            Err(Error::UnknownOperator { .. })
        ));
    }

    fn parse(text: &str) -> Result<OperatorSet, Error> {
        OperatorSet::parse("ops.toml", text, &spec())
    }

    #[test]
    fn scaffolded_operators_compose_children_on_their_ranges() {
        let set = parse(
            r#"
version = 1
name = "test"
constraint = "eta"

[[operator]]
name = "adjust_turn"
children = [
  { operator = "fractional.omega" },
  { operator = "fractional.v" },
]
params = [
  { name = "tighten", children = ["inc", "dec"] },
  { name = "loosen", children = ["dec", "inc"] },
]

[[operator]]
name = "split"
children = [
  { operator = "static.v", percent = [0, 75] },
  { operator = "static.omega", percent = [50, 100] },
]
params = [{ name = "up", children = ["inc", "inc"] }]

[[operator]]
name = "twice"
children = [{ operator = "static.omega", param = "inc" }, { operator = "static.omega", param = "inc" }]

[[operator]]
name = "nested"
children = [{ operator = "adjust_turn", param = "tighten", percent = [50, 100] }]
"#,
        )
        .expect("valid set");
        let dt = 1.0 / 30.0;
        let exec = vec![vec![0.03, 0.06]; 4];
        let out = set
            .correct_actions("adjust_turn", Some("tighten"), &exec)
            .expect("ok");
        assert!(
            out.iter()
                .all(|a| close(a[1], 0.06 * (1.0 + ALPHA)) && close(a[0], 0.03 * (1.0 - ALPHA)))
        );
        let out = set.correct_actions("split", Some("up"), &exec).expect("ok");
        let v_changed: Vec<bool> = out.iter().map(|a| a[0] != 0.03).collect();
        let w_changed: Vec<bool> = out.iter().map(|a| a[1] != 0.06).collect();
        assert_eq!(v_changed, [true, true, true, false]);
        assert_eq!(w_changed, [false, false, true, true]);
        let out = set.correct_actions("twice", None, &exec).expect("ok");
        assert!(out.iter().all(|a| close(a[1], 0.06 + 2.0 * 1.5 * dt)));
        let out = set.correct_actions("nested", None, &exec).expect("ok");
        assert_eq!(out[0], exec[0]);
        assert_eq!(out[1], exec[1]);
        assert!(close(out[3][1], 0.06 * (1.0 + ALPHA)));
        let info = set.get("adjust_turn").expect("defined");
        assert_eq!(info.params, ["tighten", "loosen"]);
        assert_eq!(info.line, 6);
        assert!(set.offered().iter().all(|o| !o.name.contains('.')));
    }

    fn err_line(text: &str) -> (usize, String) {
        match parse(text) {
            Ok(_) => panic!("expected an error for:\n{text}"),
            Err(e) => {
                let line = match &e {
                    Error::Malformed { at, .. }
                    | Error::UnsupportedVersion { at, .. }
                    | Error::InvalidValue { at, .. }
                    | Error::UnknownOperator { at, .. }
                    | Error::UnknownParameter { at, .. }
                    | Error::MissingParameter { at, .. }
                    | Error::UnexpectedParameter { at, .. }
                    | Error::DimensionNotInTask { at, .. }
                    | Error::OperatorCycle { at, .. }
                    | Error::DuplicateOperator { at, .. }
                    | Error::InvalidOperator { at, .. } => {
                        assert_eq!(at.file, "ops.toml");
                        at.line
                    }
                    other => panic!("unexpected error {other:?}"),
                };
                (line, e.to_string())
            }
        }
    }

    #[test]
    fn bad_sets_are_errors_at_file_and_line() {
        let head = "version = 1\nname = \"t\"\nconstraint = \"eta\"\n";
        let cases: &[(&str, usize, &str)] = &[
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"b\" }]\n",
                6,
                "unknown operator `b`",
            ),
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"static.heading\", param = \"inc\" }]\n",
                6,
                "dimension `heading`",
            ),
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"b\" }]\n\n[[operator]]\nname = \"b\"\nchildren = [{ operator = \"a\" }]\n",
                10,
                "a -> b -> a",
            ),
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"a\" }]\n",
                6,
                "a -> a",
            ),
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"static.v\", param = \"up\" }]\n",
                6,
                "no parameter `up`",
            ),
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"static.v\" }]\n",
                6,
                "needs a parameter",
            ),
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"zero.v\" }]\nparams = [{ name = \"p\", children = [\"inc\"] }]\n",
                7,
                "takes no parameter",
            ),
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"static.v\" }]\nparams = [{ name = \"p\", children = [\"inc\", \"dec\"] }]\n",
                7,
                "lists 2 child parameters",
            ),
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"zero.v\", percent = [50, 50] }]\n",
                6,
                "percent",
            ),
            (
                "[[operator]]\nname = \"a\"\nchildren = [{ operator = \"zero.v\" }]\n\n[[operator]]\nname = \"a\"\nobservation = \"reset_goal\"\n",
                9,
                "defined twice (first at line 4)",
            ),
            (
                "[[operator]]\nname = \"r\"\nobservation = \"reset_goal\"\n\n[[operator]]\nname = \"a\"\nchildren = [{ operator = \"r\" }]\n",
                10,
                "observation-modifying",
            ),
            (
                "[[operator]]\nname = \"a\"\nobservation = \"reset_heading\"\n",
                6,
                "unknown observation operator",
            ),
            (
                "[[operator]]\nname = \"a\"\n",
                4,
                "exactly one of `children`",
            ),
            (
                "[[operator]]\nname = \"A.b\"\nobservation = \"reset_goal\"\n",
                5,
                "lowercase",
            ),
            (
                "[[operator]]\nname = \"a\"\nobservation = \"reset_goal\"\ncolour = 1\n",
                7,
                "unknown field `colour`",
            ),
            ("[[operator]]\nlabel = \"x\"\n", 4, "missing field `name`"),
        ];
        for (body, line, needle) in cases {
            let (got, text) = err_line(&format!("{head}{body}"));
            assert_eq!(got, *line, "{text}");
            assert!(text.contains(needle), "`{needle}` not in: {text}");
            assert!(text.starts_with(&format!("ops.toml:{line}: ")), "{text}");
        }
        let (line, text) = err_line("version = 2\nname = \"t\"\n");
        assert_eq!(line, 1, "{text}");
    }

    #[test]
    fn exponential_nesting_is_refused() {
        let mut text = String::from("version = 1\nname = \"t\"\nconstraint = \"eta\"\n");
        text.push_str(
            "[[operator]]\nname = \"l0\"\nchildren = [{ operator = \"zero.v\" }, { operator = \"zero.v\" }]\n",
        );
        for i in 1..16 {
            text.push_str(&format!(
                "[[operator]]\nname = \"l{i}\"\nchildren = [{{ operator = \"l{p}\" }}, {{ operator = \"l{p}\" }}]\n",
                p = i - 1
            ));
        }
        let (_, msg) = err_line(&text);
        assert!(msg.contains("baseline applications"), "{msg}");
    }
}
