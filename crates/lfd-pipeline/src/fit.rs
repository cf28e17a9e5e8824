//! `fit`: a training set to a fitted policy's parameters, for one of the
//! four policy kinds ([`crate::kinds`]).
//!
//! `lwr`: as below. `bc`: kernel scales and support only (critique-scaled
//! 1-NN has no bandwidth). `fps` and `dwl`: the training set is split into
//! the kind's sub-policy datasets ([`crate::kinds::partition`]), each gets
//! its own bandwidth search as below (or the whole set's bandwidth when it
//! has fewer than [`crate::kinds::SUB_POLICY_LOOCV_MIN_POINTS`] points),
//! all share the whole set's kernel scales; `fps` also tunes its selection
//! bandwidth by [`crate::kinds::FPS_SELECTION_FOLDS`]-fold cross-validation
//! on primitive-label error over the LOOCV grid, and `dwl` records its
//! selection parameters (weights start equal).
//!
//! What LOOCV leaves out ([`LoocvUnit`]): by default a whole episode (every
//! point recorded in one demonstration, or made from one execution's
//! feedback), not one point. Consecutive points of a 30 Hz trace nearly
//! duplicate each other, so leaving one out scores a kernel that only
//! memorizes its neighbours (h of about 0.003, a near-1-NN policy, on the
//! positioning demonstrations). The thesis tunes the bandwidth by LOOCV on
//! the demonstration set (line 991) without saying what is left out; the
//! episode is this project's reading, and `--loocv point` keeps the point
//! version. With fewer than two episodes the search falls back to points
//! and the report says so.
//!
//! The LWR bandwidth search:
//! The kernel scales come from the training set's observations (inverse
//! range), the support statistics from its 1-NN distances, and the
//! bandwidth from leave-one-out cross-validation over
//! [`lfd_policy::default_bandwidth_grid`], scored from the narrowest
//! candidate up, [`LOOCV_CHUNK`] at a time, until [`LOOCV_RISE_TO_STOP`]
//! scored candidates are wider than the best: a wide candidate costs far
//! more than a narrow one (its truncation radius holds about `h^dim` times
//! more neighbours), and on the unimodal score curves LOOCV gives here the
//! result is the full grid's. The report lists every candidate scored. When
//! the best candidate is the grid's widest, the search continues once on a
//! wider grid ([`WIDER_GRID`]) and the report says so. The result is a [`FitReport`]
//! (JSON), the intermediate that `export` turns into a bundle: it names the
//! training set by hash, so a bundle can never be made from a fit of other
//! data.

use std::path::Path;

use lfd_policy::{
    Dataset, DwlParams, FpsTuning, KernelScales, LoocvReport, PolicyKind, SubPolicyRole,
    SupportReport, SupportStats, default_bandwidth_grid, log_spaced, loocv,
    loocv_grouped_subsampled, tune_fps_bandwidth,
};
use serde::{Deserialize, Serialize};

use crate::files::{check_output, file_name, read_report_text, sha256_file, write_atomically};
use crate::kinds::{
    DEFAULT_DWL_SELECTION_BANDWIDTH, FPS_SELECTION_FOLDS, SUB_POLICY_LOOCV_MIN_POINTS, partition,
};
use crate::trainset::{InputFile, TrainingSet};
use crate::{Error, SOFTWARE_VERSION};

/// Kind tag of a fit report.
pub const FIT_KIND: &str = "lfd.fit";

/// Episode LOOCV scores at most this many points, evenly spaced in point
/// order, each predicted from every point of the other episodes. Leaving a
/// whole episode out makes wide kernels the likely winners, and a wide
/// kernel's left-out prediction visits a large share of the dataset, so the
/// full score is O(n^2) per candidate (minutes per fit at 15,000 points,
/// and a practice stage refits 60 times); 1,500 points estimate the mean
/// error to about 1/sqrt(1500) of its spread (project choice).
pub const LOOCV_MAX_QUERIES: usize = 1500;

/// Candidates scored per LOOCV call of the ascending search.
pub const LOOCV_CHUNK: usize = 4;

/// The ascending search stops once this many scored candidates are wider
/// than the best so far.
pub const LOOCV_RISE_TO_STOP: usize = 3;

/// The grid searched when the default grid's widest bandwidth wins:
/// 6 bandwidths log-spaced from 0.1 to 0.4 of the unit range.
pub const WIDER_GRID: (f64, f64, usize) = (0.1, 0.4, 6);

