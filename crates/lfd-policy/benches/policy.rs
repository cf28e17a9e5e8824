//! Policy-core benchmarks, each figure beside a baseline measured in the
//! same run. Run on one core:
//!
//!     taskset -c 0 cargo bench -p lfd-policy --bench policy
//!
//! then the Python peer on the data this writes:
//!
//!     taskset -c 0 python3 crates/lfd-policy/benches/peer.py
//!
//! Datasets: 15,000 points in 6-D (synthetic trajectories; the thesis's
//! largest set had 14,657 points) and 900 points in 3-D (synthetic
//! positioning demonstrations: 9 demonstrations of 100 steps). On each, one
//! policy of every kind (lwr, bc, fps, dwl) over the same points is timed
//! through `Policy::predict` (`predict_sampled` for dwl, as the robot runs
//! it) against `Policy::predict_exact`, its brute-force version, selection
//! included, in the same run. Writes the datasets, queries, predictions and
//! figures under `target/lfd-bench/`.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use lfd_policy::synthetic::{
    SplitMix64, positioning_demonstrations, queries_near, trajectory_dataset,
};
use lfd_policy::{
    BcPolicy, BundleCheck, BundleInfo, Dataset, DwlParams, DwlSelector, FpsSelector, KernelScales,
    LwrPolicy, PointMeta, Policy, PolicyBundle, Prediction, Selector, SourceKind, SubPolicy,
    SubPolicyRole, SupportReport, default_bandwidth_grid, loocv, loocv_naive, tune_fps_bandwidth,
};
use lfd_task::{Positioning, Task, TrajectoryFollowing};
use serde_json::json;

const QUERIES: usize = 2000;
const BRUTE_QUERIES: usize = 400;

