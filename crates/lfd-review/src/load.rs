//! Loading what a review shows: one execution episode of a log or steps
//! dataset, its support classes, the demonstrations, and the operator set.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use lfd_dataset::{
    ConvertOptions, EpisodeRows, Manifest, StepRecord, convert, episode_rows, read_steps,
};
use lfd_feedback::{
    ExecutionStep, ExecutionTrace, OperatorSet, PredictionInfo, default_operator_set,
    shipped_operator_set,
};
use lfd_log::{EpisodeEventKind, LogReader, LogRecord};
use lfd_policy::{
    BundleCheck, PolicyBundle, PolicyKind, PolicySummary, SupportClass, SupportStats,
};
use lfd_task::{Task, TaskContext, task_by_name};

use crate::Error;
use crate::kinds::{KindSource, PolicyView};

pub use lfd_log::execution::BUNDLE_MEDIA_TYPE;

/// The largest bundle file a review reads (1 GiB: a 15,000-point 6-D
/// bundle is a few MB).
const BUNDLE_LIMIT_BYTES: u64 = 1 << 30;

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
const PARQUET_MAGIC: &[u8] = b"PAR1";

/// Which advice-operators the page offers.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum OperatorChoice {
    /// The thesis's set for the task (Table 5.3 for positioning), or the
    /// baseline operators of its action spec.
    #[default]
    TaskDefault,
    /// A shipped set by name.
    Shipped(String),
    /// An operator-set file.
    File(PathBuf),
}

/// What to review and how.
#[derive(Debug, Clone, Default)]
pub struct ReviewOptions {
    /// An execution log (MCAP) or steps dataset (Parquet).
    pub input: PathBuf,
    /// The policy bundle that ran (its support statistics decide the
    /// colours). Without it: the bundle attached to the log, if any, else
    /// thresholds from the execution's own recorded support distances.
    pub bundle: Option<PathBuf>,
    /// The annotation file to open and save. Default:
    /// `annotations/<input stem>-ep<episode>.toml`.
    pub annotations: Option<PathBuf>,
    /// Logs or datasets whose demonstrations are drawn underneath.
    pub demos: Vec<PathBuf>,
    /// Task (default: the dataset's, or the log's first execution's).
    pub task: Option<String>,
    /// Execution episode (default: the annotation file's, else the first).
    pub episode: Option<u64>,
    /// Operator set.
    pub operators: OperatorChoice,
    /// Teacher name proposed for a new file.
    pub teacher: Option<String>,
    /// Allow overwriting an annotation file that does not parse or is for
    /// another execution.
    pub force: bool,
}

/// Log or dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InputKind {
    /// An MCAP log, converted in memory (a temporary file, removed).
    Log,
    /// A Parquet steps dataset.
    Dataset,
}

/// One displayed step (same order as the trace's steps).
#[derive(Debug, Clone, PartialEq)]
pub struct StepView {
    /// The steps table's `step_index` (what annotation ranges name).
    pub step_index: u64,
    /// Seconds since the episode's start.
    pub t_s: f64,
    /// x m, y m, theta rad (odometry frame).
    pub pose: [f64; 3],
    /// Measured translational speed, m/s.
    pub v_mps: f64,
    /// Measured yaw rate, rad/s.
    pub omega_radps: f64,
    /// The executed action.
    pub a: Vec<f64>,
    /// Recorded support distance.
    pub support_distance: Option<f64>,
    /// Its display class, when thresholds apply to it.
    pub class: Option<SupportClass>,
    /// The sub-policy that predicted the step.
    pub sub_policy: Option<String>,
    /// A teacher had taken over from the runtime at this step (an
    /// execution row whose `action_source` is `teleop`): `a` is the
    /// teacher's command, and nothing was predicted.
    pub takeover: bool,
}

/// A run of consecutive takeover steps: positions `[first, last]` into the
/// displayed steps.
pub fn takeover_spans(steps: &[StepView]) -> Vec<[usize; 2]> {
    let mut spans: Vec<[usize; 2]> = Vec::new();
    for (i, s) in steps.iter().enumerate() {
        if !s.takeover {
            continue;
        }
        match spans.last_mut() {
            Some(span) if span[1] + 1 == i => span[1] = i,
            _ => spans.push([i, i]),
        }
    }
    spans
}