/// The outcome of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitReport {
    /// Always [`FIT_KIND`].
    pub kind: String,
    /// Software that fitted.
    pub software: String,
    /// The training set, by name and hash.
    pub training_set: InputFile,
    /// Task name.
    pub task: String,
    /// The policy kind fitted (`lwr` in reports that predate kinds).
    #[serde(default = "lwr_kind")]
    pub policy: PolicyKind,
    /// Points fitted on.
    pub points: u64,
    /// Kernel scales (inverse range of the observations).
    pub scales: KernelScales,
    /// Support statistics of the training set.
    pub support: SupportStats,
    /// The chosen bandwidth of the whole training set (`lwr`; for `fps`
    /// and `dwl` the fallback of small sub-policies, and DWL's LOOCV
    /// selection width; 0 for `bc`, which has none, and where no
    /// sub-policy needed it: every one searched its own).
    pub bandwidth: f64,
    /// Every candidate searched, with its LOOCV score (default grid, then
    /// the wider one if it was searched). Empty for `bc`, and for `fps` or
    /// `dwl` when the whole set's bandwidth was not needed.
    pub loocv: Vec<LoocvReport>,
    /// Whether the chosen bandwidth is still the widest searched.
    pub bandwidth_at_upper_edge: bool,
    /// Whether the chosen bandwidth is the narrowest searched (a bound of
    /// the grid too: a narrower one might score better).
    #[serde(default)]
    pub bandwidth_at_lower_edge: bool,
    /// What LOOCV left out (`point` in reports that predate this field).
    #[serde(default = "point_unit")]
    pub loocv_unit: LoocvUnit,
    /// `fps` and `dwl`: each sub-policy's fit, in the policy's order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sub_policies: Vec<SubPolicyFit>,
    /// `fps`: the selection bandwidth's cross-validation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps_selection: Option<FpsTuning>,
    /// `dwl`: the selection parameters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dwl: Option<DwlParams>,
}

/// The fit of one sub-policy of an `fps` or `dwl` policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubPolicyFit {
    /// Name (`left`, `feedback:left`, `demo`, `feedback_c`).
    pub name: String,
    /// Role.
    pub role: SubPolicyRole,
    /// Points.
    pub points: u64,
    /// Support statistics of its dataset.
    pub support: SupportStats,
    /// Its bandwidth.
    pub bandwidth: f64,
    /// Whether that bandwidth is its own LOOCV's (else the whole set's).
    pub own_loocv: bool,
    /// Its LOOCV candidates (empty when it took the whole set's).
    pub loocv: Vec<LoocvReport>,
}

/// What one LOOCV fold leaves out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoocvUnit {
    /// One point (the classic leave-one-out; what reports before this
    /// field used).
    Point,
    /// One episode: every point of one log's episode.
    #[default]
    Episode,
}

impl std::str::FromStr for LoocvUnit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "point" => Ok(Self::Point),
            "episode" => Ok(Self::Episode),
            _ => Err(format!("unknown LOOCV unit `{s}` (known: episode, point)")),
        }
    }
}

impl std::fmt::Display for LoocvUnit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Point => "point",
            Self::Episode => "episode",
        })
    }
}

fn point_unit() -> LoocvUnit {
    LoocvUnit::Point
}

/// What to fit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FitOptions {
    /// The kind; `None`: the kind the training set was made for.
    pub policy: Option<PolicyKind>,
    /// `dwl`: the selection bandwidth (default
    /// [`DEFAULT_DWL_SELECTION_BANDWIDTH`]).
    pub dwl_selection_bandwidth: Option<f64>,
    /// `dwl`: select with the whole training set's LOOCV bandwidth instead
    /// (thesis 7.1.2.1: the selection kernel is Eq. 2.2's, whose scaling
    /// "further embeds the width of the Gaussian kernel, which is tuned
    /// through LOOCV"); overrides `dwl_selection_bandwidth`.
    pub dwl_selection_loocv: bool,
    /// What LOOCV leaves out (default: an episode).
    pub loocv: LoocvUnit,
}

fn lwr_kind() -> PolicyKind {
    PolicyKind::Lwr
}

