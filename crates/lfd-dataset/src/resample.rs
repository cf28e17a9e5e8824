//! Resampling of one log's status, commands and episode events onto the
//! episode's step grid. Pure and streaming: events go in in log order, steps
//! come out through a [`StepSink`] as soon as they are final, and the memory
//! held is a few steps, whatever the log's length.

use std::collections::VecDeque;

use crate::Error;

/// Nominal period of RMP status cycles (100 Hz).
pub const STATUS_PERIOD_NS: u64 = 10_000_000;

/// Default output rate: the control rate of every task (30 Hz).
pub const DEFAULT_RATE_HZ: f64 = 30.0;

/// Default gap rule: more than this many status cycles missing in a row
/// (by time) is a gap.
pub const DEFAULT_MAX_GAP_CYCLES: u32 = 10;

/// The rule, as documented in `schemas/dataset-steps.*` and the manifest.
pub const RESAMPLING_RULE: &str = "Each episode gets a step grid t_k = start + round(k * 1e9 / \
rate_hz) ns (k = 0, 1, ...), from its /episode start event up to and including its stop \
event (or the end of the readable log). No interpolation: every value is sample-and-hold. \
The state (pose, velocities) of step k is that of the latest status cycle closed at or \
before t_k, assembled from the raw /can/rx frames of the log's first status interface \
(a cycle refreshes the state only if it carried both 0x402 and 0x404; odometry integrates \
every 0x404 from the log's first one). The action is the latest command at or before t_k: \
/teleop/command for demonstrations, the `a` of /policy/step for executions; it is null if \
there is none or it is older than action_timeout_ns (the robot profile's command timeout, \
after which the robot itself stops obeying it). Executions' prediction info comes from the \
same /policy/step record. Gap rule: two consecutive status cycles further apart than \
(max_gap_cycles + 1.5) status periods (10 ms each), that is more than max_gap_cycles cycles \
missing by time, make a gap: the steps between them are not written, the next written \
step's `segment` is one higher, and the report lists the gap. A step whose state is \
already that old is dropped at once, so a gap is never bridged. Steps before the \
episode's first status cycle are not written either (reported).";

/// Conversion options that shape the steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResampleConfig {
    /// Steps per second.
    pub rate_hz: f64,
    /// More than this many status cycles missing in a row is a gap.
    pub max_gap_cycles: u32,
    /// A command older than this at a step gives a null action (ns).
    pub action_timeout_ns: u64,
}

impl ResampleConfig {
    /// Checks the options.
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 100.0) {
            return Err(Error::Option {
                option: "--rate-hz",
                value: self.rate_hz.to_string(),
                reason: "must be above 0 and at most 100 (the status rate)",
            });
        }
        if self.max_gap_cycles > 100_000 {
            return Err(Error::Option {
                option: "--max-gap-cycles",
                value: self.max_gap_cycles.to_string(),
                reason: "must be at most 100000 (1000 s)",
            });
        }
        Ok(())
    }

    /// Two status cycles at least this far apart (ns) make a gap.
    pub fn gap_threshold_ns(&self) -> u64 {
        (2 * u64::from(self.max_gap_cycles) + 3) * STATUS_PERIOD_NS / 2
    }

    /// Offset of grid step `k` from the episode start (ns).
    pub fn step_offset_ns(&self, k: u64) -> u64 {
        (k as f64 * 1e9 / self.rate_hz).round() as u64
    }
}

/// The robot state of one status cycle, SI units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StatusSample {
    /// When the cycle closed (ns).
    pub time_ns: u64,
    /// Odometry x (m).
    pub x_m: f64,
    /// Odometry y (m).
    pub y_m: f64,
    /// Odometry heading (rad, continuous).
    pub theta_rad: f64,
    /// Measured translational speed (m/s).
    pub v_mps: f64,
    /// Measured yaw rate (rad/s).
    pub omega_radps: f64,
    /// The ball sensor's reading heard before the cycle closed, robot
    /// frame `[x, y]` m (`lfd_rmp::sensor`), when the log has one.
    pub ball_robot_m: Option<[f64; 2]>,
    /// The range-finders' reading heard before the cycle closed
    /// (`lfd_rmp::sensor`), when the log has one.
    pub ranges: Option<lfd_rmp::sensor::RangeReading>,
    /// The camera's border cubic heard before the cycle closed
    /// (`lfd_rmp::sensor`), when the log has one.
    pub border_cubic: Option<[f64; 4]>,
}

