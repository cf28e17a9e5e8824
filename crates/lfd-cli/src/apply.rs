//! `lfd apply`: steps datasets plus annotation files to a training set.

use std::path::PathBuf;

use clap::Args;
use lfd_pipeline::apply::{ApplyExtras, ApplyOptions, OperatorChoice, apply_with};

use crate::Exit;

/// Apply feedback (annotation files) to demonstrations and executions.
#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  \
lfd apply datasets/demos.parquet --out train/base.parquet\n  \
lfd apply datasets/demos.parquet datasets/run-3.parquet --annotation annotations/run-3.toml --out train/run-3.parquet\n\n\
Demonstration episodes become demonstration points; each annotation is applied to the execution it \
names (by log SHA-256 and episode), in the order given: critiques raise critique scales, credit and \
operators add points, each recording the annotation and item that made it. Any bad annotation \
(unknown operator, segment outside the execution, a log no dataset holds, the same annotation \
twice) is an error naming the file and line, and nothing is written.\n\n\
Policy kinds: feedback is routed for --policy (default: the kind that ran the annotated \
executions, else lwr). lwr, fps and dwl use corrections and credit, bc uses critiques; an item \
that the execution's kind or the training set's kind cannot use is refused. fps puts each point \
in the dataset of the sub-policy that predicted its step, or in that primitive's feedback dataset \
when the prediction was weakly supported; dwl puts it in its source's dataset.\n\n\
Takeovers: with --takeover-as-demonstration, the steps of an execution during which a teacher \
took over from lfd-run (lfd-teleop, key t; action_source teleop in the dataset) become \
demonstration points (teacher `takeover`): demonstrations from the states the policy reached.")]
pub struct ApplyArgs {
    /// Steps datasets (from `lfd convert`): demonstrations and the executions
    /// annotated. A fleet directory (`lfd convert --out-dir`) stands for its
    /// files, in its manifest's order, filtered by --where.
    #[arg(required = true, value_name = "DATASET")]
    pub datasets: Vec<PathBuf>,
    /// Keep only a fleet directory's files whose partition KEY is VALUE
    /// (e.g. task=positioning; repeatable: all must hold).
    #[arg(long = "where", value_name = "KEY=VALUE", value_parser = lfd_dataset::fleet::parse_filter)]
    pub filters: Vec<(String, String)>,
    /// Annotation files, applied in the order given (repeatable).
    #[arg(long = "annotation", short = 'a', value_name = "FILE")]
    pub annotations: Vec<PathBuf>,
    /// Training set to write (Parquet); replaced atomically.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Task (default: the first dataset's).
    #[arg(long, value_name = "NAME")]
    pub task: Option<String>,
    /// A shipped operator set by name (default: the task's, e.g. positioning-table-5-3).
    #[arg(long, value_name = "NAME", conflicts_with = "operators")]
    pub operator_set: Option<String>,
    /// An operator-set file (TOML) instead of a shipped set.
    #[arg(long, value_name = "FILE")]
    pub operators: Option<PathBuf>,
    /// Policy kind to route the feedback for: lwr, bc, fps or dwl.
    #[arg(long, value_name = "KIND")]
    pub policy: Option<lfd_policy::PolicyKind>,
    /// Binary Critiquing's kappa: a critiqued step raises its predicting
    /// point's scale by kappa / l_t (default 0.1, thesis Algorithm 2).
    #[arg(long, value_name = "KAPPA")]
    pub kappa: Option<f64>,
    /// The executions' takeover steps (a teacher drove from the learner's
    /// own states) become demonstration points.
    #[arg(long)]
    pub takeover_as_demonstration: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The datasets with each fleet directory replaced by its files that match
/// the filters. `--where` without a fleet directory, or a fleet directory
/// with no matching file, is an error (a typo would otherwise train on
/// nothing or on everything).
pub fn expand_fleet_dirs(
    datasets: &[PathBuf],
    filters: &[(String, String)],
) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut any_fleet = false;
    for d in datasets {
        if lfd_dataset::is_fleet_dir(d) {
            any_fleet = true;
            let files = lfd_dataset::select_files(d, filters)?;
            if files.is_empty() {
                anyhow::bail!(
                    "{}: no file of this fleet dataset matches {}",
                    d.display(),
                    filters
                        .iter()
                        .map(|(k, v)| format!("--where {k}={v}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                );
            }
            out.extend(files);
        } else {
            out.push(d.clone());
        }
    }
    if !filters.is_empty() && !any_fleet {
        anyhow::bail!(
            "--where filters a fleet directory (`lfd convert --out-dir`), and no DATASET is one"
        );
    }
    Ok(out)
}

/// Runs `lfd apply`.
pub fn run(args: ApplyArgs) -> anyhow::Result<Exit> {
    let operators = match (args.operator_set, args.operators) {
        (Some(name), _) => OperatorChoice::Shipped(name),
        (None, Some(path)) => OperatorChoice::File(path),
        (None, None) => OperatorChoice::TaskDefault,
    };
    let datasets = expand_fleet_dirs(&args.datasets, &args.filters)?;
    let report = apply_with(
        &ApplyOptions {
            datasets,
            annotations: args.annotations,
            task: args.task,
            operators,
            policy: args.policy,
            kappa: args.kappa,
            out: args.out,
        },
        ApplyExtras {
            takeover_as_demonstration: args.takeover_as_demonstration,
        },
    )?;
    crate::stdout::print_report(&report, args.json)?;
    Ok(Exit::Success)
}