/// Where the colour thresholds come from.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SupportSource {
    /// A bundle's support statistics (given, or attached to the log).
    Bundle,
    /// The support statistics of the policy summary the log recorded
    /// (`lfd.run` `policy`), when no bundle is given.
    Log,
    /// The execution's own recorded support distances.
    Recorded,
    /// No support distance was recorded.
    None,
}

/// Support thresholds of one sub-policy (or of the whole policy).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Thresholds {
    /// Sub-policy name; `None` when they apply to every step.
    pub sub_policy: Option<String>,
    /// The statistics.
    pub stats: SupportStats,
}

/// How the path is coloured, and the words the page shows about it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SupportView {
    /// Source of the thresholds.
    pub source: SupportSource,
    /// One sentence a teacher reads: which thresholds, from where.
    pub description: String,
    /// The thresholds in force.
    pub thresholds: Vec<Thresholds>,
    /// Steps whose sub-policy the bundle does not know (shown grey).
    pub unmatched_steps: usize,
    /// Steps with no recorded support distance (shown grey).
    pub missing_steps: usize,
}

/// The track a racetrack run drove, and where the run's odometry frame
/// (the frame of the steps' poses) lies on it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackView {
    /// The track (world frame), from the log or the dataset's manifest.
    pub track: Arc<lfd_track::Track>,
    /// The odometry origin's pose in the track's frame, `[x_m, y_m,
    /// theta_rad]`.
    pub odometry_origin: [f64; 3],
    /// Whether the log recorded that pose (its `lfd` metadata
    /// `field_origin`, as the racetrack world writes it); else it is the
    /// track's start pose, where a racetrack run starts.
    pub origin_logged: bool,
}

impl TrackView {
    /// A track-frame point in the odometry frame.
    pub fn to_odometry(&self, p: [f64; 2]) -> [f64; 2] {
        let [ox, oy, th] = self.odometry_origin;
        let (dx, dy) = (p[0] - ox, p[1] - oy);
        let (s, c) = th.sin_cos();
        [c * dx + s * dy, -s * dx + c * dy]
    }
}

/// A demonstration drawn underneath.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoPath {
    /// `file ep N`.
    pub label: String,
    /// Positions (x m, y m).
    pub xy: Vec<[f64; 2]>,
}

/// Everything one review shows and checks against.
#[derive(Debug)]
pub struct Review {
    /// The input file.
    pub input: PathBuf,
    /// Log or dataset.
    pub input_kind: InputKind,
    /// Task name.
    pub task_name: String,
    /// SHA-256 of the log the execution was recorded in.
    pub log_sha256: String,
    /// Episode reviewed.
    pub episode_id: u64,
    /// Every execution of the input: (log SHA-256, episode).
    pub executions: Vec<(String, u64)>,
    /// The execution as feedback sees it.
    pub trace: ExecutionTrace,
    /// The same steps as displayed.
    pub steps: Vec<StepView>,
    /// Colours.
    pub support: SupportView,
    /// Demonstrations.
    pub demos: Vec<DemoPath>,
    /// The policy that ran: its kind decides the feedback offered.
    pub policy: PolicyView,
    /// The operator set offered.
    pub operators: OperatorSet,
    /// The control period of the task, s.
    pub dt_s: f64,
    /// A racetrack run's track (also in the trace's context).
    pub track: Option<TrackView>,
}

impl Review {
    /// The task (a new instance: sessions take ownership of one).
    pub fn task(&self) -> Result<Box<dyn Task>, Error> {
        task_by_name(&self.task_name).map_err(|source| Error::Task {
            path: self.input.clone(),
            source,
        })
    }
}

/// What a log says beyond its steps: episode tasks, an attached bundle and
/// where its odometry frame lies in the task's world frame.
#[derive(Debug, Default)]
struct LogExtras {
    execution_tasks: Vec<String>,
    bundle: Option<(String, Vec<u8>)>,
    /// The `lfd` metadata `field_origin`, as written (read only for a
    /// racetrack run).
    field_origin: Option<String>,
}

/// The `lfd` metadata key of the odometry origin's pose (`x,y,theta`; the
/// runtime's `lfd_runtime::FIELD_ORIGIN_KEY`).
const FIELD_ORIGIN_KEY: &str = "field_origin";

