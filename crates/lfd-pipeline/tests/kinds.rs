//! Each policy kind's feedback changes what the robot does, end to end in
//! the simulator: demonstrations and executions are real logs of the
//! simulated RMP, converted by `lfd convert`'s code, annotated with TOML
//! files, applied, fitted, exported and run again.

use std::path::{Path, PathBuf};

use lfd_dataset::{ConvertOptions, convert, episode_rows, read_steps};
use lfd_log::Goal;
use lfd_pipeline::apply::{ApplyOptions, OperatorChoice, apply};
use lfd_pipeline::export::{export, read_bundle};
use lfd_pipeline::fit::{FitOptions, fit};
use lfd_pipeline::sim::{Start, WorldSettings, execute};
use lfd_pipeline::trainset::TrainingSet;
use lfd_policy::{CritiqueParams, PolicyBundle, PolicyKind, SubPolicyRole};
use lfd_testkit::ScratchDir;
use lfd_world::{DEMONSTRATION_GOALS, DemonstrationTeacherConfig, EpisodeResult, PositioningWorld};

/// A study's files and world.
struct Study {
    dir: ScratchDir,
    world: PositioningWorld,
}

fn goal(x_m: f64, y_m: f64, theta_rad: f64) -> Goal {
    Goal {
        x_m,
        y_m,
        theta_rad,
    }
}

