//! The annotation file a review edits: opening (new, loaded, or refused
//! when it does not parse or is about another execution), checking a list
//! of items against the execution exactly as `lfd apply` will, previewing
//! one item, and saving atomically without ever overwriting a file that
//! changed on disk or was refused.

use std::path::{Path, PathBuf};

use lfd_feedback::{
    Annotation, AnnotationFile, ExecutionRef, FeedbackBatch, FeedbackSession, Item, sha256_hex,
};

use crate::Error;
use crate::load::Review;

/// Name the in-memory annotation is parsed under; errors then start with
/// `annotation:LINE:`, which [`item_error`] maps to the item.
const MEMORY_NAME: &str = "annotation";

/// The highest `N` of a "save as" name `<stem>.N.toml` tried.
const MAX_SAVE_AS: u32 = 9999;

/// What the file on disk was when the review opened it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FileState {
    /// No file yet: saving creates it.
    New,
    /// A valid annotation of this execution, loaded for editing.
    Loaded,
    /// Does not parse, or is about another execution, task or operator set:
    /// shown, never overwritten unless the review was started with `force`.
    Refused,
}

/// The annotation being edited.
#[derive(Debug, Clone)]
pub struct AnnotationDoc {
    /// Where it is saved.
    pub path: PathBuf,
    /// The file the review was opened with: "save as" names derive from it
    /// (`ann.toml` gives `ann.1.toml`, `ann.2.toml`, ...), however many
    /// times the teacher saves under a new name.
    pub opened_path: PathBuf,
    /// What the file was when opened (or last saved).
    pub state: FileState,
    /// Why it was refused, or what is wrong with a loaded one.
    pub message: Option<String>,
    /// SHA-256 of the file's bytes when opened or last saved (`None`: there
    /// was no file). A save refuses to replace a file that no longer has it.
    pub disk_sha256: Option<String>,
    /// Teacher of the loaded file.
    pub teacher: Option<String>,
    /// `allow_operator_overlap` of the loaded file (kept on save).
    pub allow_operator_overlap: bool,
    /// Items of the loaded file.
    pub items: Vec<Item>,
    /// Overwrite a refused file on an explicit save.
    pub force: bool,
}

/// Why a save did not happen.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SaveError {
    /// The annotation does not validate against the execution.
    Invalid(String),
    /// The file was refused when opened (malformed or foreign).
    Refused(String),
    /// The file changed (or appeared) on disk since it was opened.
    Conflict(String),
    /// Writing failed.
    Io(String),
}

impl std::fmt::Display for SaveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Invalid(m) | Self::Refused(m) | Self::Conflict(m) | Self::Io(m) => f.write_str(m),
        }
    }
}

/// Largest annotation file read, bytes (a hand-written text file; a device
/// or a huge file is refused instead of read without end).
const ANNOTATION_LIMIT_BYTES: u64 = lfd_fs::TEXT_INPUT_LIMIT_BYTES;