/// What the runtime recorded for one of its steps (`/policy/step`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PolicyStep {
    /// Log time (ns).
    pub time_ns: u64,
    /// The command it sent (v m/s, omega rad/s), if recorded.
    pub a: Option<[f64; 2]>,
    /// Its support distance.
    pub support_distance: Option<f64>,
    /// The predicting point's id.
    pub predicting_point_id: Option<i64>,
    /// Squared scaled distance to the predicting point.
    pub predicting_sq_distance: Option<f64>,
    /// Critique scale of the predicting point.
    pub critique_scale: Option<f64>,
    /// The sub-policy it chose.
    pub sub_policy: Option<String>,
    /// Probability with which that sub-policy was selected.
    pub selection_probability: Option<f64>,
    /// The uniform draw in [0, 1) that selected it (DWL policies only).
    pub selection_draw: Option<f64>,
    /// The support class of `support_distance` under the predicting
    /// sub-policy's support statistics (`black`, `dark_blue`, `light_blue`).
    pub support_class: Option<String>,
    /// Set while a teacher has taken over (`mode` = `takeover`): the time of
    /// the takeover's first step. Such steps' action is the teacher's.
    pub takeover_since_ns: Option<u64>,
}

/// Demonstration or execution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeKind {
    /// A teacher drove: actions from /teleop/command.
    Demonstration,
    /// A policy drove: actions and prediction info from /policy/step.
    Execution,
}

impl EpisodeKind {
    /// The column value.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Demonstration => "demonstration",
            Self::Execution => "execution",
        }
    }
}

/// What the start event says about an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeInfo {
    /// Episode number within the log.
    pub episode_id: u32,
    /// Who drove.
    pub kind: EpisodeKind,
    /// Task name as recorded.
    pub task: String,
    /// Goal pose (x m, y m, theta rad) in the odometry frame.
    pub goal: Option<[f64; 3]>,
    /// Teacher id.
    pub teacher: Option<String>,
    /// Primitive label.
    pub primitive: Option<String>,
    /// Start event time (ns).
    pub start_ns: u64,
}

/// Where the action of a step came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionSource {
    /// `/teleop/command`.
    Teleop,
    /// `/policy/step`.
    Policy,
}

impl ActionSource {
    /// The column value.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Teleop => "teleop",
            Self::Policy => "policy",
        }
    }
}

/// One resampled step, before the observation is computed.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Segment (increases after each gap).
    pub segment: i32,
    /// Grid index.
    pub step_index: u64,
    /// Grid time (ns).
    pub time_ns: u64,
    /// State in force.
    pub status: StatusSample,
    /// Action in force, with its source and time.
    pub action: Option<([f64; 2], ActionSource, u64)>,
    /// Prediction info (executions).
    pub policy: Option<PolicyStep>,
}

/// Receives final steps. The converter's implementation computes the
/// observation and appends a row to the Parquet writer.
pub trait StepSink {
    /// One step of `episode`, final.
    fn step(&mut self, episode: &EpisodeInfo, step: &Step) -> Result<(), Error>;
}

impl StepSink for Vec<(u32, Step)> {
    fn step(&mut self, episode: &EpisodeInfo, step: &Step) -> Result<(), Error> {
        self.push((episode.episode_id, step.clone()));
        Ok(())
    }
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeEnd {
    /// Its stop event.
    Stop,
    /// The next episode's start event came first.
    NextStart,
    /// The log ended without a stop event.
    EndOfLog,
    /// The log was truncated or corrupt and reading stopped there.
    Truncated,
}

/// A gap in the status stream, as reported.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Gap {
    /// Time of the last status cycle before the gap (ns); `None` if the
    /// episode had none yet.
    pub after_status_ns: Option<u64>,
    /// Time of the first status cycle after it (ns); `None` if the episode
    /// ended inside the gap.
    pub before_status_ns: Option<u64>,
    /// Status cycles missing by time (round(duration / 10 ms) - 1), where
    /// both ends are known.
    pub missing_cycles: Option<u64>,
    /// Grid steps not written because of the gap.
    pub steps_dropped: u64,
}