impl Study {
    fn new(tag: &str) -> Self {
        Self {
            dir: ScratchDir::new(tag),
            world: WorldSettings::default().world().expect("world"),
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path(name)
    }

    fn convert(&self, logs: &[PathBuf], name: &str) -> PathBuf {
        let out = self.path(name);
        convert(&ConvertOptions::new(logs.to_vec(), "positioning", &out)).expect("convert");
        out
    }

    /// Demonstrations to the five demonstration goals (twice to the
    /// off-axis ones), labelled `left` (goal at y > 0) or `right`.
    fn demonstrations(&self) -> PathBuf {
        let teacher = DemonstrationTeacherConfig::default();
        let mut logs = Vec::new();
        for (i, &g) in [0, 1, 2, 3, 4, 1, 3].iter().enumerate() {
            let goal = DEMONSTRATION_GOALS[g];
            let mut spec = lfd_world::EpisodeSpec::demonstration(
                i as u32,
                goal,
                7000 + i as u64,
                &teacher.name,
            );
            spec.primitive = Some(if goal.y_m > 0.0 { "left" } else { "right" }.into());
            let mut driver = lfd_world::DemonstrationTeacher::new(
                teacher.clone(),
                &self.world.config().profile,
                spec.seed,
            )
            .expect("teacher");
            let r = self
                .world
                .run_demonstration(&spec, &mut driver)
                .expect("demo");
            let path = self.path(&format!("demo-{i}.mcap"));
            std::fs::write(&path, &r.log.expect("log").bytes).expect("write");
            logs.push(path);
        }
        self.convert(&logs, "demos.parquet")
    }

    /// apply (for `kind`), fit, export: the bundle.
    fn bundle(
        &self,
        name: &str,
        kind: PolicyKind,
        datasets: &[PathBuf],
        annotations: &[PathBuf],
    ) -> PathBuf {
        let train = self.path(&format!("{name}.parquet"));
        apply(&ApplyOptions {
            datasets: datasets.to_vec(),
            annotations: annotations.to_vec(),
            task: None,
            operators: OperatorChoice::TaskDefault,
            policy: Some(kind),
            kappa: None,
            out: train.clone(),
        })
        .expect("apply");
        let fit_path = self.path(&format!("{name}.fit.json"));
        fit(&train, &fit_path, &FitOptions::default()).expect("fit");
        let out = self.path(&format!("{name}.lfdb"));
        export(&train, &fit_path, &out, Some("rmp200"), None).expect("export");
        out
    }

    /// Runs the bundle; returns the result, its log and its steps dataset.
    fn execute(
        &self,
        bundle: &Path,
        name: &str,
        episode: u32,
        goal: Goal,
    ) -> (EpisodeResult, PathBuf, PathBuf) {
        let bytes = std::fs::read(bundle).expect("bundle");
        let b = read_bundle(bundle).expect("bundle reads");
        let r = execute(
            &self.world,
            &b.policy,
            Some(("policy.lfdb", &bytes)),
            episode,
            Start::Goal(goal),
            99,
            None,
        )
        .expect("execution");
        let log = self.path(&format!("{name}.mcap"));
        std::fs::write(&log, &r.log.as_ref().expect("log").bytes).expect("write");
        let steps = self.convert(std::slice::from_ref(&log), &format!("{name}.parquet"));
        (r, log, steps)
    }

    fn annotation(&self, name: &str, log_sha256: &str, episode: u32, items: &str) -> PathBuf {
        let text = format!(
            "version = 1\nteacher = \"test\"\ntask = \"positioning\"\n\n[execution]\n\
             log_sha256 = \"{log_sha256}\"\nepisode = {episode}\n\n{items}"
        );
        let path = self.path(name);
        std::fs::write(&path, text).expect("annotation");
        path
    }
}

fn sha_of(r: &EpisodeResult) -> String {
    r.log.as_ref().expect("log").sha256.clone()
}

fn load(path: &Path) -> PolicyBundle {
    read_bundle(path).expect("bundle")
}

#[test]
fn bc_critique_raises_the_predicting_points_scales_by_kappa_over_l_and_changes_the_segments_commands()
 {
    let s = Study::new("kinds-bc");
    let demos = s.demonstrations();
    let b0 = s.bundle("bc0", PolicyKind::Bc, std::slice::from_ref(&demos), &[]);
    assert_eq!(load(&b0).policy.kind(), PolicyKind::Bc);
    let g = goal(2.0, 0.9, 0.6);
    let (run, _log, steps) = s.execute(&b0, "bc-run", 50, g);
    let (first, last) = (10u64, 40u64);
    let ann = s.annotation(
        "bc-run.toml",
        &sha_of(&run),
        50,
        &format!("[[item]]\nsteps = [{first}, {last}]\ncritique = true\n"),
    );
    let datasets = vec![demos.clone(), steps.clone()];
    let b1 = s.bundle("bc1", PolicyKind::Bc, &datasets, std::slice::from_ref(&ann));

    // Exactly Algorithm 2: each critiqued step adds kappa / max(l_t, floor)
    // to the scale of the point that predicted it.
    let params = CritiqueParams::default();
    let before = load(&b0);
    let after = load(&b1);
    let scale = |b: &PolicyBundle, id: u64| {
        let d = b.policy.sub_policies()[0].dataset();
        d.meta(d.index_of(id).expect("point")).critique_scale
    };
    let mut expected: std::collections::BTreeMap<u64, f64> = Default::default();
    // The steps the annotation addresses are the dataset's (what the log
    // recorded, as `lfd convert` reads it).
    let (manifest, rows) = read_steps(&steps).expect("steps");
    let episode = episode_rows(&manifest, rows).expect("episodes").remove(0);
    let segment: Vec<(Vec<f64>, u64)> = episode
        .rows
        .iter()
        .filter(|r| (first..=last).contains(&(r.step_index as u64)) && r.a.is_some())
        .filter_map(|r| {
            let id = r.predicting_point_id? as u64;
            let l = r.predicting_sq_distance?;
            *expected.entry(id).or_insert_with(|| scale(&before, id)) +=
                params.kappa / l.max(params.sq_distance_floor);
            Some((r.z.clone(), id))
        })
        .collect();
    assert!(
        segment.len() > 20,
        "{} predicted steps in the segment",
        segment.len()
    );
    for (id, m) in &expected {
        let got = scale(&after, *id);
        assert!(
            (got - m).abs() <= 1e-12 * m,
            "point {id}: m = {got}, rule gives {m}"
        );
    }
    // Every other point keeps its scale.
    let d = after.policy.sub_policies()[0].dataset();
    for m in d.metas() {
        if !expected.contains_key(&m.id) {
            assert_eq!(m.critique_scale, scale(&before, m.id), "point {}", m.id);
        }
    }
    // The critiqued points now look farther away: at the segment's
    // observations the policy predicts from other points (the scaled
    // distance rule, checked against brute force) and commands change.
    let mut changed = 0;
    for (z, old_id) in &segment {
        let now = after.policy.predict(z).expect("predict");
        let exact = after.policy.predict_exact(z, None).expect("exact");
        assert_eq!(now.predicting_point_id, exact.predicting_point_id);
        assert_eq!(
            before
                .policy
                .predict(z)
                .expect("predict")
                .predicting_point_id,
            *old_id,
            "the logged predicting point is the first bundle's"
        );
        if now.predicting_point_id != *old_id {
            changed += 1;
        }
    }
    assert!(
        changed > 0,
        "no step of the critiqued segment predicts differently"
    );
    let (rerun, _, _) = s.execute(&b1, "bc-rerun", 50, g);
    let commands = |r: &EpisodeResult| -> Vec<[f64; 2]> {
        r.steps
            .iter()
            .filter(|st| (first..=last).contains(&st.step_index))
            .map(|st| st.a)
            .collect()
    };
    assert_ne!(
        commands(&run),
        commands(&rerun),
        "the segment's commands did not change"
    );

    // A correction on a bc execution is refused, naming the file and item.
    let bad = s.annotation(
        "bc-bad.toml",
        &sha_of(&run),
        50,
        "[[item]]\nsteps = [0, 5]\ncredit = true\n",
    );
    let err = apply(&ApplyOptions {
        datasets,
        annotations: vec![bad.clone()],
        task: None,
        operators: OperatorChoice::TaskDefault,
        policy: None,
        kappa: None,
        out: s.path("never.parquet"),
    })
    .expect_err("credit on a bc execution");
    let text = err.to_string();
    assert!(
        text.contains("bc-bad.toml:")
            && text.contains("item 0")
            && text.contains("`lwr`, `fps`, `dwl`"),
        "{text}"
    );
    assert!(!s.path("never.parquet").exists());
}

#[test]
fn critique_on_an_lwr_execution_is_refused_naming_the_file_item_and_kinds() {
    let s = Study::new("kinds-lwr-critique");
    let demos = s.demonstrations();
    let b = s.bundle("lwr", PolicyKind::Lwr, std::slice::from_ref(&demos), &[]);
    let (run, _, steps) = s.execute(&b, "lwr-run", 60, goal(2.0, 0.9, 0.6));
    let ann = s.annotation(
        "lwr-run.toml",
        &sha_of(&run),
        60,
        "[[item]]\nsteps = [0, 9]\ncredit = true\n\n[[item]]\nsteps = [10, 20]\ncritique = true\n",
    );
    let err = apply(&ApplyOptions {
        datasets: vec![demos, steps],
        annotations: vec![ann],
        task: None,
        operators: OperatorChoice::TaskDefault,
        policy: None,
        kappa: None,
        out: s.path("never.parquet"),
    })
    .expect_err("critique on lwr");
    let text = err.to_string();
    assert!(
        text.contains("lwr-run.toml:13")
            && text.contains("item 1")
            && text.contains("critique")
            && text.contains("`bc`"),
        "{text}"
    );
}

#[test]
fn fps_routes_weakly_supported_corrections_to_a_feedback_dataset_that_is_then_selected_there() {
    let s = Study::new("kinds-fps");
    let demos = s.demonstrations();
    let b0 = s.bundle("fps0", PolicyKind::Fps, std::slice::from_ref(&demos), &[]);
    let p0 = load(&b0).policy;
    let names: Vec<&str> = p0.sub_policies().iter().map(|s| s.name()).collect();
    assert_eq!(
        names,
        ["left", "right"],
        "primitives in order of first demonstration"
    );
    // A goal beyond the demonstrated ones: the run leaves the data.
    let (run, _, steps) = s.execute(&b0, "fps-run", 70, goal(3.4, 1.4, 0.2));
    // The last step the policy drove (the final stop is no dataset row).
    let n = run
        .steps
        .iter()
        .rev()
        .find(|st| st.prediction.is_some())
        .expect("steps")
        .step_index;
    let ann = s.annotation(
        "fps-run.toml",
        &sha_of(&run),
        70,
        &format!("[[item]]\nsteps = [1, {n}]\noperator = \"smooth_translational_speed\"\nparam = \"dec\"\n"),
    );
    let datasets = vec![demos.clone(), steps.clone()];
    let train = s.path("fps1.parquet");
    apply(&ApplyOptions {
        datasets: datasets.clone(),
        annotations: vec![ann.clone()],
        task: None,
        operators: OperatorChoice::TaskDefault,
        policy: None, // the execution's kind
        kappa: None,
        out: train.clone(),
    })
    .expect("apply");
    let set = TrainingSet::read(&train).expect("set");
    assert_eq!(set.manifest.policy_kind, PolicyKind::Fps);
    // Every correction is routed by the rule: the predicting primitive's
    // dataset when strongly supported (l < mu + 5 sigma), else its feedback
    // dataset.
    let (manifest, rows) = read_steps(&steps).expect("steps");
    let episode = episode_rows(&manifest, rows).expect("episodes").remove(0);
    let by_step: std::collections::BTreeMap<u64, (String, f64)> = episode
        .rows
        .iter()
        .filter_map(|r| {
            Some((
                r.step_index as u64,
                (r.sub_policy.clone()?, r.support_distance?),
            ))
        })
        .collect();
    let (mut weak, mut strong) = (0, 0);
    for (i, o) in set.origins.iter().enumerate() {
        if o.annotation.is_none() {
            assert_eq!(o.sub_policy, None);
            continue;
        }
        let (name, support_distance) = by_step[&o.step_index].clone();
        let sub = p0
            .sub_policies()
            .iter()
            .find(|s| s.name() == name)
            .expect("known");
        let want = if sub.support().is_strongly_supported(support_distance) {
            strong += 1;
            name.clone()
        } else {
            weak += 1;
            format!("feedback:{name}")
        };
        assert_eq!(o.sub_policy.as_deref(), Some(want.as_str()), "point {i}");
    }
    assert!(weak > 0, "no weakly supported step: {strong} strong ones");
    let fit_path = s.path("fps1.fit.json");
    fit(&train, &fit_path, &FitOptions::default()).expect("fit");
    let b1 = s.path("fps1.lfdb");
    export(&train, &fit_path, &b1, Some("rmp200"), None).expect("export");
    let p1 = load(&b1).policy;
    let feedback: Vec<usize> = p1
        .sub_policies()
        .iter()
        .enumerate()
        .filter(|(_, s)| matches!(s.role(), SubPolicyRole::Feedback { .. }))
        .map(|(i, _)| i)
        .collect();
    assert!(!feedback.is_empty(), "no feedback sub-policy was built");
    // Where the feedback data are, the selector picks the feedback
    // sub-policy (the same choice as the brute-force selection).
    let mut picked = 0;
    for &f in &feedback {
        let d = p1.sub_policies()[f].dataset();
        for i in 0..d.len() {
            let z = d.observation(i);
            let (sel, _) = p1.select(z, None).expect("select");
            assert_eq!(sel, p1.select_exact(z, None).expect("exact").0);
            picked += usize::from(sel == f);
        }
        assert!(
            picked * 2 > d.len(),
            "the feedback sub-policy is selected at {picked} of its {} points",
            d.len()
        );
        picked = 0;
    }
}

#[test]
fn dwl_weights_follow_reward_and_change_which_source_runs_select() {
    let s = Study::new("kinds-dwl");
    let demos = s.demonstrations();
    let b0 = s.bundle("lwr0", PolicyKind::Lwr, std::slice::from_ref(&demos), &[]);
    // Corrections that stop all motion make a feedback_c source whose
    // advice is bad for completion.
    let (run, _, steps) = s.execute(&b0, "dwl-src", 80, goal(2.2, 1.0, 0.6));
    let n = run.steps.len() as u64;
    let ann = s.annotation(
        "dwl-src.toml",
        &sha_of(&run),
        80,
        &format!(
            "[[item]]\nsteps = [5, {}]\noperator = \"stop_all_motion\"\n",
            n / 2
        ),
    );
    let b1 = s.bundle(
        "dwl1",
        PolicyKind::Dwl,
        &[demos.clone(), steps.clone()],
        std::slice::from_ref(&ann),
    );
    let p1 = load(&b1).policy;
    let names: Vec<&str> = p1.sub_policies().iter().map(|s| s.name()).collect();
    assert_eq!(names, ["demo", "feedback_c"]);
    let mut bundle = b1.clone();
    let mut logs = Vec::new();
    for k in 0..4u32 {
        let (_, log, _) = s.execute(
            &bundle,
            &format!("dwl-run-{k}"),
            90 + k,
            goal(2.2, 1.0, 0.6),
        );
        let out = s.path(&format!("dwl-w{k}.lfdb"));
        let report = lfd_pipeline::dwl::dwl_update(&bundle, std::slice::from_ref(&log), &out)
            .expect("update");
        assert_eq!(report.updates.len(), 1);
        logs.push(log);
        bundle = out;
    }
    let last = load(&bundle);
    let history = &last.info.dwl_history;
    assert_eq!(history.len(), 4);
    // The weights are the sum of the scaled rewards (Exp3 in log space,
    // shifted so the best is 0): the source whose steps earned more reward
    // per selection ends with the larger weight.
    let totals: Vec<f64> = (0..2)
        .map(|i| history.iter().map(|h| h.update.scaled_rewards[i]).sum())
        .collect();
    let w = &history[3].log_weights;
    assert_eq!(
        (w[0] > w[1]),
        (totals[0] > totals[1]),
        "weights {w:?} against summed scaled rewards {totals:?}"
    );
    assert!(w[0] != w[1], "no update moved the weights apart: {w:?}");
    // Higher weight, selected more often at the same states: over the
    // observations of one run, the favoured source's selection probability
    // (the share of evenly spaced draws that select it) rises.
    let favoured = usize::from(w[1] > w[0]);
    let (probe, _, _) = s.execute(&b1, "dwl-probe", 200, goal(2.2, 1.0, 0.6));
    let share = |policy: &lfd_policy::Policy| {
        let mut hits = 0usize;
        let mut total = 0usize;
        for st in &probe.steps {
            for k in 0..100 {
                let draw = (f64::from(k) + 0.5) / 100.0;
                let (i, _) = policy.select(&st.z, Some(draw)).expect("select");
                hits += usize::from(i == favoured);
                total += 1;
            }
        }
        hits as f64 / total as f64
    };
    let (before, after) = (share(&p1), share(&last.policy));
    assert!(
        after > before,
        "source {favoured} takes {before:.3} of the draws before the updates, {after:.3} after"
    );
    // A refit keeps the learned weights (by source name) and the history
    // when given the bundle they were learned in, and starts equal without.
    let train = s.path("dwl1.parquet");
    let fit_path = s.path("dwl1.fit.json");
    {
        let kept = s.path("dwl-refit.lfdb");
        export(&train, &fit_path, &kept, Some("rmp200"), Some(&bundle)).expect("export");
        let k = load(&kept);
        let lfd_policy::Selector::Dwl(kw) = k.policy.selector() else {
            panic!("not dwl")
        };
        assert_eq!(&kw.log_weights, w);
        assert_eq!(k.info.dwl_history.len(), 4);
        let fresh = s.path("dwl-refit-fresh.lfdb");
        export(&train, &fit_path, &fresh, Some("rmp200"), None).expect("export");
        let f = load(&fresh);
        let lfd_policy::Selector::Dwl(fw) = f.policy.selector() else {
            panic!("not dwl")
        };
        assert!(fw.log_weights.iter().all(|l| *l == 0.0));
        // From a bundle of another kind: refused, naming it.
        let err = export(
            &train,
            &fit_path,
            &s.path("x.lfdb"),
            Some("rmp200"),
            Some(&b0),
        )
        .expect_err("lwr weights");
        assert!(err.to_string().contains("`lwr`"), "{err}");
    }
    // Table 7.2's variants: equal weights, and one source alone.
    use lfd_pipeline::dwl::{DwlVariant, dwl_variant};
    let eq = dwl_variant(&bundle, &DwlVariant::Equal, &s.path("equal.lfdb")).expect("equal");
    let e = load(&eq);
    let lfd_policy::Selector::Dwl(ew) = e.policy.selector() else {
        panic!("not dwl")
    };
    assert!(ew.log_weights.iter().all(|l| *l == 0.0));
    assert_eq!(e.policy.sub_policies().len(), 2);
    let c = dwl_variant(
        &bundle,
        &DwlVariant::Source("feedback_c".into()),
        &s.path("only-c.lfdb"),
    )
    .expect("source");
    let c = load(&c).policy;
    let names: Vec<&str> = c.sub_policies().iter().map(|s| s.name()).collect();
    assert_eq!(names, ["feedback_c"]);
    assert_eq!(
        c.sub_policies()[0].dataset().len(),
        last.policy.sub_policies()[1].dataset().len()
    );
    let err = dwl_variant(
        &bundle,
        &DwlVariant::Source("feedback_p".into()),
        &s.path("only-p.lfdb"),
    )
    .expect_err("no such source");
    assert!(err.to_string().contains("no source `feedback_p`"), "{err}");
    // Each run counts once.
    let again = lfd_pipeline::dwl::dwl_update(&bundle, &logs[3..], &s.path("twice.lfdb"))
        .expect_err("the same run twice");
    assert!(again.to_string().contains("already updated"), "{again}");
    // A non-dwl bundle is refused.
    let err = lfd_pipeline::dwl::dwl_update(&b0, &logs[..1], &s.path("lwr.lfdb")).expect_err("lwr");
    assert!(err.to_string().contains("`lwr` bundle"), "{err}");
    let rows = read_steps(&s.path("dwl-run-0.parquet")).expect("steps");
    let episodes = episode_rows(&rows.0, rows.1).expect("episodes");
    assert!(
        episodes[0].rows.iter().any(|r| r.selection_draw.is_some()),
        "a dwl run logs its draws"
    );
}