/// `x,y,theta`: three finite numbers.
fn parse_pose(text: &str) -> Option<[f64; 3]> {
    let mut out = [0.0; 3];
    let mut parts = text.split(',');
    for v in &mut out {
        *v = parts
            .next()?
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())?;
    }
    parts.next().is_none().then_some(out)
}

fn scan_log(path: &Path) -> Result<LogExtras, Error> {
    let mut extras = LogExtras::default();
    for record in LogReader::open(path)? {
        match record? {
            LogRecord::Metadata { name, mut map } if name == lfd_log::LFD_METADATA_NAME => {
                extras.field_origin = map.remove(FIELD_ORIGIN_KEY);
            }
            LogRecord::Episode { ev, .. }
                if ev.event == EpisodeEventKind::Start
                    && ev.kind == lfd_log::EpisodeKind::Execution =>
            {
                extras.execution_tasks.push(ev.task.clone());
            }
            LogRecord::Attachment {
                name,
                media_type,
                data,
            } if media_type == BUNDLE_MEDIA_TYPE && extras.bundle.is_none() => {
                extras.bundle = Some((name, data));
            }
            _ => {}
        }
    }
    Ok(extras)
}

fn kind_of(path: &Path) -> Result<InputKind, Error> {
    let mut head = [0u8; 8];
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, "open", e))?;
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(Error::io(path, "read", e)),
        }
    }
    if head[..n].starts_with(MCAP_MAGIC) {
        Ok(InputKind::Log)
    } else if head[..n].starts_with(PARQUET_MAGIC) {
        Ok(InputKind::Dataset)
    } else {
        Err(Error::not_reviewable(
            path,
            "neither an MCAP log nor a Parquet steps dataset (by its first bytes)",
        ))
    }
}

