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
/// `annotation:LINE:`, which [`item_error`] maps to an item number.
const MEMORY_NAME: &str = "annotation";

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

fn read_sha(path: &Path) -> Result<Option<String>, std::io::Error> {
    match std::fs::read(path) {
        Ok(bytes) => Ok(Some(sha256_hex(&bytes))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

impl AnnotationDoc {
    /// Opens `path` for `review`. Never fails on the file's content: a file
    /// that does not parse or is about something else is [`FileState::Refused`]
    /// with a message saying why; only an unreadable file is an error.
    pub fn open(path: &Path, review: &Review, force: bool) -> Result<Self, Error> {
        let mut doc = Self {
            path: path.to_path_buf(),
            state: FileState::New,
            message: None,
            disk_sha256: None,
            teacher: None,
            allow_operator_overlap: false,
            items: Vec::new(),
            force,
        };
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(doc),
            Err(e) => return Err(Error::io(path, "read", e)),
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

    /// Where "save as" writes: the first free `<stem>.N.toml` beside the file.
    pub fn save_as_path(&self) -> PathBuf {
        let stem = self.path.file_stem().map_or_else(
            || "annotation".to_owned(),
            |s| s.to_string_lossy().into_owned(),
        );
        let dir = self.path.parent().unwrap_or_else(|| Path::new(""));
        (1..)
            .map(|n| dir.join(format!("{stem}.{n}.toml")))
            .find(|p| !p.exists())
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
            let now = read_sha(&self.path)
                .map_err(|e| SaveError::Io(format!("{}: cannot read: {e}", self.path.display())))?;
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

/// Rewrites `annotation:LINE: reason` as `item N: reason` for the items of
/// `file` (the canonical form the page's items were written to).
fn item_error(file: &AnnotationFile, n_items: usize, e: &lfd_feedback::Error) -> String {
    let msg = e.to_string();
    let prefix = format!("{MEMORY_NAME}:");
    let Some(rest) = msg.strip_prefix(&prefix) else {
        return msg;
    };
    let Some((line, reason)) = rest.split_once(": ") else {
        return msg;
    };
    let Ok(line) = line.parse::<usize>() else {
        return msg;
    };
    let item = (0..n_items).rev().find(|&i| {
        let l = file.item_line(i);
        l > 0 && l <= line
    });
    match item {
        Some(i) => format!("item {}: {reason}", i + 1),
        None => reason.to_owned(),
    }
}

/// Checks an annotation against the review's execution, task and operator
/// set exactly as `lfd apply` will (a fresh [`FeedbackSession`]), and
/// returns its canonical text and what applying it does.
pub fn check(
    review: &Review,
    annotation: &Annotation,
) -> Result<(String, FeedbackBatch), SaveError> {
    let invalid = |m: String| SaveError::Invalid(m);
    let file = AnnotationFile::from_annotation(MEMORY_NAME, annotation).map_err(|e| {
        // Parsing the canonical form fails only on the item shape rules.
        invalid(
            e.to_string()
                .replacen(&format!("{MEMORY_NAME}:"), "line ", 1),
        )
    })?;
    let task = review.task().map_err(|e| invalid(e.to_string()))?;
    let mut session =
        FeedbackSession::new(task, review.operators.clone()).map_err(|e| invalid(e.to_string()))?;
    let batch = session
        .apply(&file, &review.trace)
        .map_err(|e| invalid(item_error(&file, annotation.items.len(), &e)))?;
    Ok((annotation.to_toml(), batch))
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
