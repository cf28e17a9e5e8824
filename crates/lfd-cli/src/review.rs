//! `lfd review`: serve the review page for one execution (`lfd-review`).

use std::path::{Path, PathBuf};

use clap::Args;
use lfd_review::{OperatorChoice, ReviewOptions, Server};

use crate::Exit;

/// Review an execution in the browser and write its annotation file.
#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  \
lfd review logs/run-3.mcap --bundle policy.lfdb --annotations annotations/run-3.toml\n  \
lfd review datasets/run-3.parquet --demos datasets/demos.parquet --no-open --port 8765\n\n\
Serves a page on 127.0.0.1 only (every asset from this binary; nothing from the network) that \
draws the execution's ground path coloured by support (black, dark blue, light blue: the \
bundle's thresholds, else the bundle attached to the log, else the execution's own recorded \
support distances, as the page says), plays it back (Space; T tags a segment's start and end), \
and lets you select segments and give each a critique, a credit or an advice-operator of the \
task's set, previewing what it adds. Save writes the annotation file atomically, only if it \
validates as `lfd apply` will check it. A file that does not parse or is about another \
execution is shown and never overwritten (save under a new name, or --force). Stop with Ctrl-C.")]
pub struct ReviewArgs {
    /// The execution: an MCAP log (converted in memory) or a steps dataset.
    #[arg(value_name = "LOG_OR_DATASET")]
    pub input: PathBuf,
    /// The policy bundle that ran: its support statistics colour the path.
    #[arg(long, value_name = "B")]
    pub bundle: Option<PathBuf>,
    /// Annotation file to open and save [default: annotations/<input stem>-ep<N>.toml].
    #[arg(long, value_name = "FILE")]
    pub annotations: Option<PathBuf>,
    /// Logs or datasets whose demonstrations are drawn underneath (repeatable).
    #[arg(long = "demos", value_name = "FILE")]
    pub demos: Vec<PathBuf>,
    /// Execution episode [default: the annotation file's, else the first].
    #[arg(long, value_name = "N")]
    pub episode: Option<u64>,
    /// Task [default: the dataset's, or the log's execution's].
    #[arg(long, value_name = "NAME")]
    pub task: Option<String>,
    /// A shipped operator set by name [default: the task's].
    #[arg(long, value_name = "NAME", conflicts_with = "operators")]
    pub operator_set: Option<String>,
    /// An operator-set file (TOML) instead of a shipped set.
    #[arg(long, value_name = "FILE")]
    pub operators: Option<PathBuf>,
    /// Teacher name for a new annotation file [default: $USER].
    #[arg(long, value_name = "NAME")]
    pub teacher: Option<String>,
    /// Port on 127.0.0.1 (0: any free port).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub port: u16,
    /// Do not launch a browser (print the URL only).
    #[arg(long)]
    pub no_open: bool,
    /// Allow saving over an annotation file that does not parse or is about
    /// another execution.
    #[arg(long)]
    pub force: bool,
}

/// Runs `lfd review` until interrupted.
pub fn run(args: ReviewArgs) -> anyhow::Result<Exit> {
    let operators = match (args.operator_set, args.operators) {
        (Some(name), _) => OperatorChoice::Shipped(name),
        (None, Some(path)) => OperatorChoice::File(path),
        (None, None) => OperatorChoice::TaskDefault,
    };
    // Every file the review reads; the annotation file it saves must be
    // none of them.
    let mut inputs: Vec<PathBuf> = vec![args.input.clone()];
    inputs.extend(args.bundle.iter().cloned());
    inputs.extend(args.demos.iter().cloned());
    if let OperatorChoice::File(path) = &operators {
        inputs.push(path.clone());
    }
    if let Some(out) = &args.annotations {
        let refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
        lfd_fs::check_output(out, &refs)?;
    }
    let opts = ReviewOptions {
        input: args.input,
        bundle: args.bundle,
        annotations: args.annotations,
        demos: args.demos,
        task: args.task,
        episode: args.episode,
        operators,
        teacher: args.teacher.or_else(|| std::env::var("USER").ok()),
        force: args.force,
    };
    let state = lfd_review::open(&opts)?;
    // The default annotation file is chosen by the review: check it too.
    let refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    lfd_fs::check_output(&state.doc.path, &refs)?;
    let mut text = format!(
        "reviewing {} episode {} ({} steps, task {}); annotation file {} ({:?})\n",
        state.review.input.display(),
        state.review.episode_id,
        state.review.steps.len(),
        state.review.task_name,
        state.doc.path.display(),
        state.doc.state
    );
    if let Some(m) = &state.doc.message {
        text.push_str(&format!("  {m}\n"));
    }
    text.push_str(&format!("  {}\n", state.review.support.description));
    crate::stdout::print(&text)?;
    let server = Server::start(state, args.port)?;
    crate::stdout::println(&format!(
        "serving {} (loopback only); Ctrl-C to stop",
        server.url()
    ))?;
    if !args.no_open {
        // Best effort: a machine without a desktop still has the URL above.
        let _ = std::process::Command::new("xdg-open")
            .arg(server.url())
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn();
    }
    server.wait();
    Ok(Exit::Success)
}
