//! The page by policy kind: where the kind comes from (the log's `lfd.run`
//! policy, through a log or a dataset; else the bundle; else `lwr`), the
//! feedback offered for each kind with what it will do, the colour key of
//! sub-policies or sources, and that no saved file ever holds feedback the
//! kind cannot use.

use std::path::{Path, PathBuf};

use lfd_feedback::{Annotation, AnnotationFile, ExecutionRef, Feedback, Item, Segment};
use lfd_policy::{
    BcPolicy, BundleInfo, Method, Policy, PolicyKind, PolicySummary, Selector, SubPolicy,
    SubPolicyRole, SubPolicySummary, SupportStats,
};
use lfd_review::{
    FileState, KindSource, OperatorChoice, Request, Response, ReviewOptions, ReviewState,
    SupportSource, handle,
};
use serde_json::{Value, json};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("review-kinds-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn summary(kind: PolicyKind, subs: &[(&str, SubPolicyRole)]) -> Value {
    let support = SupportStats::from_distances(&[0.3; 10]);
    let s = PolicySummary {
        kind,
        sub_policies: subs
            .iter()
            .map(|(name, role)| SubPolicySummary {
                name: (*name).to_owned(),
                role: *role,
                method: if kind == PolicyKind::Bc {
                    Method::BcNearest
                } else {
                    Method::Lwr
                },
                points: 10,
                support,
            })
            .collect(),
    };
    serde_json::to_value(s).expect("summary json")
}

fn dwl_summary() -> Value {
    summary(
        PolicyKind::Dwl,
        &[
            ("demo", SubPolicyRole::Source),
            ("feedback_p", SubPolicyRole::Source),
            ("feedback_c", SubPolicyRole::Source),
        ],
    )
}

fn options(input: PathBuf, annotations: &Path) -> ReviewOptions {
    ReviewOptions {
        input,
        annotations: Some(annotations.to_path_buf()),
        operators: OperatorChoice::TaskDefault,
        teacher: Some("kinds-test".into()),
        ..ReviewOptions::default()
    }
}

/// A review of a synthetic execution dataset of `points` steps whose
/// manifest records `policy`.
fn review_of(dir: &Path, policy: &Value, points: usize) -> ReviewState {
    let input = dir.join("exec.parquet");
    lfd_review::synthetic::write_execution_of(&input, points, Some(policy)).expect("dataset");
    lfd_review::open(&options(input, &dir.join("a.toml"))).expect("open review")
}

fn req(method: &str, path: &str, body: Value) -> Request {
    Request {
        method: method.into(),
        path: path.into(),
        body: serde_json::to_vec(&body).expect("json"),
    }
}

fn json_of(r: &Response) -> Value {
    serde_json::from_slice(&r.body).expect("JSON body")
}

fn payload(s: &mut ReviewState) -> Value {
    json_of(&handle(
        s,
        &Request {
            method: "GET".into(),
            path: "/api/review".into(),
            body: Vec::new(),
        },
    ))
}

fn offered(v: &Value) -> Vec<(String, String)> {
    v["feedback"]
        .as_array()
        .expect("feedback")
        .iter()
        .map(|f| {
            (
                f["feedback"].as_str().expect("feedback").to_owned(),
                f["description"].as_str().expect("description").to_owned(),
            )
        })
        .collect()
}

fn steps(s: &ReviewState, a: usize, b: usize) -> Value {
    json!([s.review.steps[a].step_index, s.review.steps[b].step_index])
}

fn save(s: &mut ReviewState, items: Value) -> (u16, Value) {
    let r = handle(
        s,
        &req(
            "POST",
            "/api/save",
            json!({ "teacher": "t", "items": items }),
        ),
    );
    (r.status, json_of(&r))
}

