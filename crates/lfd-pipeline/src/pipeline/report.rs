//! The run report: Markdown with hand-written SVG plots.
//!
//! - a table of the final policies on the test set (success, position and
//!   heading errors, time, dataset sizes), beside the published figures;
//! - learning curves over practice runs (success, position error, heading
//!   error) and dataset growth;
//! - the ground paths of the test executions of each final policy, each
//!   step coloured by its support class (black, dark blue, light blue),
//!   with the start and every goal marked.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::outputs::{EvalEntry, StageOutput};
use super::spec::{Improvement, Pipeline, StageSpec, ThesisFigures};
use crate::Error;
use crate::eval::read_eval;
use crate::files::write_atomically;
use crate::stats::mean_sd;

/// What the report is made from.
#[derive(Debug)]
pub struct ReportInput<'a> {
    /// Title.
    pub title: &'a str,
    /// The pipeline.
    pub pipeline: &'a Pipeline,
    /// Output directory (report paths are relative to `dir`).
    pub out_dir: &'a Path,
    /// Where the report goes.
    pub dir: &'a Path,
    /// Every evaluation, by evaluate stage (name, entries), in the report
    /// stage's input order: the first gives the curves and the paths.
    pub tables: &'a [(String, Vec<EvalEntry>)],
    /// The evaluated stages, in order.
    pub stages: &'a [(String, &'a StageOutput)],
    /// Published figures.
    pub thesis: &'a ThesisFigures,
}

/// Colours of the policies, in input order.
const PALETTE: [&str; 6] = [
    "#555555", "#d62728", "#2ca02c", "#1f77b4", "#9467bd", "#ff7f0e",
];
/// Colours of the sub-policies on a path (none is the end dots' red or
/// green, nor the support classes' blues).
const SUB_PALETTE: [&str; 6] = [
    "#ff7f0e", "#9467bd", "#17becf", "#8c564b", "#e377c2", "#bcbd22",
];
/// Support class colours: black, dark blue, light blue, no prediction.
const SUPPORT: [&str; 4] = ["#000000", "#1f3c88", "#7fb3ff", "#bbbbbb"];

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Axis ticks: about `n` round values covering `[lo, hi]`.
fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-9);
    let raw = span / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut v = Vec::new();
    let mut t = (lo / step).ceil() * step;
    while t <= hi + 1e-9 * span {
        v.push(t);
        t += step;
    }
    v
}

fn fmt_tick(v: f64) -> String {
    let v = if v.abs() < 1e-9 { 0.0 } else { v };
    if v.abs() >= 100.0 || (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else if (v * 10.0 - (v * 10.0).round()).abs() < 1e-9 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// One line of a line chart.
#[derive(Debug)]
struct Series {
    label: String,
    colour: &'static str,
    points: Vec<(f64, f64)>,
}

/// A line chart with axes, ticks, markers and a legend.
fn line_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    y_min_zero: bool,
) -> String {
    let (w, h) = (640.0, 360.0);
    let (l, r, t, b) = (64.0, 170.0, 36.0, 48.0);
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .collect();
    let (mut x0, mut x1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.0), a.1.max(p.0))
    });
    let (mut y0, mut y1) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.1), a.1.max(p.1))
    });
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if y_min_zero {
        y0 = y0.min(0.0);
    }
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-9 {
        y1 = y0 + 1.0;
    }
    y1 += 0.05 * (y1 - y0);
    let px = |x: f64| l + (x - x0) / (x1 - x0) * (w - l - r);
    let py = |y: f64| h - b - (y - y0) / (y1 - y0) * (h - t - b);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{}" y="20" text-anchor="middle" font-size="14">{}</text>"#,
        (l + w - r) / 2.0,
        esc(title)
    );
    for tx in ticks(x0, x1, 8) {
        let x = px(tx);
        let _ = writeln!(
            s,
            r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#e5e5e5"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            t,
            h - b,
            h - b + 16.0,
            fmt_tick(tx)
        );
    }
    for ty in ticks(y0, y1, 6) {
        let y = py(ty);
        let _ = writeln!(
            s,
            r##"<line x1="{l}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e5e5e5"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            w - r,
            l - 6.0,
            y + 4.0,
            fmt_tick(ty)
        );
    }
    let _ = writeln!(
        s,
        r##"<rect x="{l}" y="{t}" width="{:.1}" height="{:.1}" fill="none" stroke="#333"/>"##,
        w - l - r,
        h - t - b
    );
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
        (l + w - r) / 2.0,
        h - 10.0,
        esc(x_label)
    );
    let _ = writeln!(
        s,
        r#"<text transform="translate(16 {:.1}) rotate(-90)" text-anchor="middle">{}</text>"#,
        (t + h - b) / 2.0,
        esc(y_label)
    );
    for (i, se) in series.iter().enumerate() {
        let pts: Vec<String> = se
            .points
            .iter()
            .map(|(x, y)| format!("{:.1},{:.1}", px(*x), py(*y)))
            .collect();
        let _ = writeln!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2"/>"#,
            pts.join(" "),
            se.colour
        );
        for (x, y) in &se.points {
            let _ = writeln!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{}"/>"#,
                px(*x),
                py(*y),
                se.colour
            );
        }
        let ly = t + 14.0 + 18.0 * i as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{}" stroke-width="3"/><text x="{:.1}" y="{:.1}">{}</text>"#,
            w - r + 10.0,
            w - r + 30.0,
            se.colour,
            w - r + 36.0,
            ly + 4.0,
            esc(&se.label)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// Ground paths of test executions, coloured by support.