fn secs<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let r = f();
    (r, t.elapsed().as_secs_f64())
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Per-call latencies in microseconds, sorted.
fn latencies_us<T>(queries: &[T], mut f: impl FnMut(&T)) -> Vec<f64> {
    // Warm-up pass.
    for q in queries.iter().take(200) {
        f(q);
    }
    let mut v: Vec<f64> = queries
        .iter()
        .map(|q| {
            let t = Instant::now();
            f(q);
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

fn write_atomically(path: &Path, bytes: &[u8]) {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).expect("write bench output");
    std::fs::rename(&tmp, path).expect("rename bench output");
}

fn f64_bytes(values: impl IntoIterator<Item = f64>) -> Vec<u8> {
    values.into_iter().flat_map(|v| v.to_le_bytes()).collect()
}

struct Report {
    lines: Vec<String>,
}

impl Report {
    fn row(&mut self, figure: &str, value: String, baseline: String, ratio: String, target: &str) {
        let line = format!("| {figure} | {value} | {baseline} | {ratio} | {target} |");
        println!("{line}");
        self.lines.push(line);
    }
}

fn bench_dataset(
    name: &str,
    task: &dyn Task,
    data: Dataset,
    naive_points: usize,
    group_len: u64,
    out_dir: &Path,
    report: &mut Report,
) -> serde_json::Value {
    let n = data.len();
    let scales = KernelScales::from_datasets(&[&data]).expect("scales");

    // Support statistics: tree vs brute force O(n^2), same data.
    let (support, t_support) = secs(|| SupportReport::compute(&data, &scales).expect("support"));
    let (naive_support, t_support_naive) =
        secs(|| SupportReport::compute_naive(&data, &scales).expect("support"));
    assert_eq!(support.nn_distances, naive_support.nn_distances);
    report.row(
        &format!("{name}: support statistics, all {n} points"),
        format!("{:.1} ms", t_support * 1e3),
        format!("brute force {:.1} ms", t_support_naive * 1e3),
        format!("{:.0}x", t_support_naive / t_support),
        "<= 300 ms at 15k",
    );

    // LOOCV over the default 16-bandwidth grid with the tree.
    let grid = default_bandwidth_grid(&support.stats);
    let (cv, t_cv) = secs(|| loocv(&data, &scales, &grid).expect("loocv"));
    report.row(
        &format!(
            "{name}: LOOCV, {} bandwidths, {n} points (tree)",
            grid.len()
        ),
        format!("{:.3} s", t_cv),
        "-".into(),
        "-".into(),
        "<= 3 s at 15k",
    );
    // Naive O(n^2) LOOCV on a prefix of the data, against the tree on the same prefix.
    let prefix = data.filter(|m| (m.id as usize) < naive_points);
    let prefix_scales = KernelScales::from_datasets(&[&prefix]).expect("scales");
    let prefix_grid = default_bandwidth_grid(
        &SupportReport::compute(&prefix, &prefix_scales)
            .expect("support")
            .stats,
    );
    let (cv_small, t_cv_small) =
        secs(|| loocv(&prefix, &prefix_scales, &prefix_grid).expect("loocv"));
    let (cv_naive, t_cv_naive) =
        secs(|| loocv_naive(&prefix, &prefix_scales, &prefix_grid).expect("loocv"));
    let max_mse_dev = cv_small
        .candidates
        .iter()
        .zip(&cv_naive.candidates)
        .map(|(a, b)| (a.mse - b.mse).abs() / b.mse.max(1e-300))
        .fold(0.0, f64::max);
    report.row(
        &format!(
            "{name}: LOOCV, 16 bandwidths, {} points: tree vs naive O(n^2)",
            prefix.len()
        ),
        format!("{:.3} s", t_cv_small),
        format!("naive {:.3} s", t_cv_naive),
        format!(
            "{:.0}x (max rel. score diff {max_mse_dev:.1e}, same best h: {})",
            t_cv_naive / t_cv_small,
            cv_small.best_bandwidth == cv_naive.best_bandwidth
        ),
        "-",
    );

    // Predictions at the LOOCV bandwidth.
    let h = cv.best_bandwidth;
    let policy = LwrPolicy::fit_with_scales(data.clone(), scales.clone(), h).expect("fit");
    let queries = queries_near(&data, QUERIES, 0.05, 17);
    let tree = latencies_us(&queries, |q| {
        black_box(policy.predict(black_box(q)).expect("ok"));
    });
    let brute = latencies_us(&queries[..BRUTE_QUERIES], |q| {
        black_box(policy.predict_exact(black_box(q)).expect("ok"));
    });
    let ranges = data.action_ranges();
    let mut max_dev: f64 = 0.0;
    let mut preds = Vec::with_capacity(QUERIES * 2);
    for q in &queries {
        let a = policy.predict(q).expect("ok");
        let b = policy.predict_exact(q).expect("ok");
        for ((x, y), r) in a.action.iter().zip(&b.action).zip(&ranges) {
            max_dev = max_dev.max((x - y).abs() / r);
        }
        preds.extend_from_slice(&a.action);
    }
    let tree_median = percentile(&tree, 0.5);
    let brute_median = percentile(&brute, 0.5);
    report.row(
        &format!("{name}: LWR predict (h = {h:.4})"),
        format!(
            "median {:.2} us, p99 {:.2} us",
            tree_median,
            percentile(&tree, 0.99)
        ),
        format!("brute-force exact LWR median {:.1} us", brute_median),
        format!("{:.0}x", brute_median / tree_median),
        "median <= 20 us, >= 20x at 15k",
    );
    report.row(
        &format!("{name}: LWR max deviation from brute force, {QUERIES} queries"),
        format!("{max_dev:.1e} of action range"),
        "-".into(),
        "-".into(),
        "<= 1e-6",
    );

    // BC: critique-scaled 1-NN with some raised scales.
    let mut critiqued = data.clone();
    for i in (0..n).step_by(7) {
        let id = critiqued.meta(i).id;
        critiqued
            .set_critique_scale(id, 1.0 + (i % 13) as f64 * 3.0)
            .expect("valid");
    }
    let bc = BcPolicy::fit_with_scales(critiqued, scales.clone()).expect("fit");
    let bc_tree = latencies_us(&queries, |q| {
        black_box(bc.predict(black_box(q)).expect("ok"));
    });
    let bc_brute = latencies_us(&queries[..BRUTE_QUERIES], |q| {
        black_box(bc.predict_brute_force(black_box(q)).expect("ok"));
    });
    let bc_equal = queries
        .iter()
        .all(|q| bc.predict(q).expect("ok") == bc.predict_brute_force(q).expect("ok"));
    report.row(
        &format!("{name}: BC scaled 1-NN predict"),
        format!(
            "median {:.2} us, p99 {:.2} us",
            percentile(&bc_tree, 0.5),
            percentile(&bc_tree, 0.99)
        ),
        format!("brute force median {:.1} us", percentile(&bc_brute, 0.5)),
        format!(
            "{:.0}x (identical to brute force: {bc_equal})",
            percentile(&bc_brute, 0.5) / percentile(&bc_tree, 0.5)
        ),
        "-",
    );

    let kinds = bench_kinds(name, task, &data, &scales, h, group_len, &queries, report);

    // Bundle: load (checksum, manifest, tree build) plus the first prediction.
    let bundle_policy = Policy::new(
        task,
        vec![SubPolicy::lwr("main", SubPolicyRole::Single, policy)],
        Selector::Single,
    )
    .expect("policy");
    let bytes = bundle_policy
        .to_bundle_bytes(&BundleInfo::default())
        .expect("bytes");
    let check = BundleCheck {
        task,
        robot_profile: None,
    };
    let mut load = Vec::new();
    let mut refit = Vec::new();
    for _ in 0..15 {
        let (_, t) = secs(|| {
            let b = PolicyBundle::from_bytes(black_box(&bytes), &check).expect("valid");
            black_box(b.policy.predict(&queries[0]).expect("ok"));
        });
        load.push(t * 1e3);
        let (_, t) = secs(|| {
            let p = LwrPolicy::fit_with_scales(black_box(data.clone()), scales.clone(), h)
                .expect("fit");
            black_box(p.predict(&queries[0]).expect("ok"));
        });
        refit.push(t * 1e3);
    }
    load.sort_by(f64::total_cmp);
    refit.sort_by(f64::total_cmp);
    report.row(
        &format!(
            "{name}: bundle load + first prediction ({} bytes)",
            bytes.len()
        ),
        format!(
            "median {:.2} ms, max {:.2} ms",
            percentile(&load, 0.5),
            load[load.len() - 1]
        ),
        format!(
            "fit from the dataset (tree + support) + first prediction {:.2} ms",
            percentile(&refit, 0.5)
        ),
        "-".into(),
        "<= 50 ms at 15k",
    );

    // Data for the Python peer.
    let base = out_dir.join(name);
    write_atomically(
        &base.with_extension("obs.f64"),
        &f64_bytes(data.observations().iter().copied()),
    );
    write_atomically(
        &base.with_extension("act.f64"),
        &f64_bytes(data.actions().iter().copied()),
    );
    write_atomically(
        &base.with_extension("queries.f64"),
        &f64_bytes(queries.iter().flatten().copied()),
    );
    write_atomically(&base.with_extension("pred.f64"), &f64_bytes(preds));
    let meta = json!({
        "name": name,
        "points": n,
        "obs_dim": data.obs_dim(),
        "action_dim": data.action_dim(),
        "obs_min": scales.obs_min,
        "obs_range": scales.obs_range,
        "bandwidth": h,
        "grid": grid,
        "queries": QUERIES,
        "naive_points": prefix.len(),
        "prefix_grid": prefix_grid,
        "rust": {
            "predict_median_us": tree_median,
            "predict_p99_us": percentile(&tree, 0.99),
            "brute_median_us": brute_median,
            "max_deviation": max_dev,
            "loocv_s": t_cv,
            "loocv_mse": cv.candidates.iter().map(|c| c.mse).collect::<Vec<_>>(),
            "loocv_best": cv.best_bandwidth,
            "loocv_prefix_s": t_cv_small,
            "loocv_prefix_mse": cv_small.candidates.iter().map(|c| c.mse).collect::<Vec<_>>(),
            "support_s": t_support,
        },
        "kinds": kinds,
    });
    write_atomically(
        &base.with_extension("json"),
        serde_json::to_string_pretty(&meta)
            .expect("json")
            .as_bytes(),
    );
    meta
}

/// The points of `data` whose group (`id / group_len`: one trajectory or
/// demonstration) passes `keep`, re-tagged with `source`.
fn subset(
    data: &Dataset,
    group_len: u64,
    source: SourceKind,
    keep: impl Fn(u64) -> bool,
) -> Dataset {
    let mut out = Dataset::new(data.obs_dim(), data.action_dim()).expect("dims");
    for i in 0..data.len() {
        let m = data.meta(i);
        if keep(m.id / group_len) {
            let meta = PointMeta {
                source,
                ..m.clone()
            };
            out.push(meta, data.observation(i), data.action(i))
                .expect("valid point");
        }
    }
    out
}

/// One policy of each kind over the same points (split into primitives and
/// feedback sets for FPS, into three sources for DWL), each timed through
/// `Policy::predict` against `Policy::predict_exact` (brute force over every
/// point, selection included) in the same run.
#[allow(clippy::too_many_arguments)]
fn bench_kinds(
    name: &str,
    task: &dyn Task,
    data: &Dataset,
    scales: &KernelScales,
    h: f64,
    group_len: u64,
    queries: &[Vec<f64>],
    report: &mut Report,
) -> serde_json::Value {
    let n = data.len();
    let lwr = |d: Dataset| LwrPolicy::fit_with_scales(d, scales.clone(), h).expect("fit");
    let mut policies: Vec<(&str, String, Policy)> = Vec::new();

    let single = |s: SubPolicy| Policy::new(task, vec![s], Selector::Single).expect("policy");
    policies.push((
        "lwr",
        format!("{n} points"),
        single(SubPolicy::lwr(
            "lwr",
            SubPolicyRole::Single,
            lwr(data.clone()),
        )),
    ));

    let mut critiqued = data.clone();
    for i in (0..n).step_by(7) {
        let id = critiqued.meta(i).id;
        critiqued
            .set_critique_scale(id, 1.0 + (i % 13) as f64 * 3.0)
            .expect("valid");
    }
    let raised = critiqued
        .metas()
        .iter()
        .filter(|m| m.critique_scale > 1.0)
        .count();
    policies.push((
        "bc",
        format!("{n} points, {raised} with critique scale > 1"),
        single(SubPolicy::bc(
            "bc",
            SubPolicyRole::Single,
            BcPolicy::fit_with_scales(critiqued, scales.clone()).expect("fit"),
        )),
    ));

    // FPS: two primitives (alternate trajectories), each with a feedback set
    // (every fifth trajectory).
    let demo = SourceKind::Demonstration;
    let parts = [
        subset(data, group_len, demo, |g| g % 2 == 0 && g % 5 != 4),
        subset(data, group_len, demo, |g| g % 2 == 1 && g % 5 != 4),
        subset(data, group_len, SourceKind::Correction, |g| {
            g % 2 == 0 && g % 5 == 4
        }),
        subset(data, group_len, SourceKind::Correction, |g| {
            g % 2 == 1 && g % 5 == 4
        }),
    ];
    let refs: Vec<&Dataset> = parts.iter().collect();
    let tuning =
        tune_fps_bandwidth(&refs, scales, &[h / 4.0, h / 2.0, h, 2.0 * h], 10).expect("FPS tuning");
    let sizes: Vec<String> = parts.iter().map(|p| p.len().to_string()).collect();
    let roles = [
        ("p0", SubPolicyRole::Primitive { feedback: Some(2) }),
        ("p1", SubPolicyRole::Primitive { feedback: Some(3) }),
        ("p0.feedback", SubPolicyRole::Feedback { primitive: 0 }),
        ("p1.feedback", SubPolicyRole::Feedback { primitive: 1 }),
    ];
    let subs = parts
        .iter()
        .zip(roles)
        .map(|(p, (sub, role))| SubPolicy::lwr(sub, role, lwr(p.clone())))
        .collect();
    policies.push((
        "fps",
        format!(
            "primitives + feedback sets of {} points, selection h = {:.4}",
            sizes.join(" + "),
            tuning.best_bandwidth
        ),
        Policy::new(
            task,
            subs,
            Selector::Fps(FpsSelector::new(tuning.best_bandwidth).expect("h")),
        )
        .expect("policy"),
    ));

    // DWL: three sources with unequal weights.
    let sources = [
        subset(data, group_len, demo, |g| g % 5 < 3),
        subset(data, group_len, SourceKind::PositiveCredit, |g| g % 5 == 3),
        subset(data, group_len, SourceKind::Correction, |g| g % 5 == 4),
    ];
    let sizes: Vec<String> = sources.iter().map(|p| p.len().to_string()).collect();
    let log_weights = vec![0.0, -0.4, -1.2];
    let subs = sources
        .iter()
        .zip(["demonstration", "positive_credit", "correction"])
        .map(|(p, sub)| SubPolicy::lwr(sub, SubPolicyRole::Source, lwr(p.clone())))
        .collect();
    let mut dwl = DwlSelector::new(3, DwlParams::new(h)).expect("dwl");
    dwl.log_weights = log_weights.clone();
    policies.push((
        "dwl",
        format!(
            "sources of {} points, log weights {log_weights:?}",
            sizes.join(" + ")
        ),
        Policy::new(task, subs, Selector::Dwl(dwl)).expect("policy"),
    ));

    let ranges = data.action_ranges();
    let mut rng = SplitMix64::new(23);
    let draws: Vec<f64> = queries.iter().map(|_| rng.uniform()).collect();
    let mut out = serde_json::Map::new();
    for (kind, what, policy) in &policies {
        assert_eq!(policy.kind().as_str(), *kind);
        // DWL is timed as it runs on the robot: sampled, one draw per step.
        let draw = |k: usize| (*kind == "dwl").then(|| draws[k]);
        let run = |k: usize| -> Prediction {
            match draw(k) {
                Some(d) => policy.predict_sampled(black_box(&queries[k]), d),
                None => policy.predict(black_box(&queries[k])),
            }
            .expect("ok")
        };
        let idx: Vec<usize> = (0..queries.len()).collect();
        let tree = latencies_us(&idx, |&k| {
            black_box(run(k));
        });
        let brute = latencies_us(&idx[..BRUTE_QUERIES], |&k| {
            black_box(
                policy
                    .predict_exact(black_box(&queries[k]), draw(k))
                    .expect("ok"),
            );
        });
        let mut max_dev: f64 = 0.0;
        let mut identical = 0usize;
        let mut same_sub = 0usize;
        let mut deterministic_dev: f64 = 0.0;
        for (k, q) in queries.iter().enumerate() {
            let a = run(k);
            let b = policy.predict_exact(q, draw(k)).expect("ok");
            identical += usize::from(a == b);
            same_sub += usize::from(a.sub_policy_index == b.sub_policy_index);
            for ((x, y), r) in a.action.iter().zip(&b.action).zip(&ranges) {
                max_dev = max_dev.max((x - y).abs() / r);
            }
            if *kind == "dwl" {
                let a = policy.predict(q).expect("ok");
                let b = policy.predict_exact(q, None).expect("ok");
                for ((x, y), r) in a.action.iter().zip(&b.action).zip(&ranges) {
                    deterministic_dev = deterministic_dev.max((x - y).abs() / r);
                }
            }
        }
        let median = percentile(&tree, 0.5);
        let p99 = percentile(&tree, 0.99);
        let brute_median = percentile(&brute, 0.5);
        let agreement = if *kind == "bc" {
            format!("identical to brute force: {identical}/{}", queries.len())
        } else {
            format!(
                "max deviation {max_dev:.1e} of action range, same sub-policy {same_sub}/{}",
                queries.len()
            )
        };
        report.row(
            &format!(
                "{name}: {kind} Policy::predict{} ({what})",
                if *kind == "dwl" { "_sampled" } else { "" }
            ),
            format!("median {median:.2} us, p99 {p99:.2} us"),
            format!("brute-force exact median {brute_median:.1} us"),
            format!("{:.0}x ({agreement})", brute_median / median),
            if *kind == "bc" {
                "median <= 20 us; identical"
            } else {
                "median <= 20 us; <= 1e-6"
            },
        );
        out.insert(
            (*kind).to_owned(),
            json!({
                "what": what,
                "median_us": median,
                "p99_us": p99,
                "brute_median_us": brute_median,
                "ratio": brute_median / median,
                "max_deviation": max_dev,
                "deterministic_max_deviation": deterministic_dev,
                "identical": identical,
                "same_sub_policy": same_sub,
                "queries": queries.len(),
            }),
        );
    }
    serde_json::Value::Object(out)
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to parse.
    let out_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/lfd-bench");
    std::fs::create_dir_all(&out_dir).expect("create target/lfd-bench");
    let mut report = Report { lines: Vec::new() };
    println!("| figure | value | baseline (same run) | ratio | target |");
    println!("|---|---|---|---|---|");
    let big = trajectory_dataset(15_000, 6, 1).expect("dataset");
    let trajectory = TrajectoryFollowing::new();
    // The 6-D set stands for a racetrack-sized dataset; no 6-D task ships
    // yet, so it is bundled under a 6-D stand-in spec: see `six_d_task`.
    let six = six_d_task::SixD;
    let _ = &trajectory;
    bench_dataset("d15k-6d", &six, big, 3000, 300, &out_dir, &mut report);
    let positioning = Positioning::new();
    let goals = [
        (2.2, 1.5, 0.8),
        (2.4, -1.8, -0.9),
        (1.2, 2.0, 2.0),
        (3.0, 0.2, 0.0),
        (2.0, -0.5, -1.0),
        (2.2, 1.5, 0.8),
        (2.4, -1.8, -0.9),
        (3.0, 0.2, 0.0),
        (1.2, 2.0, 2.0),
    ];
    let small = positioning_demonstrations(&positioning, &goals, 100, 5).expect("demos");
    bench_dataset(
        "d900-3d",
        &positioning,
        small,
        900,
        100,
        &out_dir,
        &mut report,
    );
    write_atomically(
        &out_dir.join("rust-report.md"),
        (report.lines.join("\n") + "\n").as_bytes(),
    );
    println!("wrote {}", out_dir.display());
}

mod six_d_task {
    //! A 6-D observation spec for bundling the 15k benchmark set (the
    //! racetrack tasks are not implemented yet).
    use lfd_task::{
        ActionDim, ActionSpec, CONTROL_PERIOD_S, Error, ObservationSpec, RobotState, Task,
        TaskContext, TaskMetrics, TraceStep,
    };

    #[derive(Debug)]
    pub struct SixD;

    impl Task for SixD {
        fn name(&self) -> &'static str {
            "bench-6d"
        }
        fn version(&self) -> u32 {
            1
        }
        fn observation_spec(&self) -> ObservationSpec {
            ObservationSpec::from_pairs(&[
                ("z0", "1"),
                ("z1", "1"),
                ("z2", "1"),
                ("z3", "1"),
                ("z4", "1"),
                ("z5", "1"),
            ])
        }
        fn action_spec(&self) -> ActionSpec {
            let dim = |name: &str| ActionDim {
                name: name.into(),
                unit: "1".into(),
                min: -10.0,
                max: 10.0,
                standard_accel: 1.0,
                max_accel: 2.0,
            };
            ActionSpec {
                dims: vec![dim("a0"), dim("a1")],
                control_period_s: CONTROL_PERIOD_S,
            }
        }
        fn observation(&self, _: &RobotState, _: &TaskContext) -> Result<Vec<f64>, Error> {
            Ok(vec![0.0; 6])
        }
        fn is_success(&self, _: &RobotState, _: &TaskContext) -> Result<bool, Error> {
            Ok(false)
        }
        fn metrics(&self, _: &[TraceStep], _: &TaskContext) -> Result<TaskMetrics, Error> {
            Ok(TaskMetrics {
                success: false,
                metrics: Vec::new(),
            })
        }
    }
}