#[test]
fn a_dwl_review_keys_its_sources_and_routes_each_feedback_to_its_own() {
    let dir = scratch("dwl");
    let mut s = review_of(&dir, &dwl_summary(), 600);
    assert_eq!(s.review.policy.kind, PolicyKind::Dwl);
    assert_eq!(s.review.policy.source, KindSource::Log);
    let v = payload(&mut s);
    assert_eq!(v["policy"]["kind"], "dwl");
    assert_eq!(
        v["sub_policies"],
        json!(["demo", "feedback_p", "feedback_c"])
    );
    assert_eq!(v["policy"]["sub_policies"][1]["role"], "source");
    // Each step's index into the key: the synthetic steps take the sources
    // in turn, three seconds each.
    let idx: Vec<i64> = v["steps"]["sub_policy"]
        .as_array()
        .expect("column")
        .iter()
        .map(|k| k.as_i64().expect("index"))
        .collect();
    assert_eq!(idx[0], 0);
    assert_eq!(idx[95], 1);
    assert_eq!(idx[185], 2);
    assert_eq!(idx[275], 0);
    // Colours from the logged summary's thresholds, not the recorded ones.
    assert_eq!(s.review.support.source, SupportSource::Log);
    let classes = v["steps"]["class"].as_array().expect("classes");
    assert!(classes.contains(&json!(0)) && classes.contains(&json!(2)));
    let offers = offered(&v);
    assert_eq!(
        offers.iter().map(|o| o.0.as_str()).collect::<Vec<_>>(),
        ["operator", "credit"]
    );
    assert!(offers[0].1.contains("feedback_c"), "{}", offers[0].1);
    assert!(offers[1].1.contains("feedback_p"), "{}", offers[1].1);
    assert!(
        v["policy"]["description"]
            .as_str()
            .expect("text")
            .contains("Sources: demo, feedback_p, feedback_c")
    );

    // A critique is refused on check and save; nothing is written.
    let crit = json!([{ "steps": steps(&s, 10, 20), "feedback": "critique" }]);
    let (st, body) = save(&mut s, crit);
    assert_eq!(st, 422, "{body}");
    let e = body["error"].as_str().expect("error");
    assert!(
        e.starts_with("item 1 (critique, ") && e.contains("`dwl`") && e.contains("`bc`"),
        "{e}"
    );
    assert!(!dir.join("a.toml").exists());
    // Credit and a correction save.
    let items = json!([
        { "steps": steps(&s, 10, 20), "feedback": "credit" },
        { "steps": steps(&s, 40, 60), "feedback": "operator", "operator": "reset_goal" },
    ]);
    let (st, body) = save(&mut s, items);
    assert_eq!(st, 200, "{body}");
    let text = std::fs::read_to_string(dir.join("a.toml")).expect("saved");
    let file = AnnotationFile::parse("a.toml", &text).expect("valid");
    assert!(
        file.annotation()
            .items
            .iter()
            .all(|i| i.feedback != Feedback::Critique)
    );
}

#[test]
fn a_bc_review_offers_only_critique_and_refuses_corrections_and_credit() {
    let dir = scratch("bc");
    let mut s = review_of(
        &dir,
        &summary(PolicyKind::Bc, &[("bc", SubPolicyRole::Single)]),
        300,
    );
    let v = payload(&mut s);
    assert_eq!(v["policy"]["kind"], "bc");
    let offers = offered(&v);
    assert_eq!(offers.len(), 1);
    assert_eq!(offers[0].0, "critique");
    assert!(
        offers[0]
            .1
            .starts_with("raises the critique scale m of the points that predicted these steps"),
        "{}",
        offers[0].1
    );
    // The critique preview says what it raises.
    let seg = steps(&s, 5, 9);
    let r = handle(
        &mut s,
        &req(
            "POST",
            "/api/preview",
            json!({ "item": { "steps": seg, "feedback": "critique" } }),
        ),
    );
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(json_of(&r)["critiques"].as_array().map(Vec::len), Some(5));
    for bad in [
        json!({ "steps": steps(&s, 10, 20), "feedback": "credit" }),
        json!({ "steps": steps(&s, 10, 20), "feedback": "operator", "operator": "reset_goal" }),
    ] {
        let r = handle(
            &mut s,
            &req(
                "POST",
                "/api/check",
                json!({ "teacher": "t", "items": [bad] }),
            ),
        );
        assert_eq!(r.status, 422);
        let e = json_of(&r)["error"].as_str().expect("error").to_owned();
        assert!(
            e.contains("`bc`") && e.contains("`lwr`, `fps`, `dwl`"),
            "{e}"
        );
    }
    let (st, body) = save(&mut s, json!([{ "steps": seg, "feedback": "critique" }]));
    assert_eq!(st, 200, "{body}");
    let text = std::fs::read_to_string(dir.join("a.toml")).expect("saved");
    let file = AnnotationFile::parse("a.toml", &text).expect("valid");
    assert_eq!(file.annotation().items[0].feedback, Feedback::Critique);
}

#[test]
fn an_fps_log_gives_its_kind_through_the_in_memory_conversion() {
    let dir = scratch("fps-log");
    let policy = summary(
        PolicyKind::Fps,
        &[
            ("left", SubPolicyRole::Primitive { feedback: Some(2) }),
            ("right", SubPolicyRole::Primitive { feedback: None }),
            ("left-feedback", SubPolicyRole::Feedback { primitive: 0 }),
        ],
    );
    let log = dir.join("fps.mcap");
    lfd_dataset::synthetic::write_synthetic_log(
        &log,
        &lfd_dataset::synthetic::SyntheticSpec {
            duration_s: 9.5,
            episode_s: 4.0,
            execution: true,
            policy_json: Some(policy.to_string()),
            ..lfd_dataset::synthetic::SyntheticSpec::default()
        },
    )
    .expect("log");
    let mut s = lfd_review::open(&options(log, &dir.join("a.toml"))).expect("open");
    assert_eq!(s.review.policy.kind, PolicyKind::Fps);
    assert_eq!(s.review.policy.source, KindSource::Log);
    let v = payload(&mut s);
    assert_eq!(v["sub_policies"], json!(["left", "right", "left-feedback"]));
    assert_eq!(v["policy"]["sub_policies"][2]["role"], "feedback");
    let offers = offered(&v);
    assert_eq!(
        offers.iter().map(|o| o.0.as_str()).collect::<Vec<_>>(),
        ["operator", "credit"]
    );
    assert!(offers.iter().all(|o| o.1.contains("mu + 5 sigma")));
}