/// The test paths; `reference` (the target path of trajectory following)
/// is drawn under them in red, as thesis Fig. 5.5 draws its sinusoid, and
/// `borders` (a racetrack's, and its robot-inset ones dashed) in grey.
fn paths_svg(
    title: &str,
    episodes: &[crate::eval::EvalEpisode],
    reference: Option<&lfd_task::Trajectory>,
    borders: &[(Vec<[f64; 2]>, bool)],
    sub_policies: &[String],
) -> String {
    // A policy of several sub-policies (FPS primitives, DWL sources) is
    // drawn by the sub-policy that predicted each step; others by support.
    let by_sub = episodes
        .iter()
        .any(|e| !e.path_sub_policy.is_empty() && e.path_sub_policy.len() == e.path.len());
    // On a racetrack the goal is the finish line, drawn with the track; the
    // end dot says whether the run finished.
    let on_track = !borders.is_empty();
    // The plot is square on the left; the legend has the right margin.
    let (plot, legend_w, h) = (560.0, 210.0, 560.0);
    let w = plot + legend_w;
    let m = 40.0;
    let mut x0: f64 = -0.3;
    let mut x1: f64 = 0.3;
    let mut y0: f64 = -0.3;
    let mut y1: f64 = 0.3;
    for e in episodes {
        for p in &e.path {
            x0 = x0.min(p[0]);
            x1 = x1.max(p[0]);
            y0 = y0.min(p[1]);
            y1 = y1.max(p[1]);
        }
        if !on_track {
            x0 = x0.min(e.goal.x_m);
            x1 = x1.max(e.goal.x_m);
            y0 = y0.min(e.goal.y_m);
            y1 = y1.max(e.goal.y_m);
        }
    }
    for q in borders.iter().flat_map(|(b, _)| b) {
        x0 = x0.min(q[0]);
        x1 = x1.max(q[0]);
        y0 = y0.min(q[1]);
        y1 = y1.max(q[1]);
    }
    for q in reference.map_or(&[][..], |r| r.waypoints_world()) {
        x0 = x0.min(q.x);
        x1 = x1.max(q.x);
        y0 = y0.min(q.y);
        y1 = y1.max(q.y);
    }
    let pad = 0.3;
    let (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    let scale = ((plot - 2.0 * m) / (x1 - x0)).min((h - 2.0 * m - 20.0) / (y1 - y0));
    let px = |x: f64| m + (x - x0) * scale;
    let py = |y: f64| h - m - (y - y0) * scale;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{}" y="20" text-anchor="middle" font-size="14">{}</text>"#,
        plot / 2.0,
        esc(title)
    );
    // A 1 m grid.
    for gx in ticks(x0, x1, 8) {
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#eeeeee"/><text x="{:.1}" y="{:.1}" text-anchor="middle" fill="#888">{}</text>"##,
            px(gx),
            py(y0),
            px(gx),
            py(y1),
            px(gx),
            py(y0) + 14.0,
            fmt_tick(gx)
        );
    }
    for gy in ticks(y0, y1, 8) {
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#eeeeee"/><text x="{:.1}" y="{:.1}" text-anchor="end" fill="#888">{}</text>"##,
            px(x0),
            py(gy),
            px(x1),
            py(gy),
            px(x0) - 4.0,
            py(gy) + 4.0,
            fmt_tick(gy)
        );
    }
    if let Some(r) = reference {
        let points: Vec<String> = r
            .waypoints_world()
            .iter()
            .map(|q| format!("{:.1},{:.1}", px(q.x), py(q.y)))
            .collect();
        let _ = writeln!(
            s,
            r##"<polyline points="{}" fill="none" stroke="#d62728" stroke-width="1" stroke-dasharray="4 3"/>"##,
            points.join(" ")
        );
    }
    for (b, dashed) in borders {
        let points: Vec<String> = b
            .iter()
            .map(|q| format!("{:.1},{:.1}", px(q[0]), py(q[1])))
            .collect();
        let dash = if *dashed {
            r#" stroke-dasharray="4 3""#
        } else {
            ""
        };
        let _ = writeln!(
            s,
            r##"<polyline points="{}" fill="none" stroke="#999999" stroke-width="1"{dash}/>"##,
            points.join(" ")
        );
    }
    for e in episodes {
        // One segment per step, coloured by the class (or sub-policy) at
        // its start.
        for (k, pair) in e.path.windows(2).enumerate() {
            let c = match e.path_sub_policy.get(k) {
                Some(&i) if by_sub => {
                    if i == u8::MAX {
                        SUPPORT[3]
                    } else {
                        SUB_PALETTE[usize::from(i) % SUB_PALETTE.len()]
                    }
                }
                _ => SUPPORT[(pair[0][2] as usize).min(3)],
            };
            let _ = writeln!(
                s,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{c}" stroke-width="1.6"/>"#,
                px(pair[0][0]),
                py(pair[0][1]),
                px(pair[1][0]),
                py(pair[1][1])
            );
        }
        if let Some(end) = e.path.last() {
            let fill = match (on_track, e.success) {
                (false, _) => "#ff7f0e",
                (true, true) => "#2ca02c",
                (true, false) => "#d62728",
            };
            let _ = writeln!(
                s,
                r##"<circle cx="{:.1}" cy="{:.1}" r="2.5" fill="{fill}"/>"##,
                px(end[0]),
                py(end[1])
            );
        }
        if on_track {
            continue;
        }
        let (gx, gy, gt) = (e.goal.x_m, e.goal.y_m, e.goal.theta_rad);
        let colour = if e.success { "#2ca02c" } else { "#d62728" };
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="5" fill="none" stroke="{colour}" stroke-width="1.5"/><line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="1.5"/>"#,
            px(gx),
            py(gy),
            px(gx),
            py(gy),
            px(gx + 0.25 * gt.cos()),
            py(gy + 0.25 * gt.sin())
        );
    }
    // Start: the origin, facing +x (a track's start is its own).
    if !on_track {
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{:.1}" width="10" height="10" fill="#ff7f0e"/><line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#ff7f0e" stroke-width="2"/>"##,
            px(0.0) - 5.0,
            py(0.0) - 5.0,
            px(0.0),
            py(0.0),
            px(0.3),
            py(0.0)
        );
    }
    let mut legend: Vec<(&str, String)> = if by_sub {
        sub_policies
            .iter()
            .enumerate()
            .map(|(i, n)| {
                (
                    SUB_PALETTE[i % SUB_PALETTE.len()],
                    format!("sub-policy {n}"),
                )
            })
            .collect()
    } else {
        vec![
            (SUPPORT[0], "black: l < mu + sigma".into()),
            (SUPPORT[1], "dark blue: < mu + 3 sigma".into()),
            (SUPPORT[2], "light blue: weakly supported".into()),
        ]
    };
    if on_track {
        legend.push(("#2ca02c", "end dot: finished".into()));
        legend.push(("#d62728", "end dot: did not finish".into()));
        legend.push(("#999999", "track borders; dashed: inset 0.3 m".into()));
    } else {
        legend.push(("#2ca02c", "goal (heading tick), reached".into()));
        legend.push(("#d62728", "goal, missed".into()));
        legend.push(("#ff7f0e", "start square, end dots".into()));
    }
    legend.push((SUPPORT[3], "grey: no prediction".into()));
    if reference.is_some() {
        legend.push(("#d62728", "dashed red: target path".into()));
    }
    for (i, (c, label)) in legend.iter().enumerate() {
        let y = 40.0 + 16.0 * i as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="{c}" stroke-width="3"/><text x="{:.1}" y="{:.1}">{}</text>"#,
            plot,
            plot + 18.0,
            plot + 24.0,
            y + 4.0,
            esc(label)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// Wilson score interval (95 %) of `k` successes in `n`, in percent.
fn wilson_percent(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 100.0);
    }
    let (k, n, z) = (k as f64, n as f64, 1.959_964);
    let p = k / n;
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    (
        100.0 * (centre - half).max(0.0),
        100.0 * (centre + half).min(1.0),
    )
}

/// A stage's label in a report: a reference controller's description, the
/// thesis table's label, or the stage name.
pub(crate) fn label_of(thesis: &ThesisFigures, stage: &str) -> String {
    if let Some(l) = thesis.labels.get(stage) {
        return l.clone();
    }
    if let Some(r) = stage
        .strip_prefix("reference:")
        .and_then(|n| n.parse::<lfd_world::ReferencePolicy>().ok())
    {
        return format!("Reference: {}", r.description());
    }
    thesis
        .labels
        .get(stage)
        .cloned()
        .unwrap_or_else(|| stage.to_owned())
}

/// The output of the evaluated stage `stage`, if the report reads it (a
/// reference controller has none).
fn output_of<'a>(input: &ReportInput<'a>, stage: &str) -> Option<&'a StageOutput> {
    input
        .stages
        .iter()
        .find(|(n, _)| n == stage)
        .map(|(_, o)| *o)
}

/// A table row's `practice runs | demonstrations | annotations | points`
/// cells for a final policy, dashes for a reference controller.
fn count_cells(input: &ReportInput<'_>, e: &EvalEntry) -> String {
    if e.reference.is_some() {
        return "- | - | - | -".to_owned();
    }
    let (runs, demos, anns) =
        output_of(input, &e.stage).map_or((0, 0, 0), |o| counts(input.pipeline, &e.stage, o));
    format!("{runs} | {demos} | {anns} | {}", e.points)
}

/// Demonstrations and annotations behind a stage's final policy.
fn counts(pipeline: &Pipeline, stage: &str, out: &StageOutput) -> (usize, usize, usize) {
    let practice_runs = out.runs.len();
    let demo_runs = out
        .runs
        .iter()
        .filter(|r| r.improvement == Improvement::Demonstration)
        .count();
    // Demonstrations: the base datasets' episodes are not known here
    // without reading them; count the base train stage's demonstrations
    // from the pipeline file.
    let base_demos = base_demonstrations(pipeline, stage);
    (practice_runs, base_demos + demo_runs, out.annotations.len())
}

