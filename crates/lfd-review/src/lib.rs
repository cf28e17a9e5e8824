//! The review page: the teacher's screen of the feedback loop (F3MRP,
//! ALGORITHMS.md section 4; thesis 2.3.2).
//!
//! In: one execution log (MCAP, converted in a temporary file that is
//! removed) or steps dataset (Parquet), optionally the policy bundle that
//! ran (its support statistics colour the path black, dark blue and light
//! blue, ALGORITHMS section 3; a bundle attached to the log is used when
//! none is given; without either, the support statistics of the policy
//! summary the log recorded, else the execution's own recorded support
//! distances, which the page says),
//! demonstrations to draw underneath, the task's operator set
//! (`lfd-feedback`'s shipped definitions), and an annotation file to open.
//! Out: a local web page served on 127.0.0.1 ([`Server`]) that draws the
//! ground path, plays it back with interactive tagging, lets the teacher
//! select segments on the path or on a speed timeline, shows which
//! sub-policy or source predicted each step (a colour key, a timeline strip,
//! and the path coloured by it as a mode beside the support colours), marks
//! where a teacher took over from the runtime (steps whose action source is
//! `teleop`: a band on the timeline and the path, a `T` where each began),
//! draws a racetrack run's track under its path (the borders, the borders
//! moved in by the robot's radius, the centreline, the start and finish;
//! [`TrackView`]), offers
//! exactly the feedback the reviewed policy's kind uses ([`kinds`]: the
//! kind from the log's `lfd.run` policy, else the bundle, else `lwr`;
//! corrections by the operator set's operators and credit for `lwr`, `fps`
//! and `dwl`, critique for `bc`), each with one line of what it will do,
//! previews what an item would add, and saves a valid annotation file. Called by `lfd review` (`lfd-cli`) and by this crate's
//! browser tests.
//!
//! Never: listens on anything but loopback, answers a request for another
//! host name, maps a request path to a file (fixed routes, compiled-in
//! assets, no CDN and no network: the page's Content-Security-Policy allows
//! only this server), writes anything but the one annotation file it was
//! given (or, on an explicit "save as", a new file beside it), overwrites a
//! file that does not parse, is about another execution, or changed on disk
//! since it was opened (unless started with `force`, for the first two),
//! writes a file that `lfd apply` would refuse (every save is checked by a
//! fresh [`lfd_feedback::FeedbackSession`] against the execution) or that
//! holds feedback the policy's kind cannot use, writes in
//! place (temporary name, then rename), or panics on input. It is not
//! linked by the on-robot binaries (`lfd-robot`'s dependency-tree test).

#![forbid(unsafe_code)]

pub mod annotate;
pub mod api;
mod error;
mod http;
pub mod kinds;
pub mod load;
pub mod synthetic;

pub use annotate::{AnnotationDoc, FileState, SaveError, write_atomically};
pub use api::{Request, Response, ReviewState, handle};
pub use error::Error;
pub use http::{ParsedRequest, Server, ServerLimits, fuzzing, parse_request_bytes};
pub use kinds::{FeedbackOffer, KindSource, PolicyView};
pub use load::{
    BUNDLE_MEDIA_TYPE, InputKind, OperatorChoice, Review, ReviewOptions, SupportSource, TrackView,
    default_annotation_path, load,
};

/// Loads the review and opens its annotation file: everything the server
/// holds. `teacher` is proposed when the file names none.
pub fn open(opts: &ReviewOptions) -> Result<ReviewState, Error> {
    let review = load(opts)?;
    let path = opts
        .annotations
        .clone()
        .unwrap_or_else(|| default_annotation_path(&review.input, review.episode_id));
    let doc = AnnotationDoc::open(&path, &review, opts.force)?;
    let teacher = opts
        .teacher
        .clone()
        .filter(|t| !t.trim().is_empty())
        .unwrap_or_else(|| "teacher".to_owned());
    Ok(ReviewState {
        review,
        doc,
        teacher,
    })
}