/// Fits parameters for a training set in memory.
pub fn fit_training_set(
    set: &TrainingSet,
    path: &Path,
) -> Result<(KernelScales, SupportStats, Vec<LoocvReport>), Error> {
    let d = &set.dataset;
    let scales =
        KernelScales::from_datasets(&[d]).map_err(|e| Error::policy(path, "kernel scales", e))?;
    let support = SupportReport::compute(d, &scales)
        .map_err(|e| Error::policy(path, "support", e))?
        .stats;
    let reports = search_bandwidth(d, &scales, &support, path, None)?;
    Ok((scales, support, reports))
}

/// The LOOCV groups of a training set's points for `unit` (`None`: point
/// LOOCV), and the unit used: an episode is a (log, episode) pair; with
/// fewer than two episodes, points.
pub fn loocv_groups(set: &TrainingSet, unit: LoocvUnit) -> (Option<Vec<u64>>, LoocvUnit) {
    if unit == LoocvUnit::Point {
        return (None, LoocvUnit::Point);
    }
    let mut ids: std::collections::BTreeMap<(&str, u64), u64> = Default::default();
    let groups: Vec<u64> = set
        .origins
        .iter()
        .map(|o| {
            let next = ids.len() as u64;
            *ids.entry((o.log_sha256.as_str(), o.episode_id))
                .or_insert(next)
        })
        .collect();
    if ids.len() < 2 {
        (None, LoocvUnit::Point)
    } else {
        (Some(groups), LoocvUnit::Episode)
    }
}

/// The ascending LOOCV bandwidth search on one dataset.
pub fn search_bandwidth(
    d: &Dataset,
    scales: &KernelScales,
    support: &SupportStats,
    path: &Path,
    groups: Option<&[u64]>,
) -> Result<Vec<LoocvReport>, Error> {
    let score = |grid: &[f64]| match groups {
        Some(g) => loocv_grouped_subsampled(d, scales, grid, g, LOOCV_MAX_QUERIES),
        None => loocv(d, scales, grid),
    };
    let grid = default_bandwidth_grid(support);
    let mut reports = Vec::new();
    let mut evaluated = 0;
    // Ascending, a chunk at a time: the cost of a candidate grows with its
    // truncation radius (about h^dim neighbours per point), so the wide end
    // of the grid is scored only while the best is near the widest scored.
    while evaluated < grid.len() {
        let end = (evaluated + LOOCV_CHUNK).min(grid.len());
        let r = score(&grid[evaluated..end]).map_err(|e| Error::policy(path, "LOOCV", e))?;
        reports.push(r);
        evaluated = end;
        let scored: Vec<f64> = reports
            .iter()
            .flat_map(|r| r.candidates.iter().map(|c| c.bandwidth))
            .collect();
        let (best, _) = best_bandwidth(&reports);
        let rank_from_top = scored.iter().filter(|b| **b > best).count();
        if rank_from_top >= LOOCV_RISE_TO_STOP {
            break;
        }
    }
    if evaluated == grid.len() && best_bandwidth(&reports).1 {
        let (lo, hi, n) = WIDER_GRID;
        let wider = score(&log_spaced(lo, hi, n))
            .map_err(|e| Error::policy(path, "LOOCV (wider grid)", e))?;
        reports.push(wider);
    }
    Ok(reports)
}

/// The narrowest bandwidth searched.
fn narrowest(reports: &[LoocvReport]) -> f64 {
    reports
        .iter()
        .flat_map(|r| r.candidates.iter().map(|c| c.bandwidth))
        .fold(f64::INFINITY, f64::min)
}

/// The best bandwidth over all searched grids (the smaller on a tie).
pub fn best_bandwidth(reports: &[LoocvReport]) -> (f64, bool) {
    let mut best: Option<(f64, f64)> = None;
    let mut widest = 0.0f64;
    for r in reports {
        for c in &r.candidates {
            widest = widest.max(c.bandwidth);
            let better = match best {
                None => true,
                Some((bw, mse)) => c.mse < mse || (c.mse == mse && c.bandwidth < bw),
            };
            if better {
                best = Some((c.bandwidth, c.mse));
            }
        }
    }
    let bw = best.map_or(0.0, |b| b.0);
    (bw, bw >= widest)
}

/// Runs `fit` on the training set at `train`, writing the report to `out`.
pub fn fit(train: &Path, out: &Path, opts: &FitOptions) -> Result<FitReport, Error> {
    check_output(out, &[train])?;
    let set = TrainingSet::read(train)?;
    let report = fit_set(&set, train, opts)?;
    let mut text =
        serde_json::to_string_pretty(&report).map_err(|e| Error::bad(out, e.to_string()))?;
    text.push('\n');
    write_atomically(out, text.as_bytes())?;
    Ok(report)
}

