//! The simulator as the offline stages use it: the positioning world of
//! `lfd-world`, its programmed teachers, and policies run in it. In the
//! trajectory-following world every episode runs along the study's
//! sinusoid ([`lfd_task::Trajectory::study_sinusoid`]): a demonstration is
//! the go-to-subgoal teacher's through the five subgoals, an execution
//! ends at the path's end, and the goal passed in is not used (the goal
//! logged is the path's end). In the ball-interception world an episode
//! starts from a [`Start::Ball`]: the robot's pose and the rolling ball
//! (thesis 3.2), demonstrated by the study's hand-written teacher.

use lfd_log::Goal;
use lfd_policy::{Policy, SupportClass};
use lfd_rmp::RobotProfile;
use lfd_runtime::BundleFile;
use lfd_world::ball::{BallStart, BallTeacher};
use lfd_world::{
    DemonstrationTeacher, DemonstrationTeacherConfig, EpisodeResult, EpisodeSpec, NoiseConfig,
    PositioningWorld, SubgoalTeacher, WorldConfig, study_subgoals,
};
use serde::{Deserialize, Serialize};

use crate::Error;

/// The world a study runs in, as a pipeline file states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSettings {
    /// Built-in robot profile (`rmp200`, `rmp100`, `ball-sim`, `track-sim`,
    /// `camera-sim`).
    #[serde(default = "default_profile")]
    pub profile: String,
    /// Plant noise level (`lfd_world::NoiseConfig::level`: 0 off, 1 the
    /// default; for the racetracks a factor on the thesis's noise: 5 % slip
    /// and range noise, 1 % slip and camera noise).
    #[serde(default = "default_noise")]
    pub noise_level: f64,
    /// Task (`positioning`).
    #[serde(default = "default_task")]
    pub task: String,
    /// The track file a racetrack world drives on (`tracks/*.toml`); a
    /// pipeline file's is relative to it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track: Option<String>,
}

fn default_profile() -> String {
    "rmp200".into()
}
fn default_noise() -> f64 {
    1.0
}
fn default_task() -> String {
    lfd_task::Positioning::NAME.into()
}

impl Default for WorldSettings {
    fn default() -> Self {
        Self {
            profile: default_profile(),
            noise_level: default_noise(),
            task: default_task(),
            track: None,
        }
    }
}

impl WorldSettings {
    /// The settings of `task`'s world: the ball world's `ball-sim` robot
    /// without noise for ball interception, the racetrack's `track-sim`
    /// robot with its noise (level 1: 5 %) and no track yet for the
    /// racetrack, else the RMP 200 with level-1 noise.
    pub fn for_task(task: &str) -> Self {
        if task == lfd_task::BallInterception::NAME {
            let w = WorldConfig::ball_interception();
            Self {
                profile: w.profile.name,
                noise_level: 0.0,
                task: task.to_owned(),
                track: None,
            }
        } else if task == lfd_task::RacetrackRanges::NAME {
            Self {
                profile: lfd_world::racetrack::TRACK_PROFILE_NAME.to_owned(),
                task: task.to_owned(),
                ..Self::default()
            }
        } else if task == lfd_task::RacetrackCamera::NAME {
            Self {
                profile: lfd_world::racetrack::CAMERA_PROFILE_NAME.to_owned(),
                task: task.to_owned(),
                ..Self::default()
            }
        } else {
            Self {
                task: task.to_owned(),
                ..Self::default()
            }
        }
    }