/// A directory removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Result<Self, Error> {
        let base = std::env::temp_dir();
        let pid = std::process::id();
        for n in 0..1000u32 {
            let dir = base.join(format!("lfd-review-{pid}-{n}"));
            match std::fs::create_dir(&dir) {
                Ok(()) => return Ok(Self(dir)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(Error::io(dir, "create", e)),
            }
        }
        Err(Error::io(
            base,
            "create a temporary directory in",
            std::io::Error::other("1000 names taken"),
        ))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Rows of a log (converted in a temporary file) or of a dataset.
fn read_rows(
    path: &Path,
    kind: InputKind,
    task: &str,
) -> Result<(Manifest, Vec<StepRecord>), Error> {
    match kind {
        InputKind::Dataset => Ok(read_steps(path)?),
        InputKind::Log => {
            let dir = TempDir::new()?;
            let out = dir.0.join("steps.parquet");
            convert(&ConvertOptions::new(vec![path.to_path_buf()], task, &out))?;
            Ok(read_steps(&out)?)
        }
    }
}

fn u64_of(v: i64) -> u64 {
    u64::try_from(v).unwrap_or(0)
}

fn episodes_of(
    path: &Path,
    manifest: &Manifest,
    rows: Vec<StepRecord>,
) -> Result<Vec<EpisodeRows>, Error> {
    episode_rows(manifest, rows).map_err(|reason| Error::not_reviewable(path, reason))
}

/// A racetrack episode's track, with its odometry origin: the logged one
/// (`field_origin`; one that does not parse is an error naming the input),
/// else the track's start pose.
fn track_view(
    input: &Path,
    e: &EpisodeRows,
    field_origin: Option<&str>,
) -> Result<Option<TrackView>, Error> {
    let Some(track) = e.track.as_ref() else {
        return Ok(None);
    };
    let logged = match field_origin {
        Some(text) => Some(parse_pose(text).ok_or_else(|| {
            Error::not_reviewable(
                input,
                format!(
                    "the `lfd` metadata `{FIELD_ORIGIN_KEY}` `{text}` is not x_m,y_m,theta_rad"
                ),
            )
        })?),
        None => None,
    };
    let (p, theta) = track.start_pose();
    Ok(Some(TrackView {
        track: Arc::clone(track),
        odometry_origin: logged.unwrap_or([p[0], p[1], theta]),
        origin_logged: logged.is_some(),
    }))
}

/// The trace and display steps of one episode; rows without an action are
/// left out of both (as `lfd apply` leaves them out of the trace).
fn trace_of(e: &EpisodeRows, track: Option<&TrackView>) -> (ExecutionTrace, Vec<StepView>) {
    // A racetrack run's context is its track, with where its odometry
    // frame lies on it (as the runtime's); a trajectory-following log's
    // reference path is its context (the page draws either under the
    // robot's path); else the goal.
    let goal = e.rows.iter().find_map(|r| r.goal);
    let context = match (track, &e.trajectory, goal) {
        (Some(t), _, _) => {
            let [x, y, theta] = t.odometry_origin;
            TaskContext::track(Arc::clone(&t.track)).with_odometry_origin(x, y, theta)
        }
        (None, Some(t), _) => TaskContext::trajectory(t.clone()),
        (None, None, Some(g)) => TaskContext::goal_pose(g[0], g[1], g[2]),
        (None, None, None) => TaskContext::none(),
    };
    let mut steps = Vec::with_capacity(e.rows.len());
    let mut views = Vec::with_capacity(e.rows.len());
    for r in &e.rows {
        let Some(a) = r.a.clone() else { continue };
        let prediction = match (r.predicting_point_id, r.support_distance) {
            (Some(id), Some(d)) => Some(PredictionInfo {
                predicting_point_id: u64_of(id),
                support_distance: d,
                predicting_sq_distance: r.predicting_sq_distance,
                sub_policy: r.sub_policy.clone(),
            }),
            _ => None,
        };
        views.push(StepView {
            step_index: u64_of(r.step_index),
            t_s: r.t_s,
            pose: r.pose,
            v_mps: r.v_mps,
            omega_radps: r.omega_radps,
            a: a.clone(),
            support_distance: r.support_distance,
            class: None,
            sub_policy: r.sub_policy.clone(),
            takeover: e.kind == "execution" && r.action_source.as_deref() == Some("teleop"),
        });
        steps.push(ExecutionStep::from_pose(
            u64_of(r.step_index),
            r.t_s,
            r.pose,
            r.v_mps,
            r.omega_radps,
            r.z.clone(),
            a,
            prediction,
        ));
    }
    let trace = ExecutionTrace {
        log_sha256: e.log_sha256.clone(),
        episode_id: e.episode_id,
        context,
        primitive: e.rows.first().and_then(|r| r.primitive.clone()),
        steps,
    };
    (trace, views)
}

fn fmt_threshold(v: f64) -> String {
    format!("{v:.4}")
}

/// Where per-sub-policy support statistics come from: a bundle file (its
/// name) or the log's policy summary.
enum StatsFrom<'a> {
    Bundle(&'a Path),
    Log,
}

/// Colours the steps and says how: by the support statistics of each
/// sub-policy (`(name, stats)` in policy order, from a bundle or the log's
/// summary), else by the execution's own recorded distances.
fn classify(
    steps: &mut [StepView],
    stats: Option<(StatsFrom<'_>, Vec<(String, SupportStats)>)>,
) -> SupportView {
    let missing_steps = steps
        .iter()
        .filter(|s| s.support_distance.is_none())
        .count();
    let recorded: Vec<f64> = steps.iter().filter_map(|s| s.support_distance).collect();
    match stats {
        Some((from, subs)) => {
            let thresholds: Vec<Thresholds> = subs
                .iter()
                .map(|(name, stats)| Thresholds {
                    sub_policy: (subs.len() > 1).then(|| name.clone()),
                    stats: *stats,
                })
                .collect();
            let mut unmatched_steps = 0;
            for s in steps.iter_mut() {
                let stats = if subs.len() == 1 {
                    subs.first().map(|p| &p.1)
                } else {
                    s.sub_policy
                        .as_deref()
                        .and_then(|n| subs.iter().find(|p| p.0 == n))
                        .map(|p| &p.1)
                };
                match (stats, s.support_distance) {
                    (Some(st), Some(d)) => s.class = Some(st.classify(d)),
                    (None, Some(_)) => unmatched_steps += 1,
                    _ => {}
                }
            }
            let (source, origin) = match from {
                StatsFrom::Bundle(path) => (
                    SupportSource::Bundle,
                    format!("bundle {}", file_label(path)),
                ),
                StatsFrom::Log => (
                    SupportSource::Log,
                    "the policy summary the log recorded".to_owned(),
                ),
            };
            let each: Vec<String> = thresholds
                .iter()
                .map(|t| {
                    format!(
                        "{}black < {}, light blue >= {} (lambda {}, {} points)",
                        t.sub_policy
                            .as_ref()
                            .map_or_else(String::new, |n| format!("{n}: ")),
                        fmt_threshold(t.stats.black_below),
                        fmt_threshold(t.stats.light_blue_from),
                        fmt_threshold(t.stats.lambda),
                        t.stats.points
                    )
                })
                .collect();
            let mut description = format!(
                "Support thresholds from {origin} (training-set 1-NN distances, Poisson \
                 model mu = lambda, sigma = sqrt(lambda)): {}.",
                each.join("; ")
            );
            if unmatched_steps > 0 {
                description.push_str(&format!(
                    " {unmatched_steps} steps name a sub-policy the policy lacks: grey."
                ));
            }
            SupportView {
                source,
                description,
                thresholds,
                unmatched_steps,
                missing_steps,
            }
        }
        None if recorded.is_empty() => SupportView {
            source: SupportSource::None,
            description: "No support distance recorded for this execution: the path is grey."
                .to_owned(),
            thresholds: Vec::new(),
            unmatched_steps: 0,
            missing_steps,
        },
        None => {
            let stats = SupportStats::from_distances(&recorded);
            for s in steps.iter_mut() {
                s.class = s.support_distance.map(|d| stats.classify(d));
            }
            SupportView {
                source: SupportSource::Recorded,
                description: format!(
                    "No bundle: thresholds from this execution's own recorded support distances \
                     (Poisson model, lambda = their mean = {} over {} steps): black < {}, light \
                     blue >= {}. Give --bundle for the training set's thresholds.",
                    fmt_threshold(stats.lambda),
                    stats.points,
                    fmt_threshold(stats.black_below),
                    fmt_threshold(stats.light_blue_from)
                ),
                thresholds: vec![Thresholds {
                    sub_policy: None,
                    stats,
                }],
                unmatched_steps: 0,
                missing_steps,
            }
        }
    }
}

fn file_label(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

fn operator_set(choice: &OperatorChoice, task: &dyn Task) -> Result<OperatorSet, Error> {
    Ok(match choice {
        OperatorChoice::TaskDefault => default_operator_set(task)?,
        OperatorChoice::Shipped(name) => shipped_operator_set(name, &task.action_spec())?,
        OperatorChoice::File(path) => {
            let text = lfd_fs::read_text_bounded(path, lfd_fs::TEXT_INPUT_LIMIT_BYTES)?;
            OperatorSet::parse(&path.display().to_string(), &text, &task.action_spec())?
        }
    })
}

/// The episode a new review opens on: the one asked for, else the one the
/// annotation file names (when it is in the input), else the first.
fn choose_episode(
    input: &Path,
    executions: &[(String, u64)],
    asked: Option<u64>,
    annotation: Option<&Path>,
) -> Result<usize, Error> {
    let known = || {
        executions
            .iter()
            .map(|(_, e)| e.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let from_file = annotation
        .and_then(|p| lfd_fs::read_text_bounded(p, lfd_fs::TEXT_INPUT_LIMIT_BYTES).ok())
        .and_then(|text| lfd_feedback::AnnotationFile::parse("annotation", &text).ok())
        .map(|f| f.annotation().execution.clone());
    if let Some(episode) = asked {
        let candidates: Vec<usize> = (0..executions.len())
            .filter(|&i| executions[i].1 == episode)
            .collect();
        let preferred = from_file.as_ref().and_then(|r| {
            candidates
                .iter()
                .copied()
                .find(|&i| executions[i].0.eq_ignore_ascii_case(&r.log_sha256))
        });
        return preferred
            .or_else(|| candidates.first().copied())
            .ok_or_else(|| Error::UnknownEpisode {
                path: input.to_path_buf(),
                episode,
                known: known(),
            });
    }
    let by_file = from_file.and_then(|r| {
        executions
            .iter()
            .position(|(s, e)| s.eq_ignore_ascii_case(&r.log_sha256) && *e == r.episode_id)
    });
    Ok(by_file.unwrap_or(0))
}

/// Default annotation file of a review: `annotations/<stem>-ep<N>.toml`.
pub fn default_annotation_path(input: &Path, episode_id: u64) -> PathBuf {
    let stem = input
        .file_stem()
        .map_or_else(|| "review".to_owned(), |s| s.to_string_lossy().into_owned());
    PathBuf::from("annotations").join(format!("{stem}-ep{episode_id}.toml"))
}

/// Loads a review. Reads the input (converting a log in a temporary file
/// that is removed), the bundle, the demonstrations and the operator set;
/// writes nothing.
pub fn load(opts: &ReviewOptions) -> Result<Review, Error> {
    let input = &opts.input;
    let kind = kind_of(input)?;
    let extras = match kind {
        InputKind::Log => scan_log(input)?,
        InputKind::Dataset => LogExtras::default(),
    };
    let task_name = match (&opts.task, kind) {
        (Some(t), _) => t.clone(),
        (None, InputKind::Dataset) => lfd_dataset::read_manifest(input)?.task.name,
        (None, InputKind::Log) => extras.execution_tasks.first().cloned().ok_or_else(|| {
            Error::not_reviewable(input, "the log holds no execution episode (no start event)")
        })?,
    };
    let task = task_by_name(&task_name).map_err(|source| Error::Task {
        path: input.clone(),
        source,
    })?;
    let (manifest, rows) = read_rows(input, kind, &task_name)?;
    if manifest.task.name != task_name {
        return Err(Error::not_reviewable(
            input,
            format!(
                "dataset is for task `{}`, not `{task_name}`",
                manifest.task.name
            ),
        ));
    }
    let episodes = episodes_of(input, &manifest, rows)?;
    let executions: Vec<(String, u64)> = episodes
        .iter()
        .filter(|e| e.kind == "execution")
        .map(|e| (e.log_sha256.clone(), e.episode_id))
        .collect();
    if executions.is_empty() {
        return Err(Error::not_reviewable(
            input,
            "no execution episode: a review is of a policy's run (demonstrations can be \
             drawn underneath with --demos)",
        ));
    }
    let chosen = choose_episode(
        input,
        &executions,
        opts.episode,
        opts.annotations.as_deref(),
    )?;
    let (log_sha256, episode_id) = executions[chosen].clone();
    let episode = episodes
        .iter()
        .find(|e| e.kind == "execution" && e.log_sha256 == log_sha256 && e.episode_id == episode_id)
        .ok_or_else(|| Error::not_reviewable(input, "execution vanished"))?;
    // Only a log says where its odometry frame lies; a dataset's run is
    // taken to start at the track's start.
    let track = track_view(input, episode, extras.field_origin.as_deref())?;
    let (trace, mut steps) = trace_of(episode, track.as_ref());
    if steps.is_empty() {
        return Err(Error::not_reviewable(
            input,
            format!("execution episode {episode_id} has no step with an action"),
        ));
    }

    let bundle = match (&opts.bundle, &extras.bundle) {
        (Some(path), _) => {
            let bytes = lfd_fs::read_bounded(path, BUNDLE_LIMIT_BYTES)?;
            Some((path.clone(), bytes))
        }
        (None, Some((name, bytes))) => {
            Some((input.join(format!("attachment:{name}")), bytes.clone()))
        }
        (None, None) => None,
    };
    let bundle = match bundle {
        Some((path, bytes)) => {
            let check = BundleCheck {
                task: task.as_ref(),
                robot_profile: None,
            };
            let b = PolicyBundle::from_bytes(&bytes, &check).map_err(|source| Error::Bundle {
                path: path.clone(),
                source,
            })?;
            Some((path, b))
        }
        None => None,
    };
    let policy = policy_view(input, episode, bundle.as_ref().map(|(_, b)| b), &steps)?;
    let stats = match (&bundle, &policy.summary) {
        (Some((path, b)), _) => Some((
            StatsFrom::Bundle(path.as_path()),
            b.policy
                .sub_policies()
                .iter()
                .map(|s| (s.name().to_owned(), *s.support()))
                .collect(),
        )),
        (None, Some(summary)) if policy.source == KindSource::Log => Some((
            StatsFrom::Log,
            summary
                .sub_policies
                .iter()
                .map(|s| (s.name.clone(), s.support))
                .collect(),
        )),
        _ => None,
    };
    let support = classify(&mut steps, stats);

    let mut demos: Vec<DemoPath> = episodes
        .iter()
        .filter(|e| e.kind == "demonstration")
        .map(|e| DemoPath {
            label: format!("{} ep {}", file_label(input), e.episode_id),
            xy: e.rows.iter().map(|r| [r.pose[0], r.pose[1]]).collect(),
        })
        .collect();
    for path in &opts.demos {
        let k = kind_of(path)?;
        let (m, rows) = read_rows(path, k, &task_name)?;
        for e in episodes_of(path, &m, rows)? {
            if e.kind == "demonstration" {
                demos.push(DemoPath {
                    label: format!("{} ep {}", file_label(path), e.episode_id),
                    xy: e.rows.iter().map(|r| [r.pose[0], r.pose[1]]).collect(),
                });
            }
        }
    }

    let operators = operator_set(&opts.operators, task.as_ref())?;
    let dt_s = task.action_spec().control_period_s;
    Ok(Review {
        input: input.clone(),
        input_kind: kind,
        task_name,
        log_sha256,
        episode_id,
        executions,
        trace,
        steps,
        support,
        demos,
        policy,
        operators,
        dt_s,
        track,
    })
}

/// The policy of the reviewed execution: the log's recorded summary, else
/// the bundle's, else `lwr` (see [`crate::kinds`]). A recorded kind this
/// build does not know is an error naming the input.
fn policy_view(
    input: &Path,
    episode: &EpisodeRows,
    bundle: Option<&PolicyBundle>,
    steps: &[StepView],
) -> Result<PolicyView, Error> {
    let mut names: Vec<String> = Vec::new();
    for s in steps {
        if let Some(n) = &s.sub_policy
            && !names.contains(n)
        {
            names.push(n.clone());
        }
    }
    if let Some(recorded) = &episode.policy {
        let kind_text = recorded
            .get("kind")
            .and_then(serde_json::Value::as_str)
            .unwrap_or("");
        let kind = PolicyKind::parse(kind_text).ok_or_else(|| {
            Error::not_reviewable(
                input,
                format!(
                    "the log records policy kind `{kind_text}`, which this build does not know \
                     (known: {})",
                    PolicyKind::known()
                ),
            )
        })?;
        // A summary written by another version may not parse in full: the
        // kind is what decides the feedback, the rest only the colours.
        let summary = serde_json::from_value::<PolicySummary>(recorded.clone()).ok();
        return Ok(PolicyView::new(kind, KindSource::Log, summary, &names));
    }
    Ok(match bundle {
        Some(b) => PolicyView::new(
            b.policy.kind(),
            KindSource::Bundle,
            Some(b.policy.summary()),
            &names,
        ),
        None => PolicyView::new(PolicyKind::Lwr, KindSource::Default, None, &names),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_track_point_lands_in_the_odometry_frame_and_a_pose_parses() {
        let track = lfd_track::shipped::simplified_racetrack().expect("shipped");
        // The odometry frame starts at (1, 2) heading +y: a point 1 m
        // further along +y is 1 m ahead, one 1 m along +x is 1 m right.
        let view = TrackView {
            track: Arc::new(track),
            odometry_origin: [1.0, 2.0, std::f64::consts::FRAC_PI_2],
            origin_logged: true,
        };
        for (world, odo) in [
            ([1.0, 3.0], [1.0, 0.0]),
            ([2.0, 2.0], [0.0, -1.0]),
            ([1.0, 2.0], [0.0, 0.0]),
        ] {
            let q = view.to_odometry(world);
            assert!(
                (q[0] - odo[0]).abs() < 1e-12 && (q[1] - odo[1]).abs() < 1e-12,
                "{world:?} -> {q:?}, not {odo:?}"
            );
        }
        assert_eq!(parse_pose("1,-2.5, 3"), Some([1.0, -2.5, 3.0]));
        for bad in ["1,2", "1,2,3,4", "1,x,3", "1,2,inf", ""] {
            assert_eq!(parse_pose(bad), None, "{bad}");
        }
    }
}