fn base_demonstrations(pipeline: &Pipeline, stage: &str) -> usize {
    let find = |n: &str| pipeline.stages.iter().find(|s| s.name() == n);
    let mut train = stage.to_owned();
    if let Some(StageSpec::Practice { inputs, .. }) = find(stage) {
        train = inputs.first().cloned().unwrap_or_default();
    }
    let mut total = 0;
    if let Some(StageSpec::Train { inputs, .. }) = find(&train) {
        for conv in inputs {
            if let Some(StageSpec::Convert { inputs, .. }) = find(conv) {
                for demo in inputs {
                    if let Some(StageSpec::Demonstrate {
                        goals,
                        starts,
                        seed,
                        ..
                    }) = find(demo)
                    {
                        total += Pipeline::starts(goals, *starts, *seed).map_or(0, |s| s.len());
                    }
                }
            }
        }
    }
    total
}

/// `0.0123 (episode)`, with the grid bound it sits on, if any.
fn bandwidth_cell(f: &crate::fit::FitReport) -> String {
    if f.loocv.is_empty() && !f.sub_policies.is_empty() {
        return "per sub-policy".to_owned();
    }
    let edge = if f.bandwidth_at_upper_edge {
        ", upper bound"
    } else if f.bandwidth_at_lower_edge {
        ", lower bound"
    } else {
        ""
    };
    format!("{:.4} ({}{edge})", f.bandwidth, f.loocv_unit)
}

/// The LOOCV h cell of a stage's final policy (its fit beside its bundle),
/// `-` when there is none.
fn bandwidth_of(out: Option<&StageOutput>) -> String {
    out.and_then(|o| o.bundle.as_ref())
        .and_then(|b| b.parent())
        .and_then(|d| crate::fit::read_fit(&d.join("fit.json")).ok())
        .map_or_else(|| "-".to_owned(), |f| bandwidth_cell(&f))
}

fn has_thesis_source(t: &ThesisFigures) -> bool {
    !t.success_percent.is_empty() && !t.source.is_empty()
}

/// One evaluate stage's table of final policies (and references), and the
/// paired comparisons of its learned policies.
fn final_table(
    md: &mut String,
    input: &ReportInput<'_>,
    stage_name: &str,
    entries: &[EvalEntry],
) -> Result<(), Error> {
    let finals: Vec<&EvalEntry> = entries.iter().filter(|e| e.final_policy).collect();
    let Some(first) = finals.first() else {
        return Ok(());
    };
    if first.summary.mean_precision_m2.is_some() {
        return trajectory_table(md, input, stage_name, &finals);
    }
    if first.summary.mean_min_ball_distance_m.is_some() {
        return ball_table(md, input, stage_name, &finals);
    }
    if first.summary.mean_completion_percent.is_some() {
        return track_table(md, input, stage_name, &finals);
    }
    let t = read_eval(&input.out_dir.join(&first.report))?.test;
    let set = match t.kind {
        lfd_world::GoalSetKind::Dev => "development",
        _ => "test",
    };
    let _ = writeln!(
        md,
        "## Final policies on the {} {set} goals of seed {} (`{stage_name}`)\n",
        t.goals, t.seed
    );
    let has_thesis = !input.thesis.success_percent.is_empty();
    let _ = write!(
        *md,
        "| policy | practice runs | demonstrations | annotations | points | success | 95 % interval |"
    );
    if has_thesis {
        let _ = write!(*md, " thesis success |");
    }
    let _ = writeln!(
        *md,
        " mean position error (m) | mean heading error (rad) | mean time (s) | support black / dark / light (%) | LOOCV h |"
    );
    let _ = write!(*md, "|---|---:|---:|---:|---:|---:|---:|");
    if has_thesis {
        let _ = write!(*md, "---:|");
    }
    let _ = writeln!(*md, "---:|---:|---:|---|---:|");
    for e in &finals {
        let out = output_of(input, &e.stage);
        let cells = count_cells(input, e);
        let s = &e.summary;
        let (lo, hi) = wilson_percent(s.successes, s.episodes);
        let _ = write!(
            *md,
            "| {} | {cells} | {:.0} % ({}/{}) | {lo:.0}-{hi:.0} % |",
            label_of(input.thesis, &e.stage),
            s.success_percent,
            s.successes,
            s.episodes
        );
        if has_thesis {
            match input.thesis.success_percent.get(&e.stage) {
                Some(v) => {
                    let _ = write!(*md, " {v:.0} % |");
                }
                None => {
                    let _ = write!(*md, " |");
                }
            }
        }
        let bandwidth = bandwidth_of(out);
        let support = if e.reference.is_some() {
            "-".to_owned()
        } else {
            format!(
                "{:.0} / {:.0} / {:.0}",
                100.0 * s.support_fractions[0],
                100.0 * s.support_fractions[1],
                100.0 * s.support_fractions[2]
            )
        };
        let _ = writeln!(
            *md,
            " {:.3} | {:.3} | {:.1} | {support} | {bandwidth} |",
            s.mean_position_error_m, s.mean_heading_error_rad, s.mean_duration_s,
        );
    }
    let _ = writeln!(*md);
    paired_comparisons(md, input, &finals)?;
    Ok(())
}

