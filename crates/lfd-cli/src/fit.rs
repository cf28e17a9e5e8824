//! `lfd fit`: a training set to a fitted policy's parameters (any kind).

use std::path::PathBuf;

use clap::Args;

use crate::Exit;

/// Fit a policy of one kind: bandwidths by leave-one-out cross-validation, support statistics.
#[derive(Debug, Args)]
#[command(
    after_help = "Example:\n  lfd fit train/run-3.parquet --out train/run-3.fit.json\n  lfd export train/run-3.parquet --fit train/run-3.fit.json --out policy.lfdb\n\n\
The fit report (JSON) names the training set by SHA-256; `lfd export` refuses a fit of other data.\n\n\
--policy: lwr (locally weighted regression, A-OPI), bc (critique-scaled nearest neighbour, Binary \
Critiquing), fps (one sub-policy per primitive plus feedback sub-policies, Feedback for Policy \
Scaffolding; needs a --primitive label on every demonstration), dwl (one sub-policy per data \
source with learned weights, Demonstration Weight Learning; see `lfd dwl update`). Default: the \
kind the training set was applied for."
)]
pub struct FitArgs {
    /// Training set (from `lfd apply`).
    #[arg(value_name = "TRAINING_SET")]
    pub train: PathBuf,
    /// Fit report to write (JSON); replaced atomically.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Policy kind: lwr, bc, fps or dwl.
    #[arg(long, value_name = "KIND")]
    pub policy: Option<lfd_policy::PolicyKind>,
    /// dwl: the selection bandwidth h of p_i ~ w_i exp(-l_i^2 / h^2), scaled units (default 1).
    #[arg(long, value_name = "H")]
    pub dwl_selection_bandwidth: Option<f64>,
    /// dwl: select with the whole training set's LOOCV bandwidth as h (thesis 7.1.2.1: the
    /// selection kernel is Eq. 2.2's, with the LOOCV-tuned width).
    #[arg(long, conflicts_with = "dwl_selection_bandwidth")]
    pub dwl_selection_loocv: bool,
    /// What each LOOCV fold leaves out: `episode` (default: every point of
    /// one demonstration or of one execution's feedback) or `point`.
    #[arg(long, value_name = "UNIT", default_value = "episode")]
    pub loocv: lfd_pipeline::fit::LoocvUnit,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `lfd fit`.
pub fn run(args: FitArgs) -> anyhow::Result<Exit> {
    let report = lfd_pipeline::fit::fit(
        &args.train,
        &args.out,
        &lfd_pipeline::fit::FitOptions {
            policy: args.policy,
            dwl_selection_bandwidth: args.dwl_selection_bandwidth,
            dwl_selection_loocv: args.dwl_selection_loocv,
            loocv: args.loocv,
        },
    )?;
    crate::stdout::print_report(&report, args.json)?;
    Ok(Exit::Success)
}