/// Per-episode counts: partial success is data.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeCounts {
    /// Episode number within its log.
    pub episode_id: u32,
    /// Kind.
    pub kind: EpisodeKind,
    /// Task as recorded.
    pub task: String,
    /// Start event time (ns).
    pub start_ns: u64,
    /// Last grid time considered (stop event or end of readable log, ns).
    pub end_ns: u64,
    /// How it ended.
    pub ended_by: EpisodeEnd,
    /// Steps written.
    pub steps_written: u64,
    /// Segments written (1 + gaps between written steps).
    pub segments: u32,
    /// Steps written with a null action.
    pub steps_without_action: u64,
    /// Grid steps before the episode's first status cycle (not written).
    pub steps_before_status: u64,
    /// Status cycles that refreshed the state during the episode.
    pub status_cycles: u64,
    /// Gaps, in order.
    pub gaps: Vec<Gap>,
}

#[derive(Debug)]
struct OpenEpisode {
    info: EpisodeInfo,
    next_k: u64,
    counts: EpisodeCounts,
    /// A gap detected early (the state already too old at a grid step),
    /// closed by the next status cycle or the episode's end.
    open_gap: Option<Gap>,
    written_any: bool,
    gap_since_last_written: bool,
    segment: i32,
}

/// The resampler of one log.
#[derive(Debug)]
pub struct Resampler {
    cfg: ResampleConfig,
    status: Option<StatusSample>,
    teleop: Option<([f64; 2], u64)>,
    policy: Option<PolicyStep>,
    episode: Option<OpenEpisode>,
    /// Steps whose state is known but whose status interval may still turn
    /// out to be a gap. At most (gap threshold / step period) + 1 entries.
    pending: VecDeque<Step>,
    finished: Vec<EpisodeCounts>,
}

impl Resampler {
    /// A resampler with no state yet. The caller validated `cfg`.
    pub fn new(cfg: ResampleConfig) -> Self {
        Self {
            cfg,
            status: None,
            teleop: None,
            policy: None,
            episode: None,
            pending: VecDeque::new(),
            finished: Vec::new(),
        }
    }

    /// Whether an episode is open.
    pub fn in_episode(&self) -> bool {
        self.episode.is_some()
    }

    /// The open episode's info.
    pub fn open_episode(&self) -> Option<&EpisodeInfo> {
        self.episode.as_ref().map(|e| &e.info)
    }

    /// A status cycle closed at `s.time_ns`.
    pub fn status(&mut self, s: StatusSample, sink: &mut dyn StepSink) -> Result<(), Error> {
        self.resolve_before(s.time_ns);
        let threshold = self.cfg.gap_threshold_ns();
        let prev = self.status.map(|p| p.time_ns);
        let is_gap = prev.is_some_and(|p| s.time_ns.saturating_sub(p) >= threshold);
        if let Some(ep) = self.episode.as_mut() {
            ep.counts.status_cycles += 1;
            if is_gap || ep.open_gap.is_some() {
                let mut gap = ep.open_gap.take().unwrap_or(Gap {
                    after_status_ns: prev,
                    before_status_ns: None,
                    missing_cycles: None,
                    steps_dropped: 0,
                });
                gap.steps_dropped += self.pending.len() as u64;
                self.pending.clear();
                gap.before_status_ns = Some(s.time_ns);
                gap.missing_cycles = prev.map(|p| missing_cycles(s.time_ns.saturating_sub(p)));
                ep.gap_since_last_written = true;
                ep.counts.gaps.push(gap);
            } else {
                flush_pending(ep, &mut self.pending, sink)?;
            }
        }
        self.status = Some(s);
        Ok(())
    }

    /// A teacher command at `time_ns`.
    pub fn teleop(&mut self, time_ns: u64, a: [f64; 2]) {
        self.resolve_before(time_ns);
        self.teleop = Some((a, time_ns));
    }