/// The kind a fit of this training set makes: the one asked for, which
/// must be the set's own unless the set holds no feedback (its feedback
/// was routed for its kind: a critique means nothing to `lwr`, an `fps`
/// routing nothing to `dwl`).
pub fn kind_for(
    set: &TrainingSet,
    train: &Path,
    asked: Option<PolicyKind>,
) -> Result<PolicyKind, Error> {
    let own = set.manifest.policy_kind;
    let Some(kind) = asked else {
        return Ok(own);
    };
    let feedback = set.manifest.annotations.len();
    if kind != own && feedback > 0 {
        return Err(Error::Mismatch {
            path: train.to_path_buf(),
            reason: format!(
                "this training set's {feedback} annotation(s) were applied for a `{own}` \
                 policy, so it cannot fit a `{kind}` one: run `lfd apply --policy {kind}` \
                 on the datasets and annotations again"
            ),
        });
    }
    Ok(kind)
}

/// Fits a training set in memory (no file is written).
pub fn fit_set(set: &TrainingSet, train: &Path, opts: &FitOptions) -> Result<FitReport, Error> {
    let kind = kind_for(set, train, opts.policy)?;
    let points = set.dataset.len();
    if points < 2 {
        return Err(Error::bad(
            train,
            format!("{points} points: a fit needs at least 2"),
        ));
    }
    let d = &set.dataset;
    let scales =
        KernelScales::from_datasets(&[d]).map_err(|e| Error::policy(train, "kernel scales", e))?;
    let support = SupportReport::compute(d, &scales)
        .map_err(|e| Error::policy(train, "support", e))?
        .stats;
    let (groups, loocv_unit) = loocv_groups(set, opts.loocv);
    // The whole set's bandwidth search and the sub-policies' own are
    // independent: on two cores the whole set's runs beside the rest. The
    // results do not depend on it. An `fps` or `dwl` policy uses the whole
    // set's bandwidth only for a sub-policy too small for its own search
    // (and `dwl --dwl-selection-loocv` as its selection width), so it is
    // searched only then.
    let parts = if matches!(kind, PolicyKind::Fps | PolicyKind::Dwl) {
        partition(set, kind, train)?
    } else {
        Vec::new()
    };
    let needs_whole = match kind {
        PolicyKind::Bc => false,
        PolicyKind::Lwr => true,
        PolicyKind::Fps | PolicyKind::Dwl => {
            (kind == PolicyKind::Dwl && opts.dwl_selection_loocv)
                || parts
                    .iter()
                    .any(|p| p.dataset.len() < SUB_POLICY_LOOCV_MIN_POINTS)
        }
    };
    let whole = || {
        if needs_whole {
            search_bandwidth(d, &scales, &support, train, groups.as_deref())
        } else {
            Ok(Vec::new())
        }
    };
    let parts_fit = || -> Result<_, Error> {
        let mut fits = Vec::with_capacity(parts.len());
        for part in &parts {
            let sub_support = SupportReport::compute(&part.dataset, &scales)
                .map_err(|e| Error::policy(train, "sub-policy support", e))?
                .stats;
            let part_groups = groups
                .as_ref()
                .map(|g| part.members.iter().map(|&i| g[i]).collect::<Vec<u64>>());
            let grouped = part_groups
                .as_ref()
                .filter(|g| g.iter().collect::<std::collections::BTreeSet<_>>().len() >= 2);
            let own = part.dataset.len() >= SUB_POLICY_LOOCV_MIN_POINTS;
            let sub_loocv = if own {
                search_bandwidth(
                    &part.dataset,
                    &scales,
                    &sub_support,
                    train,
                    grouped.map(Vec::as_slice),
                )?
            } else {
                Vec::new()
            };
            fits.push((sub_support, own, sub_loocv));
        }
        Ok(fits)
    };
    let (loocv, parted) = std::thread::scope(|scope| {
        let handle = scope.spawn(whole);
        let parted = parts_fit();
        let loocv = handle
            .join()
            .unwrap_or_else(|_| Err(Error::Sim("a fit thread stopped".into())));
        (loocv, parted)
    });
    let loocv = loocv?;
    let part_fits = parted?;
    let (bandwidth, at_edge) = if loocv.is_empty() {
        (0.0, false)
    } else {
        best_bandwidth(&loocv)
    };
    let at_lower_edge = !loocv.is_empty() && narrowest(&loocv) >= bandwidth;
    let mut sub_policies = Vec::new();
    let mut fps_selection = None;
    let mut dwl = None;
    if matches!(kind, PolicyKind::Fps | PolicyKind::Dwl) {
        for (part, (sub_support, own, sub_loocv)) in parts.iter().zip(part_fits) {
            // Below the minimum a sub-policy takes the whole set's bandwidth.
            let sub_bw = if own {
                best_bandwidth(&sub_loocv).0
            } else {
                bandwidth
            };
            sub_policies.push(SubPolicyFit {
                name: part.name.clone(),
                role: part.role,
                points: part.dataset.len() as u64,
                support: sub_support,
                bandwidth: sub_bw,
                own_loocv: own,
                loocv: sub_loocv,
            });
        }
        if kind == PolicyKind::Fps {
            let datasets: Vec<&Dataset> = parts.iter().map(|p| &p.dataset).collect();
            let grid = default_bandwidth_grid(&support);
            let tuning = tune_fps_bandwidth(&datasets, &scales, &grid, FPS_SELECTION_FOLDS)
                .map_err(|e| Error::policy(train, "FPS selection cross-validation", e))?;
            fps_selection = Some(tuning);
        } else {
            let h = if opts.dwl_selection_loocv {
                bandwidth
            } else {
                opts.dwl_selection_bandwidth
                    .unwrap_or(DEFAULT_DWL_SELECTION_BANDWIDTH)
            };
            dwl = Some(DwlParams::new(h));
        }
    }
    Ok(FitReport {
        kind: FIT_KIND.to_owned(),
        software: SOFTWARE_VERSION.to_owned(),
        training_set: InputFile {
            name: file_name(train),
            sha256: sha256_file(train)?,
        },
        task: set.manifest.task.name.clone(),
        policy: kind,
        points: points as u64,
        scales,
        support,
        bandwidth,
        loocv,
        bandwidth_at_upper_edge: at_edge,
        bandwidth_at_lower_edge: at_lower_edge,
        loocv_unit,
        sub_policies,
        fps_selection,
        dwl,
    })
}