    /// The world (a racetrack world with its track file read and checked).
    pub fn world(&self) -> Result<PositioningWorld, Error> {
        let profile = RobotProfile::builtin(&self.profile)
            .map_err(|e| Error::Sim(format!("robot profile `{}`: {e}", self.profile)))?;
        if !(self.noise_level.is_finite() && self.noise_level >= 0.0) {
            return Err(Error::Sim(format!(
                "noise_level {} must be finite and >= 0",
                self.noise_level
            )));
        }
        let sim = |e: lfd_world::Error| Error::Sim(e.to_string());
        if lfd_world::racetrack::is_track_task(&self.task) {
            let Some(file) = &self.track else {
                return Err(Error::Sim(
                    "the racetrack world drives on a track file: pass `--track FILE` (lfd \
                     eval) or set `track` in the pipeline's [world]"
                        .into(),
                ));
            };
            let track = read_track(std::path::Path::new(file))?;
            let camera = self.task == lfd_task::RacetrackCamera::NAME;
            let mut config = if camera {
                WorldConfig::racetrack_camera()
            } else {
                WorldConfig::racetrack_ranges()
            }
            .map_err(sim)?;
            config.profile = profile;
            // Level 1 is the thesis's noise: slip and the sensor scale with it.
            config.noise.wheel_slip_frac *= self.noise_level;
            return Ok(PositioningWorld::new(config)
                .map_err(sim)?
                .with_track(std::sync::Arc::new(track))
                .with_range_noise(lfd_world::racetrack::TRACK_NOISE_FRAC * self.noise_level)
                .with_camera_noise(lfd_world::racetrack::CAMERA_NOISE_FRAC * self.noise_level));
        }
        if self.track.is_some() {
            return Err(Error::Sim(format!(
                "`track` is for the racetrack world; the `{}` world has none",
                self.task
            )));
        }
        let mut config = if self.task == lfd_task::BallInterception::NAME {
            WorldConfig::ball_interception()
        } else {
            WorldConfig::positioning()
        };
        config.profile = profile;
        config.noise = NoiseConfig::level(self.noise_level);
        config.task = self.task.clone();
        PositioningWorld::new(config).map_err(sim)
    }
}

/// Reads and checks a track file: it parses, and the thesis's robot (0.3 m
/// radius) fits on it.
pub fn read_track(path: &std::path::Path) -> Result<lfd_track::Track, Error> {
    let text = crate::files::read_text(path)?;
    let name = path.display().to_string();
    let track =
        lfd_track::Track::parse(&name, &text).map_err(|e| Error::bad(path, e.to_string()))?;
    track
        .check_robot(&name, lfd_track::THESIS_ROBOT_RADIUS_M)
        .map_err(|e| Error::bad(path, e.to_string()))?;
    Ok(track)
}

/// Where an episode starts: a goal to drive to from the odometry origin,
/// or a ball-interception start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// Positioning and trajectory following (the goal; a trajectory
    /// world's episodes run along its path and ignore it).
    Goal(Goal),
    /// Ball interception: the robot's pose and the ball.
    Ball(BallStart),
}

impl Start {
    /// The goal a log records: the ball's start in the robot's start frame
    /// for a ball start.
    pub fn goal(&self) -> Goal {
        match self {
            Self::Goal(g) => *g,
            Self::Ball(b) => EpisodeSpec::ball_execution(0, *b, 0).goal,
        }
    }

    /// The start in a cache step's parameters: `"goal"` for a goal (as
    /// before starts existed, so cached goal studies stay up to date),
    /// `"ball_start"` with the start's text for a ball.
    pub fn cache_param(&self) -> (&'static str, serde_json::Value) {
        match self {
            Self::Goal(g) => (
                "goal",
                serde_json::to_value(g).unwrap_or(serde_json::Value::Null),
            ),
            Self::Ball(b) => ("ball_start", serde_json::Value::String(b.to_text())),
        }
    }

    /// An execution from this start in `world` (module documentation).
    pub fn execution_spec(
        &self,
        world: &PositioningWorld,
        episode_id: u32,
        seed: u64,
    ) -> EpisodeSpec {
        if let (Self::Goal(_), Some(t)) = (self, world.track()) {
            // A racetrack world's runs all drive its track.
            return EpisodeSpec::track_execution(episode_id, std::sync::Arc::clone(t), seed);
        }
        match self {
            Self::Ball(b) => EpisodeSpec::ball_execution(episode_id, *b, seed),
            Self::Goal(_) if world.follows_trajectories() => EpisodeSpec::trajectory_execution(
                episode_id,
                lfd_task::Trajectory::study_sinusoid(),
                seed,
            ),
            Self::Goal(g) => EpisodeSpec::execution(episode_id, *g, seed),
        }
    }
}