    /// A runtime step record.
    pub fn policy(&mut self, p: PolicyStep) {
        self.resolve_before(p.time_ns);
        self.policy = Some(p);
    }

    /// An episode starts. An episode still open ends here
    /// ([`EpisodeEnd::NextStart`]).
    pub fn start(&mut self, info: EpisodeInfo, sink: &mut dyn StepSink) -> Result<(), Error> {
        if self.episode.is_some() {
            self.end(info.start_ns, EpisodeEnd::NextStart, sink)?;
        }
        self.resolve_before(info.start_ns);
        self.episode = Some(OpenEpisode {
            counts: EpisodeCounts {
                episode_id: info.episode_id,
                kind: info.kind,
                task: info.task.clone(),
                start_ns: info.start_ns,
                end_ns: info.start_ns,
                ended_by: EpisodeEnd::Stop,
                steps_written: 0,
                segments: 0,
                steps_without_action: 0,
                steps_before_status: 0,
                status_cycles: 0,
                gaps: Vec::new(),
            },
            info,
            next_k: 0,
            open_gap: None,
            written_any: false,
            gap_since_last_written: false,
            segment: 0,
        });
        Ok(())
    }

    /// The open episode (if any) ends at `time_ns`: grid steps up to and
    /// including `time_ns` are resolved and the pending ones written.
    pub fn end(
        &mut self,
        time_ns: u64,
        why: EpisodeEnd,
        sink: &mut dyn StepSink,
    ) -> Result<(), Error> {
        if self.episode.is_none() {
            return Ok(());
        }
        self.resolve(time_ns, true);
        let Some(mut ep) = self.episode.take() else {
            return Ok(());
        };
        flush_pending(&mut ep, &mut self.pending, sink)?;
        if let Some(gap) = ep.open_gap.take() {
            ep.counts.gaps.push(gap);
        }
        ep.counts.end_ns = time_ns.max(ep.info.start_ns);
        ep.counts.ended_by = why;
        self.finished.push(ep.counts);
        Ok(())
    }

    /// The episodes ended so far, in order.
    pub fn take_finished(&mut self) -> Vec<EpisodeCounts> {
        std::mem::take(&mut self.finished)
    }

    /// Resolves grid steps with time `< t`: everything they depend on is
    /// known once an event at `t` arrives (events come in log order).
    fn resolve_before(&mut self, t: u64) {
        self.resolve(t, false);
    }

    fn resolve(&mut self, t: u64, inclusive: bool) {
        let Some(ep) = self.episode.as_mut() else {
            return;
        };
        let threshold = self.cfg.gap_threshold_ns();
        loop {
            let step_t = ep
                .info
                .start_ns
                .saturating_add(self.cfg.step_offset_ns(ep.next_k));
            if step_t > t || (step_t == t && !inclusive) {
                return;
            }
            let k = ep.next_k;
            ep.next_k += 1;
            let Some(status) = self.status else {
                ep.counts.steps_before_status += 1;
                continue;
            };
            if step_t.saturating_sub(status.time_ns) >= threshold {
                // The next cycle, whenever it comes, is a gap away: drop now.
                let gap = ep.open_gap.get_or_insert(Gap {
                    after_status_ns: Some(status.time_ns),
                    before_status_ns: None,
                    missing_cycles: None,
                    steps_dropped: 0,
                });
                gap.steps_dropped += 1 + self.pending.len() as u64;
                self.pending.clear();
                continue;
            }
            let action = match ep.info.kind {
                EpisodeKind::Demonstration => {
                    self.teleop.map(|(a, at)| (a, ActionSource::Teleop, at))
                }
                EpisodeKind::Execution => {
                    self.policy
                        .as_ref()
                        .and_then(|p| match p.takeover_since_ns {
                            // A takeover: the teacher's latest command since it
                            // began, else the runtime's zero that began it.
                            Some(since) => self
                                .teleop
                                .filter(|(_, at)| *at >= since)
                                .map(|(a, at)| (a, ActionSource::Teleop, at))
                                .or_else(|| p.a.map(|a| (a, ActionSource::Teleop, p.time_ns))),
                            None => p.a.map(|a| (a, ActionSource::Policy, p.time_ns)),
                        })
                }
            }
            .filter(|(_, _, at)| step_t.saturating_sub(*at) <= self.cfg.action_timeout_ns);
            let policy = match ep.info.kind {
                EpisodeKind::Demonstration => None,
                EpisodeKind::Execution => self.policy.clone(),
            };
            self.pending.push_back(Step {
                segment: 0,
                step_index: k,
                time_ns: step_t,
                status,
                action,
                policy,
            });
        }
    }
}