/// Trajectory following: one evaluate stage's final policies beside the
/// teacher's demonstration, with thesis Table 5.2's times.
fn trajectory_table(
    md: &mut String,
    input: &ReportInput<'_>,
    stage_name: &str,
    finals: &[&EvalEntry],
) -> Result<(), Error> {
    let p = input.pipeline;
    let t = read_eval(&input.out_dir.join(&finals[0].report))?.test;
    let _ = writeln!(
        md,
        "## Final policies along the sinusoid: {} runs each, noise seed {} (`{stage_name}`)\n",
        t.goals, t.seed
    );
    let thesis = &input.thesis.execution_time_s;
    let _ = writeln!(
        md,
        "| policy | practice runs | demonstrations | annotations | points | end reached | \
         execution time (s), mean ± sd | thesis time (s) | precision (m^2), mean ± sd | \
         point turns, mean ± sd | support black / dark / light (%) | LOOCV h |"
    );
    let _ = writeln!(
        md,
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|"
    );
    // The teacher's demonstration(s), as the thesis's "Teacher Demo" bar.
    for s in &p.stages {
        let super::spec::StageSpec::Demonstrate { name, .. } = s else {
            continue;
        };
        let Some((_, out)) = input.stages.iter().find(|(n, _)| n == name) else {
            continue;
        };
        let mut time = Vec::new();
        let mut precision = Vec::new();
        let mut turns = Vec::new();
        for log in &out.logs {
            let f = super::run::demo_figures_file(log);
            let Ok(text) = std::fs::read_to_string(&f) else {
                continue;
            };
            let v: serde_json::Value =
                serde_json::from_str(&text).map_err(|e| Error::bad(&f, e.to_string()))?;
            let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
            if let (Some(a), Some(b), Some(c)) = (
                num("execution_time_s"),
                num("precision_m2"),
                num("point_turns"),
            ) {
                time.push(a);
                precision.push(b);
                turns.push(c);
            }
        }
        if time.is_empty() {
            continue;
        }
        let ((tm, ts), (pm, ps), (km, ks)) = (mean_sd(&time), mean_sd(&precision), mean_sd(&turns));
        let _ = writeln!(
            md,
            "| {} | - | {} | - | - | - | {tm:.2} ± {ts:.2} | {} | {pm:.4} ± {ps:.4} | {km:.1} ± {ks:.1} | - | - |",
            label_of(input.thesis, name),
            time.len(),
            thesis
                .get(name.as_str())
                .map_or_else(String::new, |v| format!("{v:.2}")),
        );
    }
    for e in finals {
        let out = output_of(input, &e.stage);
        let cells = count_cells(input, e);
        let r = read_eval(&input.out_dir.join(&e.report))?;
        let time: Vec<f64> = r.episodes.iter().map(|x| x.duration_s).collect();
        let precision: Vec<f64> = r.episodes.iter().filter_map(|x| x.precision_m2).collect();
        let turns: Vec<f64> = r
            .episodes
            .iter()
            .filter_map(|x| x.point_turns.map(|k| k as f64))
            .collect();
        let ((tm, ts), (pm, ps), (km, ks)) = (mean_sd(&time), mean_sd(&precision), mean_sd(&turns));
        let s = &e.summary;
        let bandwidth = bandwidth_of(out);
        let _ = writeln!(
            md,
            "| {} | {cells} | {}/{} | {tm:.2} ± {ts:.2} | {} | {pm:.4} ± {ps:.4} | {km:.1} ± {ks:.1} | {:.0} / {:.0} / {:.0} | {bandwidth} |",
            label_of(input.thesis, &e.stage),
            s.successes,
            s.episodes,
            thesis
                .get(e.stage.as_str())
                .map_or_else(String::new, |v| format!("{v:.2}")),
            100.0 * s.support_fractions[0],
            100.0 * s.support_fractions[1],
            100.0 * s.support_fractions[2],
        );
    }
    let _ = writeln!(
        md,
        "\nExecution time: from the first to the last step; a run that never reaches the end \
         of the path stops at the 30 s limit and counts 30 s. End reached: the true pose within \
         0.3 m of the path's end. Precision: mean squared distance of the true path to the \
         sinusoid (thesis line 1065). Point turns: runs of at least 10 steps turning on the \
         spot (|v| < 0.05 m/s, |omega| > 0.1 rad/s, measured speeds).\n"
    );
    Ok(())
}

/// The evaluation reports of `finals`, in order.
fn final_reports(
    input: &ReportInput<'_>,
    finals: &[&EvalEntry],
) -> Result<Vec<crate::eval::EvalReport>, Error> {
    finals
        .iter()
        .map(|e| read_eval(&input.out_dir.join(&e.report)))
        .collect()
}