/// A `bc` bundle on the positioning task (critique-scaled 1-NN on the
/// policy crate's synthetic demonstrations).
fn bc_bundle(path: &Path) {
    let task = lfd_task::Positioning::new();
    let demos = lfd_policy::synthetic::positioning_demonstrations(
        &task,
        &[(2.0, 0.5, 0.3), (2.5, -1.0, -0.6), (1.5, 1.5, 1.2)],
        40,
        3,
    )
    .expect("demonstrations");
    let policy = Policy::new(
        &task,
        vec![SubPolicy::bc(
            "bc",
            SubPolicyRole::Single,
            BcPolicy::fit(demos).expect("fit"),
        )],
        Selector::Single,
    )
    .expect("policy");
    let bytes = policy
        .to_bundle_bytes(&BundleInfo {
            software_version: "kinds test".into(),
            robot_profile: Some("rmp200".into()),
            provenance: Vec::new(),
            dwl_history: Vec::new(),
        })
        .expect("bundle");
    std::fs::write(path, bytes).expect("write bundle");
}

#[test]
fn without_a_logged_policy_the_bundle_says_the_kind_and_without_either_lwr() {
    let dir = scratch("bundle-kind");
    let input = repo().join("fixtures/datasets/exec-positioning.parquet");
    let bundle = dir.join("bc.lfdb");
    bc_bundle(&bundle);
    let mut opts = options(input.clone(), &dir.join("a.toml"));
    opts.bundle = Some(bundle);
    let mut s = lfd_review::open(&opts).expect("open");
    assert_eq!(s.review.policy.kind, PolicyKind::Bc);
    assert_eq!(s.review.policy.source, KindSource::Bundle);
    let v = payload(&mut s);
    assert_eq!(
        offered(&v).into_iter().map(|o| o.0).collect::<Vec<_>>(),
        ["critique"]
    );
    assert_eq!(v["policy"]["source"], "bundle");

    let s = lfd_review::open(&options(input, &dir.join("b.toml"))).expect("open");
    assert_eq!(s.review.policy.kind, PolicyKind::Lwr);
    assert_eq!(s.review.policy.source, KindSource::Default);
    assert!(s.review.policy.description.contains("assumed"));
}

#[test]
fn an_opened_file_with_feedback_the_kind_cannot_use_is_flagged_and_never_saved_as_is() {
    let dir = scratch("loaded-critique");
    let input = repo().join("fixtures/datasets/exec-positioning.parquet");
    let first = lfd_review::load(&options(input.clone(), &dir.join("x.toml"))).expect("load");
    let (a, b) = (first.steps[5].step_index, first.steps[9].step_index);
    let annotation = Annotation {
        teacher: "old".into(),
        task: Some(first.task_name.clone()),
        operator_set: Some(first.operators.name().to_owned()),
        allow_operator_overlap: false,
        execution: ExecutionRef {
            log_sha256: first.log_sha256.clone(),
            episode_id: first.episode_id,
        },
        items: vec![Item {
            segment: Segment::Steps { first: a, last: b },
            feedback: Feedback::Critique,
            note: None,
        }],
    };
    let file = dir.join("old.toml");
    let text = annotation.to_toml();
    std::fs::write(&file, &text).expect("write");
    let mut s = lfd_review::open(&options(input, &file)).expect("open");
    assert_eq!(s.doc.state, FileState::Loaded);
    let msg = s.doc.message.clone().expect("a message");
    assert!(
        msg.contains("item 1 (critique, ") && msg.contains("Delete that item"),
        "{msg}"
    );
    let v = payload(&mut s);
    assert_eq!(v["annotation"]["items"].as_array().map(Vec::len), Some(1));
    let (st, body) = save(&mut s, json!([{ "steps": [a, b], "feedback": "critique" }]));
    assert_eq!(st, 422, "{body}");
    assert_eq!(std::fs::read_to_string(&file).expect("file"), text);
    // Without the critique it saves.
    let (st, body) = save(&mut s, json!([{ "steps": [a, b], "feedback": "credit" }]));
    assert_eq!(st, 200, "{body}");
}

#[test]
fn a_logged_kind_this_build_does_not_know_is_refused_naming_it() {
    let dir = scratch("unknown-kind");
    let input = dir.join("exec.parquet");
    let policy = json!({ "kind": "qlearn", "sub_policies": [] });
    lfd_review::synthetic::write_execution_of(&input, 60, Some(&policy)).expect("dataset");
    let e = lfd_review::open(&options(input, &dir.join("a.toml"))).expect_err("refused");
    let msg = e.to_string();
    assert!(
        msg.contains("exec.parquet")
            && msg.contains("`qlearn`")
            && msg.contains("lwr, bc, fps, dwl"),
        "{msg}"
    );
}