/// Start `index` of the ball-interception starts of `stream` (`ball-test`,
/// `ball-practice`, `ball-demonstration`) under `seed`: each stream is its
/// own, so no practice or demonstration start is a test start.
pub fn ball_start(seed: u64, stream: &str, index: u64) -> Result<BallStart, Error> {
    BallStart::draw(lfd_world::derive_seed(seed, stream, 0), index)
        .map_err(|e| Error::Sim(e.to_string()))
}

/// One demonstration by the programmed teacher, logged (to `goal`, in the
/// trajectory world along the sinusoid, in the ball world from the ball
/// start by the study's teacher: module documentation), labelled with the
/// motion `primitive` it demonstrates, if any.
pub fn demonstrate(
    world: &PositioningWorld,
    teacher: &DemonstrationTeacherConfig,
    episode_id: u32,
    start: Start,
    seed: u64,
    primitive: Option<&str>,
) -> Result<EpisodeResult, Error> {
    let label = |mut spec: EpisodeSpec| {
        spec.primitive = primitive.map(str::to_owned);
        spec
    };
    let sim = |e: lfd_world::Error| Error::Sim(e.to_string());
    let goal = match start {
        Start::Ball(b) => {
            if !world.intercepts_balls() {
                return Err(Error::Sim(
                    "a ball start in a world without a ball".to_owned(),
                ));
            }
            let spec = label(EpisodeSpec::ball_demonstration(
                episode_id,
                b,
                seed,
                &teacher.name,
            ));
            return world
                .run_demonstration(&spec, &mut BallTeacher::default())
                .map_err(sim);
        }
        Start::Goal(g) => g,
    };
    if world.intercepts_balls() {
        return Err(Error::Sim(
            "the ball world's demonstrations start from ball starts, not goals".to_owned(),
        ));
    }
    if let Some(track) = world.track() {
        // A racetrack world's demonstrations drive its track.
        let mut driver = lfd_world::teachers::track::TrackTeacher::new(
            teacher.clone(),
            &world.config().profile,
            std::sync::Arc::clone(track),
            seed,
        )
        .map_err(sim)?;
        let spec = label(EpisodeSpec::track_demonstration(
            episode_id,
            std::sync::Arc::clone(track),
            seed,
            &teacher.name,
        ));
        return world.run_demonstration(&spec, &mut driver).map_err(sim);
    }
    if world.follows_trajectories() {
        let mut driver = SubgoalTeacher::new(
            teacher.clone(),
            &world.config().profile,
            &study_subgoals(),
            seed,
        )
        .map_err(sim)?;
        let spec = label(EpisodeSpec::trajectory_demonstration(
            episode_id,
            lfd_task::Trajectory::study_sinusoid(),
            seed,
            &teacher.name,
        ));
        return world.run_demonstration(&spec, &mut driver).map_err(sim);
    }
    let mut driver =
        DemonstrationTeacher::new(teacher.clone(), &world.config().profile, seed).map_err(sim)?;
    let spec = label(EpisodeSpec::demonstration(
        episode_id,
        goal,
        seed,
        &teacher.name,
    ));
    world.run_demonstration(&spec, &mut driver).map_err(sim)
}