/// Ball interception: one evaluate stage's final policies and the teacher
/// on the test starts, beside thesis Table 3.2 (success, and execution time
/// on the starts every row intercepted), then the paired comparisons.
fn ball_table(
    md: &mut String,
    input: &ReportInput<'_>,
    stage_name: &str,
    finals: &[&EvalEntry],
) -> Result<(), Error> {
    let reports = final_reports(input, finals)?;
    let t = reports[0].test;
    let _ = writeln!(
        md,
        "## Final policies on the {} test starts of seed {} (`{stage_name}`, thesis Table 3.2)\n",
        t.goals, t.seed
    );
    // The starts every row intercepted (thesis 3.2.2.2: "only those runs in
    // which *all* policies were successful are compared").
    let common = crate::eval::common_interception_times(&reports.iter().collect::<Vec<_>>());
    let solved_by_all = common.as_ref().map_or(0, |c| c.starts_solved_by_all);
    let thesis_success = &input.thesis.success_percent;
    let thesis_time = &input.thesis.execution_time_s;
    let _ = writeln!(
        md,
        "| policy | practice rounds | demonstrations | critiques | points | success | 95 % interval | \
         thesis success | mean time on the {solved_by_all} starts all intercepted (s) | thesis time (s) | \
         mean time of all its interceptions (s) | closest approach (m) |"
    );
    let _ = writeln!(
        md,
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for (k, e) in finals.iter().enumerate() {
        let cells = count_cells(input, e);
        let s = &e.summary;
        let (lo, hi) = wilson_percent(s.successes, s.episodes);
        let time = common
            .as_ref()
            .and_then(|c| c.mean_execution_time_s.as_ref())
            .map_or_else(|| "-".to_owned(), |t| format!("{:.2}", t[k]));
        let cell = |m: &std::collections::BTreeMap<String, f64>, unit: &str, digits: usize| {
            m.get(e.stage.as_str())
                .map_or_else(String::new, |v| format!("{v:.digits$}{unit}"))
        };
        let _ = writeln!(
            md,
            "| {} | {cells} | {:.0} % ({}/{}) | {lo:.0}-{hi:.0} % | {} | {time} | {} | {} | {:.3} |",
            label_of(input.thesis, &e.stage),
            s.success_percent,
            s.successes,
            s.episodes,
            cell(thesis_success, " %", 0),
            cell(thesis_time, "", 2),
            s.mean_success_time_s
                .map_or_else(|| "-".to_owned(), |v| format!("{v:.2}")),
            s.mean_min_ball_distance_m.unwrap_or(f64::NAN),
        );
    }
    let _ = writeln!(
        md,
        "\nSuccess: the robot came within 0.01 m of the ball (on the swept distance between \
         steps) with both on the 5 m field (thesis 3.2.1.3), scored on the true poses. A run \
         ends on the interception, when the ball or the robot leaves the field, or after 10 s. \
         Execution time: from the first step to the interception; as in Table 3.2 it is \
         compared only on the starts every row intercepted, since a miss that ends off the \
         field is not comparable. Paired comparisons use the same starts.\n"
    );
    paired_comparisons(md, input, finals)?;
    Ok(())
}

/// Racetrack: one evaluate stage's final policies (thesis Table 7.2's
/// policies where the stage names them) with completion and speed, mean
/// and spread over the test runs, beside the thesis's (Fig. 7.2), then the
/// paired comparisons of finishing, then each `dwl` practice stage's
/// weights over practice (Figs. 7.3, 7.4).
fn track_table(
    md: &mut String,
    input: &ReportInput<'_>,
    stage_name: &str,
    finals: &[&EvalEntry],
) -> Result<(), Error> {
    let reports = final_reports(input, finals)?;
    let t = reports[0].test;
    let generated = input.pipeline.generated_tracks_of(stage_name);
    // The chapter 6 racetrack (FPS) reads against Tables 6.2 and 6.3.
    let camera = input.pipeline.world.task == lfd_task::RacetrackCamera::NAME;
    if generated > 0 {
        let _ = writeln!(
            md,
            "## Generalisation: the final policies on {generated} generated tracks, {} runs in \
             all, seed {} (`{stage_name}`; not measured in the thesis)\n\n\
             Tracks drawn by `lfd track generate` (default options: straights of 1-3 m, arcs of \
             1.2-3 m radius turning 30-120 degrees either way, 1.5 m wide) at the length of the \
             world's track, track k from seed `derive_seed({}, \"generated-track\", k)`; no \
             practice run saw them. The runs are shared out evenly over the tracks.\n",
            t.goals, t.seed, t.seed
        );
    } else if camera {
        let on = match input.pipeline.stage(stage_name).and_then(|s| s.track()) {
            Some(file) => format!(
                "the primitive subset `{}` (thesis Table 6.2, Figs. 6.3 and 6.4)",
                crate::files::file_name(Path::new(file))
            ),
            None => "the full track (thesis Table 6.3, Figs. 6.6 and 6.7)".to_owned(),
        };
        let _ = writeln!(
            md,
            "## Final policies on {} test runs of {on}, noise seed {} (`{stage_name}`)\n",
            t.goals, t.seed
        );
    } else {
        let _ = writeln!(
            md,
            "## Final policies on {} test runs of the track, noise seed {} (`{stage_name}`, \
             thesis Table 7.2 and Fig. 7.2)\n",
            t.goals, t.seed
        );
    }
    let thesis_of = |e: &EvalEntry, f: &dyn Fn(&ThesisFigures, &str) -> Option<String>| {
        // The thesis measured its own track only.
        f(input.thesis, e.stage.as_str())
            .filter(|_| generated == 0)
            .unwrap_or_default()
    };
    let thesis_speed = |t: &ThesisFigures, s: &str| {
        t.speed_mps
            .get(s)
            .map(|[m, sd]| format!("{m:.2} ± {sd:.2}"))
    };
    if camera {
        let _ = writeln!(
            md,
            "| policy | points | finished | completion (%), mean ± sd | thesis (%) | speed \
             (m/s), mean ± sd | thesis speed (m/s) | max speed (m/s) | max turn (rad/s) | time, \
             finished runs (s) | thesis time (s) | left the track | stopped | out of time |"
        );
        let _ = writeln!(
            md,
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
        );
    } else {
        let _ = writeln!(
            md,
            "| policy | points | finished | completion (%), mean ± sd | speed (m/s), mean ± sd | \
             thesis speed (m/s) | left the track | out of time |"
        );
        let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|");
    }
    for (e, r) in finals.iter().zip(&reports) {
        let completion: Vec<f64> = r
            .episodes
            .iter()
            .filter_map(|x| x.completion_percent)
            .collect();
        let speed: Vec<f64> = r.episodes.iter().filter_map(|x| x.mean_speed_mps).collect();
        let (cm, cs) = mean_sd(&completion);
        let (vm, vs) = mean_sd(&speed);
        // The track sensor stops a run that leaves the track (and the
        // camera one that stops moving: stopped, not finished, on the
        // track); the core ends it at the finish.
        let stopped_here = |x: &&crate::eval::EvalEpisode| x.end == "stop_request" && !x.success;
        let stopped_moving = r
            .episodes
            .iter()
            .filter(stopped_here)
            .filter(|x| x.left_track == Some(false))
            .count();
        let left = r.episodes.iter().filter(stopped_here).count() - stopped_moving;
        let timeout = r
            .episodes
            .iter()
            .filter(|x| x.end == "max_duration")
            .count();
        let speed_cell = thesis_of(e, &thesis_speed);
        if camera {
            let maxes: Vec<[f64; 2]> = r.episodes.iter().filter_map(|x| x.max_speeds).collect();
            let (mv, _) = mean_sd(&maxes.iter().map(|m| m[0]).collect::<Vec<_>>());
            let (mw, _) = mean_sd(&maxes.iter().map(|m| m[1]).collect::<Vec<_>>());
            let times: Vec<f64> = r
                .episodes
                .iter()
                .filter(|x| x.success)
                .filter_map(|x| x.execution_time_s)
                .collect();
            let time = if times.is_empty() {
                "-".to_owned()
            } else {
                let (tm, ts) = mean_sd(&times);
                format!("{tm:.2} ± {ts:.2}")
            };
            let _ = writeln!(
                md,
                "| {} | {} | {}/{} | {cm:.1} ± {cs:.1} | {} | {vm:.2} ± {vs:.2} | {speed_cell} | \
                 {mv:.2} | {mw:.2} | {time} | {} | {left} | {stopped_moving} | {timeout} |",
                label_of(input.thesis, &e.stage),
                e.points,
                e.summary.successes,
                e.summary.episodes,
                thesis_of(e, &|t, s| t
                    .success_percent
                    .get(s)
                    .map(|v| format!("{v:.2}"))),
                thesis_of(e, &|t, s| t
                    .execution_time_s
                    .get(s)
                    .map(|v| format!("{v:.2}"))),
            );
        } else {
            let _ = writeln!(
                md,
                "| {} | {} | {}/{} | {cm:.1} ± {cs:.1} | {vm:.3} ± {vs:.3} | {speed_cell} | \
                 {left} | {timeout} |",
                label_of(input.thesis, &e.stage),
                e.points,
                e.summary.successes,
                e.summary.episodes,
            );
        }
    }
    if camera {
        let _ = writeln!(
            md,
            "\nFinished: reached the finish line on the true pose. The control core ends a run \
             when it sees the finish on odometry, so by the odometry's drift a run may end just \
             short of the line (not finished, 98-100 % completed). Completion: the furthest point \
             on the track (or subset) the run reached, over its length, on the true poses \
             (thesis 6.2.1.3, \"Success\"). Speed: the mean executed translational speed up to \
             the finish or the first step off the track; max speed and max turn: the largest \
             measured translational speed and turn rate of a run, averaged over the runs \
             (Table 6.3's \"max\" columns). Time: execution time of the finished runs only \
             (\"Efficiency\", computed for successful executions exclusively). A run ends at \
             the finish, off the track, when the robot stops moving (below 0.05 m/s for 1 s: \
             the task's second failure, line 1422) or at the 60 s limit. Every run starts at the \
             start of its track; test runs differ in their noise seeds only, drawn from their \
             own stream.\n"
        );
    } else {
        let _ = writeln!(
            md,
            "\nFinished: reached the finish line on the true pose (the task's success). The \
             control core ends a run when it sees the finish on odometry: by the odometry's drift \
             it may end a run 1-2 % short of the line (not finished, about 98-99 % completed) or \
             miss a run's finish, which then drives on until it leaves the track beyond the \
             finish (stopped by the range-finder node, counted as finished) or reaches the 60 s \
             limit (out of time). Completion: the furthest point on the track the run reached, \
             over the track's length, on the true poses (thesis 7.2.1.3). Speed: the mean \
             executed translational speed up to the finish or the first step off the track. \
             Every run starts at the track's start; test runs differ in their noise seeds only, \
             drawn from their own stream. `STAGE:equal` is the stage's final policy with equal \
             source weights (All Equal), `STAGE:source:NAME` its one source alone (Source Demo, \
             FeedbackP, FeedbackC).\n"
        );
    }
    paired_comparisons(md, input, finals)?;
    for (name, out) in input.stages {
        let runs: Vec<&super::outputs::PracticeRun> =
            out.runs.iter().filter(|r| r.weights.is_some()).collect();
        let Some(last) = runs.last().and_then(|r| r.weights.as_ref()) else {
            continue;
        };
        let _ = writeln!(
            md,
            "### Source weights over the practice of `{name}` (thesis Figs. 7.3 and 7.4)\n"
        );
        let _ = writeln!(
            md,
            "Each practice run: its completion and speed as `lfd dwl update` read them (the \
             reward's inputs), then each source's normalized weight `w / sum w` and its share \
             of the points after the run's feedback. Sources appear with their first point.\n"
        );
        let names = &last.sources;
        let mut head = "| run | completion (%) | speed (m/s) |".to_owned();
        let mut rule = "|---:|---:|---:|".to_owned();
        for n in names {
            head.push_str(&format!(" {n} weight | {n} points |"));
            rule.push_str("---:|---:|");
        }
        let _ = writeln!(md, "{head}\n{rule}");
        for r in &runs {
            let Some(w) = &r.weights else { continue };
            let normalized = w.normalized();
            let all_points: u64 = w.points.iter().sum();
            let mut row = format!(
                "| {} | {:.1} | {:.3} |",
                r.run,
                100.0 * w.completion,
                w.mean_speed_mps
            );
            for n in names {
                match w.sources.iter().position(|s| s == n) {
                    Some(i) => row.push_str(&format!(
                        " {:.3} | {:.0} % |",
                        normalized[i],
                        100.0 * w.points[i] as f64 / all_points.max(1) as f64
                    )),
                    None => row.push_str(" - | - |"),
                }
            }
            let _ = writeln!(md, "{row}");
        }
        let favoured = last
            .log_weights
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| last.sources[i].as_str())
            .unwrap_or("-");
        let _ = writeln!(
            md,
            "\nAfter the last run the weights favour `{favoured}`; the thesis's came to favour \
             FeedbackC (`feedback_c`, Fig. 7.3).\n"
        );
    }
    Ok(())
}