/// The bytes of the annotation file, `None` when there is none. Anything but
/// a regular file (a FIFO, a device, a directory), or a file over
/// [`ANNOTATION_LIMIT_BYTES`], is an error rather than a hang.
fn read_existing(path: &Path) -> Result<Option<Vec<u8>>, lfd_fs::Error> {
    match lfd_fs::read_bounded(path, ANNOTATION_LIMIT_BYTES) {
        Ok(bytes) => Ok(Some(bytes)),
        Err(lfd_fs::Error::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

fn read_sha(path: &Path) -> Result<Option<String>, lfd_fs::Error> {
    Ok(read_existing(path)?.map(|bytes| sha256_hex(&bytes)))
}

impl AnnotationDoc {
    /// Opens `path` for `review`. Never fails on the file's content: a file
    /// that does not parse or is about something else is [`FileState::Refused`]
    /// with a message saying why; only an unreadable file is an error.
    pub fn open(path: &Path, review: &Review, force: bool) -> Result<Self, Error> {
        let mut doc = Self {
            path: path.to_path_buf(),
            opened_path: path.to_path_buf(),
            state: FileState::New,
            message: None,
            disk_sha256: None,
            teacher: None,
            allow_operator_overlap: false,
            items: Vec::new(),
            force,
        };
        let Some(bytes) = read_existing(path)? else {
            return Ok(doc);
        };
        doc.disk_sha256 = Some(sha256_hex(&bytes));
        let shown = path.display().to_string();
        let refuse = |doc: &mut Self, why: String| {
            doc.state = FileState::Refused;
            doc.message = Some(format!(
                "{why}. It is shown as found and will not be overwritten: save under a new \
                 name, or restart with --force to replace it."
            ));
        };
        let Ok(text) = String::from_utf8(bytes) else {
            refuse(
                &mut doc,
                format!("{shown} is not UTF-8 text, so not an annotation file"),
            );
            return Ok(doc);
        };
        let file = match AnnotationFile::parse(&shown, &text) {
            Ok(f) => f,
            Err(e) => {
                refuse(&mut doc, format!("{e} (not a valid annotation file)"));
                return Ok(doc);
            }
        };
        let a = file.annotation();
        let foreign = if !a
            .execution
            .log_sha256
            .eq_ignore_ascii_case(&review.log_sha256)
            || a.execution.episode_id != review.episode_id
        {
            Some(format!(
                "{shown} is about log {} episode {}, and this review is of log {} episode {}",
                short(&a.execution.log_sha256),
                a.execution.episode_id,
                short(&review.log_sha256),
                review.episode_id
            ))
        } else if let Some(t) = a.task.as_ref().filter(|t| **t != review.task_name) {
            Some(format!(
                "{shown} was written for task `{t}`, this review is of task `{}`",
                review.task_name
            ))
        } else {
            a.operator_set
                .as_ref()
                .filter(|s| *s != review.operators.name())
                .map(|s| {
                    format!(
                        "{shown} names operator set `{s}`, this review offers `{}`",
                        review.operators.name()
                    )
                })
        };
        if let Some(why) = foreign {
            refuse(&mut doc, why);
            return Ok(doc);
        }
        doc.state = FileState::Loaded;
        doc.teacher = Some(a.teacher.clone());
        doc.allow_operator_overlap = a.allow_operator_overlap;
        doc.items = a.items.clone();
        if let Err(e) = kind_check(review, &doc.items) {
            doc.message = Some(format!(
                "{e}. Delete that item: the file can only be saved without it."
            ));
            return Ok(doc);
        }
        let mut session = FeedbackSession::new(review.task()?, review.operators.clone())?;
        if let Err(e) = session.apply(&file, &review.trace) {
            doc.message = Some(format!(
                "{e}. Fix or delete that item: the file can only be saved when it applies."
            ));
        }
        Ok(doc)
    }

    /// The annotation these items make.
    pub fn annotation(&self, review: &Review, teacher: &str, items: Vec<Item>) -> Annotation {
        Annotation {
            teacher: teacher.to_owned(),
            task: Some(review.task_name.clone()),
            operator_set: Some(review.operators.name().to_owned()),
            allow_operator_overlap: self.allow_operator_overlap,
            execution: ExecutionRef {
                log_sha256: review.log_sha256.clone(),
                episode_id: review.episode_id,
            },
            items,
        }
    }

    /// Where "save as" writes: the first free `<stem>.N.toml` beside the
    /// file the review was opened with (`<stem>` is that file's, so a second
    /// "save as" of `ann.toml` is `ann.2.toml`, not `ann.1.1.toml`). A name
    /// taken by anything, a dangling link included, is skipped; the save
    /// itself never replaces a file either ([`write_atomically`] without
    /// `replace`).
    pub fn save_as_path(&self) -> PathBuf {
        let base = &self.opened_path;
        let stem = base.file_stem().map_or_else(
            || "annotation".to_owned(),
            |s| s.to_string_lossy().into_owned(),
        );
        let dir = base.parent().unwrap_or_else(|| Path::new(""));
        (1..=MAX_SAVE_AS)
            .map(|n| dir.join(format!("{stem}.{n}.toml")))
            .find(|p| p.symlink_metadata().is_err())
            .unwrap_or_else(|| dir.join(format!("{stem}.new.toml")))
    }

    /// Validates `annotation` and writes it (temporary file, then rename).
    /// `save_as` writes to [`Self::save_as_path`] instead and never replaces
    /// a file. Returns the path written.
    pub fn save(
        &mut self,
        review: &Review,
        annotation: &Annotation,
        save_as: bool,
    ) -> Result<PathBuf, SaveError> {
        let text = check(review, annotation).map(|(text, _)| text)?;
        let target = if save_as {
            self.save_as_path()
        } else {
            if self.state == FileState::Refused && !self.force {
                return Err(SaveError::Refused(format!(
                    "{} was not overwritten: {}",
                    self.path.display(),
                    self.message.clone().unwrap_or_default()
                )));
            }
            let now = read_sha(&self.path).map_err(|e| SaveError::Io(e.to_string()))?;
            if now != self.disk_sha256 {
                return Err(SaveError::Conflict(format!(
                    "{} {} since the review opened it; nothing was written. Reload the page \
                     to see the file as it is now, or save under a new name.",
                    self.path.display(),
                    if self.disk_sha256.is_none() {
                        "appeared"
                    } else {
                        "changed on disk"
                    }
                )));
            }
            self.path.clone()
        };
        let replace = !save_as && self.disk_sha256.is_some();
        write_atomically(&target, text.as_bytes(), replace)?;
        self.path = target.clone();
        self.state = FileState::Loaded;
        self.message = None;
        self.disk_sha256 = Some(sha256_hex(text.as_bytes()));
        self.teacher = Some(annotation.teacher.clone());
        self.items = annotation.items.clone();
        Ok(target)
    }
}

fn short(sha: &str) -> &str {
    sha.get(..12).unwrap_or(sha)
}

/// 1-based lines of the `[[item]]` headers of a canonical annotation text
/// ([`Annotation::to_toml`] quotes every value, so no value can hold such a
/// line).
fn item_header_lines(text: &str) -> Vec<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| *l == "[[item]]")
        .map(|(i, _)| i + 1)
        .collect()
}

/// A float in a message: at most three decimals, no trailing zeros.
fn short_float(v: f64) -> String {
    let t = format!("{v:.3}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t.is_empty() || t == "-" {
        "0".to_owned()
    } else {
        t.to_owned()
    }
}

/// How the teacher knows item `index` (0-based) on the page:
/// `item 3 (turn_tightness: more, steps 40-80)`.
pub fn describe_item(index: usize, item: &Item) -> String {
    let what = match &item.feedback {
        lfd_feedback::Feedback::Critique => "critique".to_owned(),
        lfd_feedback::Feedback::Credit => "credit".to_owned(),
        lfd_feedback::Feedback::Operator { name, .. } if name.trim().is_empty() => {
            "operator".to_owned()
        }
        lfd_feedback::Feedback::Operator { name, param: None } => name.clone(),
        lfd_feedback::Feedback::Operator {
            name,
            param: Some(p),
        } => format!("{name}: {p}"),
    };
    let segment = match item.segment {
        lfd_feedback::Segment::Steps { first, last } => format!("steps {first}-{last}"),
        lfd_feedback::Segment::Time { from_s, to_s } => {
            format!("{}-{} s", short_float(from_s), short_float(to_s))
        }
    };
    format!("item {} ({what}, {segment})", index + 1)
}

/// An error about the in-memory canonical text of `annotation`, told in
/// the page's terms: the item it is about (number, feedback and segment)
/// instead of a line of a file the teacher never sees. References to other
/// items ("the item at line 12") are rewritten the same way.
fn item_error(annotation: &Annotation, headers: &[usize], e: &lfd_feedback::Error) -> String {
    use lfd_feedback::Error as E;
    let cite = |line: usize| {
        headers
            .iter()
            .rposition(|&h| h > 0 && h <= line)
            .and_then(|i| annotation.items.get(i).map(|it| describe_item(i, it)))
    };
    let located = |line: usize, reason: String| match cite(line) {
        Some(item) => format!("{item}: {reason}"),
        None => reason,
    };
    match e {
        E::DuplicateItem { at, first_line } => located(
            at.line,
            format!(
                "duplicate item: same segment and feedback as {}",
                cite(*first_line).unwrap_or_else(|| "another item".to_owned())
            ),
        ),
        E::OverlappingItems {
            at,
            kind,
            other_line,
            other_kind,
            first_step,
            last_step,
            rule,
        } => located(
            at.line,
            format!(
                "this {kind} item overlaps {} on steps {first_step}..={last_step} ({rule})",
                cite(*other_line).unwrap_or_else(|| format!("a {other_kind} item"))
            ),
        ),
        _ => {
            let msg = e.to_string();
            let Some(rest) = msg.strip_prefix(MEMORY_NAME) else {
                return msg;
            };
            if let Some(reason) = rest.strip_prefix(": ") {
                return reason.to_owned();
            }
            let Some((line, reason)) = rest.strip_prefix(':').and_then(|r| r.split_once(": "))
            else {
                return msg;
            };
            match line.parse::<usize>() {
                Ok(line) => located(line, reason.to_owned()),
                Err(_) => msg,
            }
        }
    }
}

/// Refuses the first item whose feedback the reviewed policy's kind cannot
/// use (a critique on an `lwr` execution, a correction on a `bc` one),
/// citing the item and the kinds that would use it.
fn kind_check(review: &Review, items: &[Item]) -> Result<(), String> {
    for (i, item) in items.iter().enumerate() {
        if let Some(why) = crate::kinds::refusal(review.policy.kind, &item.feedback) {
            return Err(format!("{}: {why}", describe_item(i, item)));
        }
    }
    Ok(())
}

/// Checks an annotation against the review's execution, the kind of its
/// policy (feedback the kind cannot use is refused), task and operator
/// set exactly as `lfd apply` will (a fresh [`FeedbackSession`]), and
/// returns its canonical text and what applying it does. Errors cite the
/// item they are about ([`describe_item`]), never a line of the canonical
/// text.
pub fn check(
    review: &Review,
    annotation: &Annotation,
) -> Result<(String, FeedbackBatch), SaveError> {
    let invalid = |m: String| SaveError::Invalid(m);
    let text = annotation.to_toml();
    let headers = item_header_lines(&text);
    let file = AnnotationFile::parse(MEMORY_NAME, &text)
        .map_err(|e| invalid(item_error(annotation, &headers, &e)))?;
    kind_check(review, &annotation.items).map_err(invalid)?;
    let task = review.task().map_err(|e| invalid(e.to_string()))?;
    let mut session =
        FeedbackSession::new(task, review.operators.clone()).map_err(|e| invalid(e.to_string()))?;
    let batch = session
        .apply(&file, &review.trace)
        .map_err(|e| invalid(item_error(annotation, &headers, &e)))?;
    Ok((text, batch))
}

/// Writes `bytes` to a temporary file beside `path` (creating its
/// directory), syncs it, and moves it into place, through [`lfd_fs`]: with
/// `replace`, by rename (the old file or the new one, never half of one);
/// without, only if no file of that name exists (a file that appeared
/// meanwhile is never replaced: [`SaveError::Conflict`]). The temporary is
/// exclusive, never follows a link, and is removed on failure.
pub fn write_atomically(path: &Path, bytes: &[u8], replace: bool) -> Result<(), SaveError> {
    lfd_fs::create_parent_dir(path)
        .and_then(|()| {
            if replace {
                lfd_fs::write_atomically(path, bytes)
            } else {
                lfd_fs::write_new(path, bytes)
            }
        })
        .map_err(|e| match e {
            lfd_fs::Error::Exists { .. } => SaveError::Conflict(e.to_string()),
            other => SaveError::Io(other.to_string()),
        })
}