/// Reads a fit report.
pub fn read_fit(path: &Path) -> Result<FitReport, Error> {
    let text = read_report_text(path)?;
    let report: FitReport = serde_json::from_str(&text)
        .map_err(|e| Error::bad(path, format!("not a fit report: {e}")))?;
    if report.kind != FIT_KIND {
        return Err(Error::bad(
            path,
            format!("not a fit report: kind `{}`", report.kind),
        ));
    }
    Ok(report)
}

impl std::fmt::Display for FitReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "fit of {} ({} points, task {}, {} policy)",
            self.training_set.name, self.points, self.task, self.policy
        )?;
        if self.policy == PolicyKind::Bc {
            writeln!(f, "  critique-scaled 1-NN: no bandwidth")?;
        } else if self.loocv.is_empty() {
            writeln!(
                f,
                "  whole-set bandwidth not searched: every sub-policy searched its own"
            )?;
        } else {
            writeln!(
                f,
                "  bandwidth {:.5} (LOOCV over {} candidates{})",
                self.bandwidth,
                self.loocv.iter().map(|r| r.candidates.len()).sum::<usize>(),
                if self.bandwidth_at_upper_edge {
                    "; still the widest searched"
                } else {
                    ""
                }
            )?;
        }
        for sp in &self.sub_policies {
            writeln!(
                f,
                "  sub-policy {}: {} points, bandwidth {:.5}{}",
                sp.name,
                sp.points,
                sp.bandwidth,
                if sp.own_loocv {
                    ""
                } else {
                    " (the whole set's: too few points)"
                }
            )?;
        }
        if let Some(t) = &self.fps_selection {
            writeln!(
                f,
                "  FPS selection bandwidth {:.5} ({}-fold CV, primitive-label error {:.3})",
                t.best_bandwidth, FPS_SELECTION_FOLDS, t.best_error_rate
            )?;
        }
        if let Some(d) = &self.dwl {
            writeln!(
                f,
                "  DWL selection bandwidth {:.5}, equal initial weights",
                d.selection_bandwidth
            )?;
        }
        writeln!(
            f,
            "  support: mean 1-NN distance {:.5}, black below {:.5}, light blue from {:.5} (empirical sd {:.5})",
            self.support.lambda,
            self.support.black_below,
            self.support.light_blue_from,
            self.support.empirical_std
        )
    }
}
