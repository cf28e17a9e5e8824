//! `fit`: a training set to a fitted LWR policy's parameters.
//!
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
    KernelScales, LoocvReport, LwrPolicy, SupportReport, SupportStats, default_bandwidth_grid,
    log_spaced, loocv,
};
use serde::{Deserialize, Serialize};

use crate::files::{check_output, file_name, read_report_text, sha256_file, write_atomically};
use crate::trainset::{InputFile, TrainingSet};
use crate::{Error, SOFTWARE_VERSION};

/// Kind tag of a fit report.
pub const FIT_KIND: &str = "lfd.fit";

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
    /// Points fitted on.
    pub points: u64,
    /// Kernel scales (inverse range of the observations).
    pub scales: KernelScales,
    /// Support statistics of the training set.
    pub support: SupportStats,
    /// The chosen bandwidth.
    pub bandwidth: f64,
    /// Every candidate searched, with its LOOCV score (default grid, then
    /// the wider one if it was searched).
    pub loocv: Vec<LoocvReport>,
    /// Whether the chosen bandwidth is still the widest searched.
    pub bandwidth_at_upper_edge: bool,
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
    let grid = default_bandwidth_grid(&support);
    let mut reports = Vec::new();
    let mut evaluated = 0;
    // Ascending, a chunk at a time: the cost of a candidate grows with its
    // truncation radius (about h^dim neighbours per point), so the wide end
    // of the grid is scored only while the best is near the widest scored.
    while evaluated < grid.len() {
        let end = (evaluated + LOOCV_CHUNK).min(grid.len());
        let r = loocv(d, &scales, &grid[evaluated..end])
            .map_err(|e| Error::policy(path, "LOOCV", e))?;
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
        let wider = loocv(d, &scales, &log_spaced(lo, hi, n))
            .map_err(|e| Error::policy(path, "LOOCV (wider grid)", e))?;
        reports.push(wider);
    }
    Ok((scales, support, reports))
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
pub fn fit(train: &Path, out: &Path) -> Result<FitReport, Error> {
    check_output(out, &[train])?;
    let set = TrainingSet::read(train)?;
    if set.dataset.len() < 2 {
        return Err(Error::bad(
            train,
            format!("{} points: LOOCV needs at least 2", set.dataset.len()),
        ));
    }
    let (scales, support, loocv) = fit_training_set(&set, train)?;
    let (bandwidth, at_edge) = best_bandwidth(&loocv);
    let report = FitReport {
        kind: FIT_KIND.to_owned(),
        software: SOFTWARE_VERSION.to_owned(),
        training_set: InputFile {
            name: file_name(train),
            sha256: sha256_file(train)?,
        },
        task: set.manifest.task.name.clone(),
        points: set.dataset.len() as u64,
        scales,
        support,
        bandwidth,
        loocv,
        bandwidth_at_upper_edge: at_edge,
    };
    let mut text =
        serde_json::to_string_pretty(&report).map_err(|e| Error::bad(out, e.to_string()))?;
    text.push('\n');
    write_atomically(out, text.as_bytes())?;
    Ok(report)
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

/// Fits the LWR policy a fit report describes on its training set.
pub fn lwr_from_fit(
    set: &TrainingSet,
    fit: &FitReport,
    fit_path: &Path,
) -> Result<LwrPolicy, Error> {
    LwrPolicy::fit_with_scales(set.dataset.clone(), fit.scales.clone(), fit.bandwidth)
        .map_err(|e| Error::policy(fit_path, "fitting the policy", e))
}

impl std::fmt::Display for FitReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "fit of {} ({} points, task {})",
            self.training_set.name, self.points, self.task
        )?;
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