/// One execution of `policy` from `start` ([`Start::execution_spec`]),
/// logged with the bundle attached when `bundle` is given, without a log
/// otherwise; labelled with the motion `primitive` it runs, if any (`lfd-run
/// --primitive`: FPS phase 1's executions of one primitive's policy).
pub fn execute(
    world: &PositioningWorld,
    policy: &Policy,
    bundle: Option<(&str, &[u8])>,
    episode_id: u32,
    start: Start,
    seed: u64,
    primitive: Option<&str>,
) -> Result<EpisodeResult, Error> {
    if world.intercepts_balls() != matches!(start, Start::Ball(_)) {
        return Err(Error::Sim(
            "the ball world's executions, and only they, start from ball starts".to_owned(),
        ));
    }
    let mut spec = start.execution_spec(world, episode_id, seed);
    spec.primitive = primitive.map(str::to_owned);
    execute_spec(world, policy, bundle, spec)
}

/// One execution of `policy` as `spec` says (a goal or a trajectory),
/// logged as [`execute`] logs.
pub fn execute_spec(
    world: &PositioningWorld,
    policy: &Policy,
    bundle: Option<(&str, &[u8])>,
    mut spec: EpisodeSpec,
) -> Result<EpisodeResult, Error> {
    let file = match bundle {
        Some((name, bytes)) => BundleFile {
            bytes: bytes.to_vec(),
            name: name.to_owned(),
            sha256: lfd_policy::PolicyBundle::inspect(bytes)
                .map_or_else(|_| lfd_feedback::sha256_hex(bytes), |b| b.sha256),
        },
        // No log is kept: the runtime's log goes to a sink that keeps
        // nothing, so the attachment it names is empty.
        None => {
            spec = spec.without_log();
            BundleFile {
                bytes: Vec::new(),
                name: "unlogged.lfdb".to_owned(),
                sha256: String::new(),
            }
        }
    };
    world
        .run_execution(&spec, policy, &file)
        .map_err(|e| Error::Sim(e.to_string()))
}

/// A support class as a small integer for compact paths (0 black, 1 dark
/// blue, 2 light blue, 3 no prediction).
pub fn class_code(class: Option<SupportClass>) -> u8 {
    match class {
        Some(SupportClass::Black) => 0,
        Some(SupportClass::DarkBlue) => 1,
        Some(SupportClass::LightBlue) => 2,
        None => 3,
    }
}

/// The drawn path of an episode: `[x, y, class code]` per step (odometry
/// pose, as its log holds it), every `stride`-th step and the last.
pub fn path_of(result: &EpisodeResult, stride: usize) -> Vec<[f64; 3]> {
    drawn_steps(result, stride)
        .map(|s| {
            let class = s.prediction.as_ref().map(|p| p.support_class);
            // A racetrack run is drawn on its track.
            let p = match &result.track {
                Some(t) => lfd_world::racetrack::odometry_on_track(t, s.odom_pose),
                None => s.odom_pose,
            };
            [p.x_m, p.y_m, f64::from(class_code(class))]
        })
        .collect()
}

/// For each point [`path_of`] draws, the index of the sub-policy that
/// predicted it (255 where none did); empty when no step names a
/// sub-policy beyond the first (a policy of one sub-policy).
pub fn path_sub_policies(result: &EpisodeResult, stride: usize) -> Vec<u8> {
    let index = |s: &lfd_world::WorldStep| {
        s.prediction
            .as_ref()
            .and_then(|p| p.sub_policy_index)
            .map_or(u8::MAX, |k| u8::try_from(k).unwrap_or(u8::MAX - 1))
    };
    if !result
        .steps
        .iter()
        .any(|s| !matches!(index(s), 0 | u8::MAX))
    {
        return Vec::new();
    }
    drawn_steps(result, stride).map(index).collect()
}

/// The steps a drawn path keeps: every `stride`-th and the last.
fn drawn_steps(
    result: &EpisodeResult,
    stride: usize,
) -> impl Iterator<Item = &lfd_world::WorldStep> {
    let n = result.steps.len();
    let stride = stride.max(1);
    result
        .steps
        .iter()
        .enumerate()
        .filter(move |(i, _)| i % stride == 0 || *i + 1 == n)
        .map(|(_, s)| s)
}