/// Ball interception: practice-round success before and after feedback per
/// block of rounds (thesis Table 3.1), for each practice stage that
/// re-executed its rounds.
fn practice_blocks_table(md: &mut String, input: &ReportInput<'_>) {
    let thesis = &input.thesis.practice_blocks;
    for (name, out) in input.stages {
        let rounds: Vec<(bool, bool)> = out
            .runs
            .iter()
            .filter_map(|r| Some((r.outcome.as_ref()?.success, r.rerun.as_ref()?.success)))
            .collect();
        if rounds.is_empty() || rounds.len() != out.runs.len() {
            continue;
        }
        let block = match input.pipeline.stages.iter().find(|s| s.name() == name) {
            Some(StageSpec::Practice { snapshot_every, .. }) => (*snapshot_every).max(1),
            _ => 20,
        };
        let _ = writeln!(
            md,
            "### Practice rounds of {}: success before and after feedback (thesis Table 3.1)\n\n\
             Each round executes a practice start with the policy before its critique (pre), \
             then, when the critique changed the policy, the same start again with the updated \
             policy (post; a round with nothing flagged counts its own run). The practice starts \
             come from their own seeded stream, never the test set's.\n",
            label_of(input.thesis, name)
        );
        let _ = writeln!(
            md,
            "| rounds | pre-feedback success | post-feedback success | thesis pre | thesis post |\n|---|---:|---:|---:|---:|"
        );
        let pct = |v: &[(bool, bool)], post: bool| {
            let k = v.iter().filter(|(a, b)| if post { *b } else { *a }).count();
            100.0 * k as f64 / v.len().max(1) as f64
        };
        for (k, chunk) in rounds.chunks(block).enumerate() {
            let (first, last) = (k * block + 1, k * block + chunk.len());
            let th = thesis.iter().find(|b| b.first == first && b.last == last);
            let _ = writeln!(
                md,
                "| {first}-{last} | {:.1} % | {:.1} % | {} | {} |",
                pct(chunk, false),
                pct(chunk, true),
                th.map_or_else(String::new, |b| format!("{:.1} %", b.pre_percent)),
                th.map_or_else(String::new, |b| format!("{:.1} %", b.post_percent)),
            );
        }
        let mean = |f: fn(&super::spec::PracticeBlockFigures) -> f64| {
            (!thesis.is_empty())
                .then(|| thesis.iter().map(f).sum::<f64>() / thesis.len() as f64)
                .map_or_else(String::new, |v| format!("{v:.1} %"))
        };
        let _ = writeln!(
            md,
            "| all {} | {:.1} % | {:.1} % | {} | {} |\n",
            rounds.len(),
            pct(&rounds, false),
            pct(&rounds, true),
            mean(|b| b.pre_percent),
            mean(|b| b.post_percent),
        );
    }
}

/// Successes of two evaluations goal by goal: (both, first only, second
/// only, neither). `None` when they did not run the same goals.
pub(crate) fn paired_counts(
    a: &crate::eval::EvalReport,
    b: &crate::eval::EvalReport,
) -> Option<[u64; 4]> {
    if a.test != b.test || a.episodes.len() != b.episodes.len() {
        return None;
    }
    let mut c = [0u64; 4];
    for (x, y) in a.episodes.iter().zip(&b.episodes) {
        if x.goal != y.goal {
            return None;
        }
        c[match (x.success, y.success) {
            (true, true) => 0,
            (true, false) => 1,
            (false, true) => 2,
            (false, false) => 3,
        }] += 1;
    }
    Some(c)
}

/// Every pair of learned final policies on the same goals: who succeeded
/// where the other failed, and McNemar's exact p-value.
fn paired_comparisons(
    md: &mut String,
    input: &ReportInput<'_>,
    finals: &[&EvalEntry],
) -> Result<(), Error> {
    let learned: Vec<&EvalEntry> = finals
        .iter()
        .copied()
        .filter(|e| e.reference.is_none())
        .collect();
    if learned.len() < 2 {
        return Ok(());
    }
    let reports = learned
        .iter()
        .map(|e| read_eval(&input.out_dir.join(&e.report)))
        .collect::<Result<Vec<_>, _>>()?;
    let _ = writeln!(
        md,
        "Paired on the same goals: \"A only\" counts goals A reached and B missed.\n\n\
         | A | B | both | A only | B only | neither | A - B (points of %) | McNemar p |\n\
         |---|---|---:|---:|---:|---:|---:|---:|"
    );
    for i in 0..learned.len() {
        for j in i + 1..learned.len() {
            let Some(c) = paired_counts(&reports[i], &reports[j]) else {
                continue;
            };
            let n = c.iter().sum::<u64>().max(1) as f64;
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {:+.1} | {} |",
                label_of(input.thesis, &learned[i].stage),
                label_of(input.thesis, &learned[j].stage),
                c[0],
                c[1],
                c[2],
                c[3],
                100.0 * (c[1] as f64 - c[2] as f64) / n,
                crate::stats::format_p(crate::stats::mcnemar_exact(c[1], c[2]))
            );
        }
    }
    let _ = writeln!(md);
    Ok(())
}