fn flush_pending(
    ep: &mut OpenEpisode,
    pending: &mut VecDeque<Step>,
    sink: &mut dyn StepSink,
) -> Result<(), Error> {
    while let Some(mut step) = pending.pop_front() {
        if ep.written_any && ep.gap_since_last_written {
            ep.segment += 1;
        }
        ep.gap_since_last_written = false;
        ep.written_any = true;
        step.segment = ep.segment;
        ep.counts.segments = u32::try_from(ep.segment)
            .unwrap_or(u32::MAX)
            .saturating_add(1);
        ep.counts.steps_written += 1;
        if step.action.is_none() {
            ep.counts.steps_without_action += 1;
        }
        sink.step(&ep.info, &step)?;
    }
    Ok(())
}

/// Status cycles missing between two cycles `delta_ns` apart, by time.
pub fn missing_cycles(delta_ns: u64) -> u64 {
    ((delta_ns + STATUS_PERIOD_NS / 2) / STATUS_PERIOD_NS).saturating_sub(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn cfg() -> ResampleConfig {
        ResampleConfig {
            rate_hz: 30.0,
            max_gap_cycles: 10,
            action_timeout_ns: 400 * MS,
        }
    }

    fn info(kind: EpisodeKind, start_ns: u64) -> EpisodeInfo {
        EpisodeInfo {
            episode_id: 7,
            kind,
            task: "positioning".into(),
            goal: Some([1.0, 0.0, 0.0]),
            teacher: None,
            primitive: None,
            start_ns,
        }
    }

    fn status(time_ns: u64, x_m: f64) -> StatusSample {
        StatusSample {
            time_ns,
            x_m,
            ..StatusSample::default()
        }
    }

    /// Status every 10 ms from `from` to `to` (exclusive), except in `holes`.
    fn run(
        kind: EpisodeKind,
        start: u64,
        stop: u64,
        holes: &[(u64, u64)],
        teleop_every_ms: u64,
    ) -> (Vec<(u32, Step)>, EpisodeCounts) {
        let mut r = Resampler::new(cfg());
        let mut out: Vec<(u32, Step)> = Vec::new();
        let mut events: Vec<(u64, u8)> = Vec::new();
        let mut t = 0;
        while t < stop + 50 * MS {
            if !holes.iter().any(|(a, b)| t >= *a && t < *b) {
                events.push((t, 0));
            }
            t += 10 * MS;
        }
        let mut t = 0;
        while t < stop + 50 * MS {
            events.push((t + 3 * MS, 1));
            t += teleop_every_ms * MS;
        }
        events.push((start, 2));
        events.push((stop, 3));
        events.sort();
        for (t, e) in events {
            match e {
                0 => r
                    .status(status(t, t as f64 / 1e9), &mut out)
                    .expect("status"),
                1 => r.teleop(t, [t as f64, 0.0]),
                2 => r.start(info(kind, t), &mut out).expect("start"),
                _ => r.end(t, EpisodeEnd::Stop, &mut out).expect("stop"),
            }
        }
        let mut fin = r.take_finished();
        assert_eq!(fin.len(), 1);
        (out, fin.remove(0))
    }

    #[test]
    fn clean_episode_gets_every_grid_step_sample_and_hold() {
        let (steps, counts) = run(EpisodeKind::Demonstration, 1_000 * MS, 2_000 * MS, &[], 40);
        // Grid 1.000 s .. 2.000 s inclusive at 30 Hz: 31 steps.
        assert_eq!(steps.len(), 31);
        assert_eq!(counts.steps_written, 31);
        assert_eq!(counts.segments, 1);
        assert!(counts.gaps.is_empty());
        for (i, (_, s)) in steps.iter().enumerate() {
            assert_eq!(s.step_index, i as u64);
            assert_eq!(s.time_ns, 1_000 * MS + cfg().step_offset_ns(i as u64));
            // Latest status at or before the step: the 10 ms grid below it.
            assert_eq!(s.status.time_ns, s.time_ns / (10 * MS) * (10 * MS));
            let (a, src, at) = s.action.expect("action");
            assert_eq!(src, ActionSource::Teleop);
            assert!(at <= s.time_ns && s.time_ns - at < 40 * MS);
            assert_eq!(a[0], at as f64);
            assert!(s.policy.is_none());
        }
    }

    #[test]
    fn long_gap_splits_and_is_reported_short_gap_is_held() {
        // 200 ms hole (19 cycles missing) and a 60 ms hole (5 missing).
        let holes = [(1_300 * MS, 1_500 * MS), (1_700 * MS, 1_760 * MS)];
        let (steps, counts) = run(
            EpisodeKind::Demonstration,
            1_000 * MS,
            2_000 * MS,
            &holes,
            40,
        );
        assert_eq!(counts.gaps.len(), 1, "{:?}", counts.gaps);
        let g = &counts.gaps[0];
        assert_eq!(g.after_status_ns, Some(1_290 * MS));
        assert_eq!(g.before_status_ns, Some(1_500 * MS));
        assert_eq!(g.missing_cycles, Some(20));
        // Grid steps strictly between 1.29 s and 1.50 s are dropped.
        let dropped: Vec<u64> = (0..31)
            .map(|k| 1_000 * MS + cfg().step_offset_ns(k))
            .filter(|t| *t >= 1_290 * MS && *t < 1_500 * MS)
            .collect();
        assert_eq!(g.steps_dropped, dropped.len() as u64);
        assert_eq!(counts.steps_written, 31 - dropped.len() as u64);
        assert_eq!(counts.segments, 2);
        for (_, s) in &steps {
            let expect = if s.time_ns < 1_290 * MS { 0 } else { 1 };
            assert_eq!(s.segment, expect, "{s:?}");
            assert!(!dropped.contains(&s.time_ns));
            assert!(s.time_ns - s.status.time_ns < cfg().gap_threshold_ns());
        }
    }

    #[test]
    fn gap_at_exactly_the_limit_is_not_a_gap_one_more_is() {
        // 10 cycles missing: 110 ms apart.
        let (_, c) = run(
            EpisodeKind::Demonstration,
            0,
            1_000 * MS,
            &[(400 * MS, 500 * MS)],
            40,
        );
        assert!(c.gaps.is_empty());
        // 11 missing: 120 ms apart.
        let (_, c) = run(
            EpisodeKind::Demonstration,
            0,
            1_000 * MS,
            &[(400 * MS, 510 * MS)],
            40,
        );
        assert_eq!(c.gaps.len(), 1);
        assert_eq!(c.gaps[0].missing_cycles, Some(11));
    }

    #[test]
    fn stale_commands_give_null_actions() {
        // Teleop every 500 ms: older than the 400 ms timeout part of the time.
        let (steps, counts) = run(EpisodeKind::Demonstration, 1_000 * MS, 2_000 * MS, &[], 500);
        let nulls = steps.iter().filter(|(_, s)| s.action.is_none()).count() as u64;
        assert!(nulls > 0 && nulls < 31);
        assert_eq!(counts.steps_without_action, nulls);
        for (_, s) in &steps {
            if let Some((_, _, at)) = s.action {
                assert!(s.time_ns - at <= 400 * MS);
            }
        }
    }

    #[test]
    fn executions_take_action_and_info_from_policy_steps() {
        let mut r = Resampler::new(cfg());
        let mut out: Vec<(u32, Step)> = Vec::new();
        r.status(status(0, 0.0), &mut out).expect("s");
        r.start(info(EpisodeKind::Execution, 5 * MS), &mut out)
            .expect("start");
        r.teleop(6 * MS, [9.0, 9.0]); // ignored for executions
        for i in 1..=10u64 {
            r.status(status(i * 10 * MS, 0.0), &mut out).expect("s");
            if i % 3 == 0 {
                let p = PolicyStep {
                    time_ns: i * 10 * MS + 1,
                    a: Some([0.1 * i as f64, 0.0]),
                    support_distance: Some(i as f64),
                    predicting_point_id: Some(i as i64),
                    sub_policy: Some("left".into()),
                    ..PolicyStep::default()
                };
                r.policy(p);
            }
        }
        r.end(100 * MS, EpisodeEnd::Stop, &mut out).expect("end");
        // Grid 5, 38.3, 71.7 ms: first has no policy step yet.
        assert_eq!(out.len(), 3);
        assert!(out[0].1.action.is_none() && out[0].1.policy.is_none());
        let s1 = &out[1].1;
        assert_eq!(s1.action.map(|a| a.1), Some(ActionSource::Policy));
        assert_eq!(
            s1.policy.as_ref().and_then(|p| p.predicting_point_id),
            Some(3)
        );
        let s2 = &out[2].1;
        assert_eq!(
            s2.policy.as_ref().and_then(|p| p.support_distance),
            Some(6.0)
        );
    }

    #[test]
    fn no_status_at_all_writes_nothing_and_says_so() {
        let mut r = Resampler::new(cfg());
        let mut out: Vec<(u32, Step)> = Vec::new();
        r.start(info(EpisodeKind::Demonstration, 0), &mut out)
            .expect("start");
        r.teleop(500 * MS, [1.0, 0.0]);
        r.end(1_000 * MS, EpisodeEnd::EndOfLog, &mut out)
            .expect("end");
        let c = &r.take_finished()[0];
        assert!(out.is_empty());
        assert_eq!(c.steps_before_status, 31);
        assert_eq!(c.ended_by, EpisodeEnd::EndOfLog);
        assert_eq!(c.segments, 0);
    }

    #[test]
    fn status_stopping_for_good_is_an_open_gap() {
        let mut r = Resampler::new(cfg());
        let mut out: Vec<(u32, Step)> = Vec::new();
        r.start(info(EpisodeKind::Demonstration, 0), &mut out)
            .expect("start");
        for i in 0..30u64 {
            r.status(status(i * 10 * MS, 0.0), &mut out).expect("s");
        }
        r.end(1_000 * MS, EpisodeEnd::Truncated, &mut out)
            .expect("end");
        let c = &r.take_finished()[0];
        assert_eq!(c.gaps.len(), 1);
        assert_eq!(c.gaps[0].after_status_ns, Some(290 * MS));
        assert_eq!(c.gaps[0].before_status_ns, None);
        assert_eq!(c.steps_written + c.gaps[0].steps_dropped, 31);
        // Written: steps whose state is younger than 115 ms.
        assert!(out.iter().all(|(_, s)| s.time_ns < 405 * MS));
    }

    #[test]
    fn next_start_ends_the_open_episode() {
        let mut r = Resampler::new(cfg());
        let mut out: Vec<(u32, Step)> = Vec::new();
        r.status(status(0, 0.0), &mut out).expect("s");
        r.start(info(EpisodeKind::Demonstration, 0), &mut out)
            .expect("a");
        r.status(status(10 * MS, 0.0), &mut out).expect("s");
        r.start(info(EpisodeKind::Demonstration, 50 * MS), &mut out)
            .expect("b");
        r.end(60 * MS, EpisodeEnd::Stop, &mut out).expect("end");
        let fin = r.take_finished();
        assert_eq!(fin.len(), 2);
        assert_eq!(fin[0].ended_by, EpisodeEnd::NextStart);
        assert_eq!(fin[0].end_ns, 50 * MS);
    }

    #[test]
    fn missing_cycles_rounds_by_time() {
        assert_eq!(missing_cycles(10 * MS), 0);
        assert_eq!(missing_cycles(14 * MS), 0);
        assert_eq!(missing_cycles(16 * MS), 1);
        assert_eq!(missing_cycles(120 * MS), 11);
        assert_eq!(missing_cycles(0), 0);
    }
}
