//! The crate's one error type, and where in which file an error is.

use std::fmt;

/// A place in an input file: its name as the caller gave it and a 1-based
/// line. Line 0 means "the file as a whole" (or a call that had no file).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Location {
    /// File name, as given to the parser (a path, or `<memory>`).
    pub file: String,
    /// 1-based line; 0 when the error has no line.
    pub line: usize,
}

impl Location {
    /// A location in `file` at `line`.
    pub fn new(file: &str, line: usize) -> Self {
        Self {
            file: file.to_owned(),
            line,
        }
    }

    /// The line of byte `offset` of `text`, as a location in `file`.
    pub(crate) fn at_offset(file: &str, text: &str, offset: usize) -> Self {
        Self::new(file, line_of(text, offset))
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}", self.file)
        } else {
            write!(f, "{}:{}", self.file, self.line)
        }
    }
}

/// 1-based line number of byte `offset` in `text` (clamped to the text).
pub(crate) fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// Everything that can go wrong in this crate. Errors about a file name the
/// file and line ([`Location`]) and say why; errors about an execution trace
/// name the step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The file is not well-formed TOML, or its shape is wrong (a missing or
    /// unknown field, a value of the wrong type), as the TOML parser saw it.
    #[error("{at}: {message}")]
    Malformed {
        /// Where.
        at: Location,
        /// The parser's explanation.
        message: String,
    },
    /// The file declares a format version this build does not read.
    #[error("{at}: {what} version {found} is not supported (this build reads {supported})")]
    UnsupportedVersion {
        /// Where.
        at: Location,
        /// `annotation` or `operator set`.
        what: &'static str,
        /// Version in the file.
        found: i64,
        /// Version this build reads.
        supported: i64,
    },
    /// A field has a value outside what it allows.
    #[error("{at}: `{field}`: {reason}")]
    InvalidValue {
        /// Where.
        at: Location,
        /// Field name.
        field: &'static str,
        /// The rule broken.
        reason: String,
    },
    /// An annotation item does not have exactly one segment kind.
    #[error("{at}: an item needs exactly one of `steps` or `time_s`; found {found}")]
    SegmentChoice {
        /// Where (the item's header).
        at: Location,
        /// The segment fields present (`none` when none).
        found: String,
    },
    /// An annotation item does not have exactly one piece of feedback.
    #[error("{at}: an item needs exactly one of `critique`, `credit` or `operator`; found {found}")]
    FeedbackChoice {
        /// Where (the item's header).
        at: Location,
        /// The feedback fields present (`none` when none).
        found: String,
    },
    /// No operator of this name is offered (or defined).
    #[error("{at}: unknown operator `{name}` (known: {known})")]
    UnknownOperator {
        /// Where the name was written.
        at: Location,
        /// The name.
        name: String,
        /// The names that would have been accepted, comma separated.
        known: String,
    },
    /// The operator has no parameter of this name.
    #[error("{at}: operator `{operator}` has no parameter `{param}` (known: {known})")]
    UnknownParameter {
        /// Where.
        at: Location,
        /// Operator name.
        operator: String,
        /// The parameter written.
        param: String,
        /// The operator's parameters, comma separated.
        known: String,
    },
    /// The operator needs a parameter and none was given.
    #[error("{at}: operator `{operator}` needs a parameter `param` (one of: {known})")]
    MissingParameter {
        /// Where.
        at: Location,
        /// Operator name.
        operator: String,
        /// The operator's parameters, comma separated.
        known: String,
    },
    /// A parameter was given to an operator that takes none (or to a critique
    /// or credit).
    #[error("{at}: `{operator}` takes no parameter, but `param = \"{param}\"` was given")]
    UnexpectedParameter {
        /// Where.
        at: Location,
        /// Operator name (or `critique` / `credit`).
        operator: String,
        /// The parameter written.
        param: String,
    },
    /// The operator acts on an action dimension the task does not have.
    #[error(
        "{at}: operator `{operator}` acts on action dimension `{dim}`, which the task lacks (its dimensions: {task_dims})"
    )]
    DimensionNotInTask {
        /// Where.
        at: Location,
        /// Operator name.
        operator: String,
        /// The missing dimension.
        dim: String,
        /// The task's action dimensions, comma separated.
        task_dims: String,
    },
    /// Two items of an annotation are identical.
    #[error("{at}: duplicate item: same segment and feedback as the item at line {first_line}")]
    DuplicateItem {
        /// Where (the later item).
        at: Location,
        /// Line of the first item.
        first_line: usize,
    },
    /// Two items cover a common step in a combination that is not allowed.
    #[error(
        "{at}: this {kind} item overlaps the {other_kind} item at line {other_line} on steps {first_step}..={last_step} ({rule})"
    )]
    OverlappingItems {
        /// Where (the later item).
        at: Location,
        /// Kind of this item (`critique`, `credit`, `operator`).
        kind: &'static str,
        /// Line of the other item.
        other_line: usize,
        /// Kind of the other item.
        other_kind: &'static str,
        /// First shared step index.
        first_step: u64,
        /// Last shared step index.
        last_step: u64,
        /// Why this overlap is refused.
        rule: &'static str,
    },
    /// The annotation is for another log than the execution given.
    #[error(
        "{at}: annotation is for log sha256 {annotation}, but the execution's log hashes to {execution}"
    )]
    LogHashMismatch {
        /// Where (the `log_sha256` line).
        at: Location,
        /// Hash in the annotation.
        annotation: String,
        /// Hash of the execution's log.
        execution: String,
    },
    /// The annotation is for another episode of the log.
    #[error(
        "{at}: annotation is for episode {annotation}, but the execution is episode {execution}"
    )]
    EpisodeMismatch {
        /// Where.
        at: Location,
        /// Episode in the annotation.
        annotation: u64,
        /// Episode of the execution.
        execution: u64,
    },
    /// The annotation names another task than the one feedback is applied for.
    #[error(
        "{at}: annotation is for task `{annotation}`, but feedback is applied for task `{task}`"
    )]
    TaskMismatch {
        /// Where.
        at: Location,
        /// Task in the annotation.
        annotation: String,
        /// Task of the session.
        task: String,
    },
    /// The annotation names another operator set than the one in use.
    #[error("{at}: annotation uses operator set `{annotation}`, but the set in use is `{set}`")]
    OperatorSetMismatch {
        /// Where.
        at: Location,
        /// Set named by the annotation.
        annotation: String,
        /// Set in use.
        set: String,
    },
    /// A segment reaches outside the execution.
    #[error("{at}: segment {segment} is outside the execution ({execution})")]
    SegmentOutsideExecution {
        /// Where.
        at: Location,
        /// The segment as written.
        segment: String,
        /// What the execution covers.
        execution: String,
    },
    /// A segment inside the execution selects no recorded step (a gap).
    #[error("{at}: segment {segment} selects no step of the execution (it falls in a gap)")]
    EmptySegment {
        /// Where.
        at: Location,
        /// The segment as written.
        segment: String,
    },
    /// Scaffolded operators refer to each other in a cycle.
    #[error("{at}: operator cycle: {cycle}")]
    OperatorCycle {
        /// Where the reference closing the cycle is written.
        at: Location,
        /// The cycle, `a -> b -> a`.
        cycle: String,
    },
    /// Two operators of a set have the same name.
    #[error("{at}: operator `{name}` is defined twice (first at line {first_line})")]
    DuplicateOperator {
        /// Where (the second definition).
        at: Location,
        /// The name.
        name: String,
        /// Line of the first definition (0 for a baseline operator).
        first_line: usize,
    },
    /// An operator definition breaks a rule of the operator language.
    #[error("{at}: operator `{operator}`: {reason}")]
    InvalidOperator {
        /// Where.
        at: Location,
        /// Operator name.
        operator: String,
        /// The rule broken.
        reason: String,
    },
    /// The operator cannot be applied to this execution.
    #[error("{at}: operator `{operator}` cannot be applied here: {reason}")]
    NotApplicable {
        /// Where.
        at: Location,
        /// Operator name.
        operator: String,
        /// Why.
        reason: String,
    },
    /// A critique covers a step that no policy predicted (so no point's
    /// critique scale can be raised for it).
    #[error("{at}: critique covers step {step_index}, which has no prediction record")]
    MissingPrediction {
        /// Where (the item).
        at: Location,
        /// The step.
        step_index: u64,
    },
    /// The task's observation function refused a state while recomputing.
    #[error("{at}: recomputing the observation of step {step_index}: {source}")]
    Observation {
        /// Where (the item).
        at: Location,
        /// The step.
        step_index: u64,
        /// The task's error.
        source: lfd_task::Error,
    },
    /// The execution trace given is not usable.
    #[error("execution trace: {reason}")]
    InvalidTrace {
        /// What is wrong, naming the step.
        reason: String,
    },
    /// The operator set was compiled for another action space than the task's.
    #[error(
        "operator set `{set}` was built for action dimensions {set_dims}, task `{task}` has {task_dims}"
    )]
    ActionSpecMismatch {
        /// Set name.
        set: String,
        /// The set's dimensions and limits.
        set_dims: String,
        /// Task name.
        task: String,
        /// The task's dimensions and limits.
        task_dims: String,
    },
    /// The action spec an operator set is built on is unusable.
    #[error("action spec: {reason}")]
    ActionSpec {
        /// The spec's own complaint.
        reason: String,
    },
    /// The same annotation was applied twice in one session.
    #[error(
        "{file}: this annotation (content sha256 {content_sha256}) was already applied in this run (as {first_file})"
    )]
    AlreadyApplied {
        /// File applied the second time.
        file: String,
        /// File applied the first time.
        first_file: String,
        /// Content hash they share.
        content_sha256: String,
    },
    /// Adding feedback to a dataset or routing it failed in the policy core.
    #[error("{what}: {source}")]
    Policy {
        /// What was being done.
        what: &'static str,
        /// The policy core's error.
        source: lfd_policy::Error,
    },
    /// A point was predicted by a sub-policy the router does not know.
    #[error(
        "point {point_id}: predicted by sub-policy `{name}`, unknown to the router (known: {known})"
    )]
    UnknownSubPolicy {
        /// The point.
        point_id: u64,
        /// The sub-policy name recorded in the trace (`<none>` if none).
        name: String,
        /// The router's sub-policies.
        known: String,
    },
    /// No shipped operator set has this name.
    #[error("no shipped operator set `{name}` (shipped: {known})")]
    UnknownOperatorSet {
        /// The name asked for.
        name: String,
        /// The shipped names.
        known: String,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_one_based_and_clamped() {
        let text = "a\nbb\n\nc";
        assert_eq!(line_of(text, 0), 1);
        assert_eq!(line_of(text, 1), 1);
        assert_eq!(line_of(text, 2), 2);
        assert_eq!(line_of(text, 5), 3);
        assert_eq!(line_of(text, 6), 4);
        assert_eq!(line_of(text, 1000), 4);
        assert_eq!(Location::new("f.toml", 3).to_string(), "f.toml:3");
        assert_eq!(Location::new("f.toml", 0).to_string(), "f.toml");
    }
}