/// Writes `report.md` and its plots into `input.dir`; returns the files.
pub fn write_report(input: &ReportInput<'_>) -> Result<Vec<PathBuf>, Error> {
    let dir = input.dir;
    let mut files = Vec::new();
    let mut md = String::new();
    let p = input.pipeline;
    let _ = writeln!(md, "# {}\n", input.title);
    let evals: &[EvalEntry] = input.tables.first().map_or(&[], |(_, e)| e.as_slice());
    let test = evals
        .first()
        .and_then(|e| read_eval(&input.out_dir.join(&e.report)).ok());
    let _ = writeln!(
        md,
        "Made by `lfd pipeline run` of `{}` ({}, git {}). World: `{}` task on a simulated `{}` \
         with noise level {}; every simulated run was written as an MCAP log in the robot's \
         format and converted by the same `convert` step as robot logs (their metadata names the \
         git commit, so the logs' hashes, which seed the feedback teacher's selection jitter, \
         differ between commits).{}\n",
        crate::files::file_name(&p.file),
        crate::STAMP_VERSION,
        lfd_log::GIT_HASH,
        p.world.task,
        p.world.profile,
        p.world.noise_level,
        test.as_ref().map_or_else(String::new, |t| format!(
            " Test set of the curves and paths: {} goals from seed {} (never used for feedback \
             or for any choice).",
            t.test.goals, t.test.seed
        ))
    );

    // A table of final policies per evaluate stage, then paired comparisons.
    for (stage_name, entries) in input.tables {
        final_table(&mut md, input, stage_name, entries)?;
    }
    let _ = writeln!(
        md,
        "LOOCV h: the final policy's kernel bandwidth (scaled units) and what its \
         cross-validation left out (`episode`: a whole demonstration or one execution's \
         feedback; `point`: one point); \"lower bound\" or \"upper bound\" marks a bandwidth at \
         an end of the searched grid, where a narrower or wider one might have scored better."
    );
    let follows = p.world.task == lfd_task::TrajectoryFollowing::NAME;
    let ball = p.world.task == lfd_task::BallInterception::NAME;
    let track = p.world.task == lfd_task::RacetrackRanges::NAME;
    if !follows && !ball {
        let _ = writeln!(
            md,
            "\nSuccess: final position error below 1.0 m and heading error below pi/2, from the \
         true pose; the interval is the Wilson 95 % score interval of the success count (a \
         25-goal test set cannot tell apart rates a few goals apart). Reference rows are \
         programmed controllers on the same goals (`lfd_world::ReferencePolicy`): they show \
         how lenient the success test is. Paired comparisons use the same goals and noise \
         seeds for both policies: McNemar's exact test counts only the goals where exactly \
         one of the two succeeded. These are the numbers this run produced; nothing was tuned \
         against a test set, and no calibration was needed, so no development-set (`dev`) \
         goals were drawn.\n"
        );
    }
    if has_thesis_source(input.thesis) {
        let _ = writeln!(md, "Thesis figures: {}.\n", input.thesis.source);
    }

    // Learning curves.
    let finals: Vec<&EvalEntry> = evals.iter().filter(|e| e.final_policy).collect();
    let mut stages: Vec<&str> = Vec::new();
    for e in evals {
        if e.reference.is_none() && !stages.contains(&e.stage.as_str()) {
            stages.push(&e.stage);
        }
    }
    let by_runs = |e: &EvalEntry| e.run as f64;
    let by_points = |e: &EvalEntry| e.points as f64;
    let curve = |x: &dyn Fn(&EvalEntry) -> f64, f: &dyn Fn(&EvalEntry) -> f64| -> Vec<Series> {
        stages
            .iter()
            .enumerate()
            .filter_map(|(i, st)| {
                let mut pts: Vec<(f64, f64)> = evals
                    .iter()
                    .filter(|e| e.stage == *st)
                    .map(|e| (x(e), f(e)))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                (pts.len() > 1).then(|| Series {
                    label: label_of(input.thesis, st),
                    colour: PALETTE[i % PALETTE.len()],
                    points: pts,
                })
            })
            .collect()
    };
    // References (the ball study's teacher, the positioning controllers)
    // as flat lines over the practice runs, as thesis Fig. 3.5 draws its
    // teacher.
    let mut success_curves = curve(&by_runs, &|e| e.summary.success_percent);
    let last_run = evals.iter().map(|e| e.run).max().unwrap_or(0) as f64;
    if !success_curves.is_empty() && last_run > 0.0 {
        for (k, e) in evals.iter().filter(|e| e.reference.is_some()).enumerate() {
            let y = e.summary.success_percent;
            success_curves.push(Series {
                label: label_of(input.thesis, &e.stage),
                colour: PALETTE[(stages.len() + k) % PALETTE.len()],
                points: vec![(0.0, y), (last_run, y)],
            });
        }
    }
    let no_goal = ball || track;
    let goal_errors = |f: &dyn Fn(&EvalEntry) -> f64| {
        if no_goal {
            Vec::new()
        } else {
            curve(&by_runs, f)
        }
    };
    let track_curve = |f: &dyn Fn(&EvalEntry) -> Option<f64>| {
        if track {
            curve(&by_runs, &|e| f(e).unwrap_or(f64::NAN))
        } else {
            Vec::new()
        }
    };
    // Fig. 7.3: each source's normalized weight after every practice run
    // of a `dwl` practice stage.
    let mut weight_curves = Vec::new();
    for (name, out) in input.stages {
        let Some(last) = out.runs.iter().rev().find_map(|r| r.weights.as_ref()) else {
            continue;
        };
        for (k, source) in last.sources.iter().enumerate() {
            let points: Vec<(f64, f64)> = out
                .runs
                .iter()
                .filter_map(|r| {
                    let w = r.weights.as_ref()?;
                    let i = w.sources.iter().position(|s| s == source)?;
                    Some((r.run as f64, w.normalized()[i]))
                })
                .collect();
            weight_curves.push(Series {
                label: format!("{name}: {source}"),
                colour: PALETTE[(k + 1) % PALETTE.len()],
                points,
            });
        }
    }
    let goal_errors_by_points = |f: &dyn Fn(&EvalEntry) -> f64| {
        if no_goal {
            Vec::new()
        } else {
            curve(&by_points, f)
        }
    };
    let charts = [
        (
            "curve-success.svg",
            if ball {
                "Test-set interceptions over practice rounds (thesis Fig. 3.5)"
            } else {
                "Test-set success over practice runs"
            },
            "practice runs",
            "success (%)",
            success_curves,
        ),
        (
            "curve-position-error.svg",
            "Test-set mean position error (thesis Fig. 5.8, left)",
            "practice runs",
            "position error (m)",
            goal_errors(&|e| e.summary.mean_position_error_m),
        ),
        (
            "curve-heading-error.svg",
            "Test-set mean heading error (thesis Fig. 5.8, right)",
            "practice runs",
            "heading error (rad)",
            goal_errors(&|e| e.summary.mean_heading_error_rad),
        ),
        (
            "curve-completion.svg",
            "Test-set track completion over practice runs (thesis Fig. 7.4, left)",
            "practice runs",
            "completion (%)",
            track_curve(&|e| e.summary.mean_completion_percent),
        ),
        (
            "curve-speed.svg",
            "Test-set mean speed over practice runs (thesis Fig. 7.4, right)",
            "practice runs",
            "speed (m/s)",
            track_curve(&|e| e.summary.mean_speed_mps),
        ),
        (
            "curve-source-weights.svg",
            "Source weights w / sum w after each practice run (thesis Fig. 7.3)",
            "practice runs",
            "normalized weight",
            weight_curves,
        ),
        (
            "curve-success-points.svg",
            "Test-set success against dataset size",
            "dataset points",
            "success (%)",
            curve(&by_points, &|e| e.summary.success_percent),
        ),
        (
            "curve-position-error-points.svg",
            "Test-set mean position error against dataset size",
            "dataset points",
            "position error (m)",
            goal_errors_by_points(&|e| e.summary.mean_position_error_m),
        ),
        (
            "curve-heading-error-points.svg",
            "Test-set mean heading error against dataset size",
            "dataset points",
            "heading error (rad)",
            goal_errors_by_points(&|e| e.summary.mean_heading_error_rad),
        ),
        (
            "curve-precision.svg",
            "Mean precision along the sinusoid over practice runs (thesis Fig. 5.4)",
            "practice runs",
            "precision (m^2)",
            if follows {
                curve(&by_runs, &|e| {
                    e.summary.mean_precision_m2.unwrap_or(f64::NAN)
                })
            } else {
                Vec::new()
            },
        ),
        (
            "curve-execution-time.svg",
            "Mean execution time over practice runs (thesis Table 5.2)",
            "practice runs",
            "time (s)",
            if follows {
                curve(&by_runs, &|e| e.summary.mean_duration_s)
            } else if ball {
                curve(&by_runs, &|e| {
                    e.summary.mean_success_time_s.unwrap_or(f64::NAN)
                })
            } else {
                Vec::new()
            },
        ),
        (
            "curve-dataset-size.svg",
            "Dataset size over practice runs (thesis Fig. 5.9)",
            "practice runs",
            "points",
            stages
                .iter()
                .enumerate()
                .filter_map(|(i, st)| {
                    let out = input.stages.iter().find(|(n, _)| n == st)?.1;
                    if out.runs.is_empty() {
                        return None;
                    }
                    let start = out.snapshots.first().map_or(0, |s| s.points);
                    let mut pts = vec![(0.0, start as f64)];
                    pts.extend(out.runs.iter().map(|r| (r.run as f64, r.points as f64)));
                    Some(Series {
                        label: label_of(input.thesis, st),
                        colour: PALETTE[i % PALETTE.len()],
                        points: pts,
                    })
                })
                .collect(),
        ),
    ];
    let mut any_curve = false;
    for (file, title, x, y, series) in charts {
        if series.is_empty() {
            continue;
        }
        if !any_curve {
            let _ = writeln!(md, "## Learning curves\n");
            let _ = writeln!(
                md,
                "Policies kept during practice, each on the whole test set of the first table. The \
                 first three plots put them against the number of practice runs \
                 (execute-feedback-update or demonstrate-update cycles) behind the policy, as \
                 thesis Fig. 5.8 does; the next three against the points in the policy's \
                 dataset, the axis on which \"feedback improves more per added point\" is a \
                 claim.\n"
            );
            any_curve = true;
        }
        let svg = line_chart(title, x, y, &series, true);
        let path = dir.join(file);
        write_atomically(&path, svg.as_bytes())?;
        files.push(path);
        let _ = writeln!(md, "![{title}]({file})\n");
    }

    // Practice summaries.
    let mut practice_lines = String::new();
    for (name, out) in input.stages {
        if out.runs.is_empty() {
            continue;
        }
        let mut verdicts: std::collections::BTreeMap<String, usize> = Default::default();
        let mut successes = 0;
        let mut executed = 0;
        let mut items = 0;
        for r in &out.runs {
            if let Some(v) = &r.verdict {
                *verdicts.entry(v.clone()).or_insert(0) += 1;
            }
            if let Some(o) = &r.outcome {
                executed += 1;
                successes += usize::from(o.success);
            }
            items += r.items;
        }
        let demos = out
            .runs
            .iter()
            .filter(|r| r.improvement == Improvement::Demonstration)
            .count();
        let _ = write!(
            practice_lines,
            "- **{}**: {} practice runs ({} demonstrations, {} executions",
            label_of(input.thesis, name),
            out.runs.len(),
            demos,
            executed
        );
        if executed > 0 {
            let v: Vec<String> = verdicts.iter().map(|(k, n)| format!("{k} {n}")).collect();
            let _ = write!(
                practice_lines,
                ", {successes} of them successful; teacher's verdicts: {}; {} annotations with {items} items",
                v.join(", "),
                out.annotations.len()
            );
        }
        let _ = writeln!(practice_lines, "); final dataset {} points.", out.points);
    }
    if !practice_lines.is_empty() {
        let _ = writeln!(md, "## Practice\n\n{practice_lines}");
    }
    practice_blocks_table(&mut md, input);

    // Ground paths.
    let _ = writeln!(md, "## Test executions of the final policies\n");
    let _ = writeln!(
        md,
        "Odometry paths (as logged) of every test execution, each step coloured by its \
         support class (thesis 2.3.2.1): black `l < mu + sigma`, dark blue `< mu + 3 sigma`, \
         light blue beyond. Square: start; circles with a tick: goals and their headings \
         (green reached, red missed); dots: where the runs ended.{}\n",
        if follows {
            " The dashed red line is the target sinusoid (thesis Fig. 5.5 draws it so); the \
             goal is the path's end. The policy sees only odometry, which the plant's drift \
             does not disturb, so a policy's runs draw one odometry path; their true paths, \
             which precision scores, differ."
        } else if ball {
            " Ball interception: every run is drawn in its own start frame (the robot starts \
             at the square, facing +x), and its \"goal\" circle is where the ball started in \
             that frame (green: intercepted; the tick means nothing here). The ball then \
             rolls towards -x and -y of the field, not of this frame; `lfd review` of a run \
             draws the ball's path beside the robot's."
        } else {
            ""
        }
    );
    // A racetrack's borders (the robot's odometry frame is the track's:
    // every run starts at the track's start pose), the inset ones dashed.
    let borders: Vec<(Vec<[f64; 2]>, bool)> = match p.world.world()?.track() {
        Some(t) => {
            let (l, r) = t.borders_m();
            let (li, ri) = t.offsets(t.width_m() / 2.0 - lfd_track::THESIS_ROBOT_RADIUS_M);
            vec![(l, false), (r, false), (li, true), (ri, true)]
        }
        None => Vec::new(),
    };
    for e in &finals {
        let report = read_eval(&input.out_dir.join(&e.report))?;
        let file = format!("paths-{}.svg", e.stage.replace(':', "-"));
        let title = match e.summary.mean_precision_m2 {
            Some(p) => format!(
                "{}: end reached {}/{}, precision {p:.4} m^2",
                label_of(input.thesis, &e.stage),
                e.summary.successes,
                e.summary.episodes
            ),
            None => format!(
                "{}: {:.0} % success",
                label_of(input.thesis, &e.stage),
                e.summary.success_percent
            ),
        };
        let path = dir.join(&file);
        let reference = (p.world.task == lfd_task::TrajectoryFollowing::NAME)
            .then(lfd_task::Trajectory::study_sinusoid);
        // The sub-policies of the evaluated bundle, in order (FPS
        // primitives, DWL sources), as the paths are coloured by them.
        // A variant input (`STAGE:equal`) is not a stage of its own: its
        // paths name no sub-policies. A bundle that does not read is an
        // error naming it.
        let sub_policies: Vec<String> = match input
            .stages
            .iter()
            .find(|(n, _)| *n == e.stage)
            .and_then(|(_, out)| out.snapshots.last())
        {
            Some(snap) => crate::export::read_bundle(&input.out_dir.join(&snap.bundle))?
                .policy
                .sub_policies()
                .iter()
                .map(|s| s.name().to_owned())
                .collect(),
            None => Vec::new(),
        };
        write_atomically(
            &path,
            paths_svg(
                &title,
                &report.episodes,
                reference.as_ref(),
                &borders,
                &sub_policies,
            )
            .as_bytes(),
        )?;
        files.push(path);
        let _ = writeln!(md, "![{title}]({file})\n");
    }

    let _ = writeln!(md, "## Files\n");
    for (name, out) in input.stages {
        if let Some(b) = &out.bundle {
            let _ = writeln!(
                md,
                "- {}: bundle `{}`",
                label_of(input.thesis, name),
                b.strip_prefix(input.out_dir).unwrap_or(b).display()
            );
        }
    }
    let path = dir.join("report.md");
    write_atomically(&path, md.as_bytes())?;
    files.push(path);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            ticks(0.0, 60.0, 6),
            vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
        );
        let t = ticks(0.13, 0.92, 4);
        assert!(t.first().is_some_and(|v| *v >= 0.13) && t.last().is_some_and(|v| *v <= 0.92));
        assert_eq!(fmt_tick(2.5), "2.5");
        assert_eq!(fmt_tick(40.0), "40");
    }

    #[test]
    fn wilson_interval_known_values() {
        let (lo, hi) = wilson_percent(16, 25);
        assert!(
            (lo - 44.5).abs() < 0.1 && (hi - 79.8).abs() < 0.1,
            "{lo} {hi}"
        );
        assert_eq!(wilson_percent(0, 0), (0.0, 100.0));
        let (lo, hi) = wilson_percent(25, 25);
        assert!(lo > 86.0 && (hi - 100.0).abs() < 1e-9);
    }

    #[test]
    fn charts_are_well_formed_svg() {
        let svg = line_chart(
            "t <1>",
            "x",
            "y",
            &[Series {
                label: "a & b".into(),
                colour: PALETTE[0],
                points: vec![(0.0, 1.0), (10.0, 3.0)],
            }],
            true,
        );
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("t &lt;1&gt;") && svg.contains("a &amp; b"));
        assert_eq!(svg.matches("<polyline").count(), 1);
    }
}
