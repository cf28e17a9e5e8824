//! The review page in a real browser (Debian's headless Chromium driven
//! through chromedriver): load the fixture execution, select a segment by
//! dragging on the path, choose an operator and its parameter, preview,
//! add, tag a second segment during playback and credit it, save; the
//! saved file validates, applies through `FeedbackSession` to exactly the
//! expected points, and `lfd apply` (its library half) takes it. Then the
//! file is reopened and edited, and a malformed file is shown and not
//! overwritten. A `dwl` review offers only corrections and credit, each
//! naming the source it goes to, keys its sources and colours the path by
//! them. Runs made in the simulated world are drawn with what they were
//! about: a trajectory run over its target path, a ball run with the ball,
//! a racetrack `dwl` run inside its track with its sources per step.
//! Screenshots: `target/review-artifacts/*.png`.
//!
//! Skips (saying so) when chromium or chromedriver is missing, unless
//! `LFD_REQUIRE_BROWSER=1`, when that is a failure.

#[path = "browser/webdriver.rs"]
mod webdriver;

use std::path::{Path, PathBuf};

use lfd_feedback::{AnnotationFile, Feedback, FeedbackSession, Segment};
use lfd_review::{OperatorChoice, ReviewOptions, Server};
use serde_json::json;
use webdriver::{Browser, artefact_dir, browser_available};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn options(annotations: &Path) -> ReviewOptions {
    let r = repo();
    ReviewOptions {
        input: r.join("fixtures/logs/exec-positioning.mcap"),
        bundle: Some(r.join("fixtures/bundles/positioning-small.lfdb")),
        annotations: Some(annotations.to_path_buf()),
        demos: vec![r.join("fixtures/datasets/demo-positioning.parquet")],
        operators: OperatorChoice::TaskDefault,
        teacher: Some("browser-test".to_owned()),
        ..ReviewOptions::default()
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("review-browser-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn open_page(b: &Browser, server: &Server) {
    b.goto(&server.url());
    b.wait_for(
        "window.lfdReview && window.lfdReview.ready",
        "the page to load",
    );
}

/// A review of `input` (with `bundle`'s thresholds when given) writing
/// `annotations`, with the task's own operators, open in a 1400 x 1000
/// browser. Keep the server alive as long as the page is used.
fn serve(input: PathBuf, bundle: Option<PathBuf>, annotations: &Path) -> (Server, Browser) {
    let opts = ReviewOptions {
        input,
        bundle,
        annotations: Some(annotations.to_path_buf()),
        operators: OperatorChoice::TaskDefault,
        teacher: Some("browser-test".to_owned()),
        ..ReviewOptions::default()
    };
    let server = Server::start(lfd_review::open(&opts).expect("open"), 0).expect("server");
    let b = Browser::start(1400, 1000);
    open_page(&b, &server);
    (server, b)
}

fn point(b: &Browser, i: usize) -> (f64, f64) {
    let v = b.js(
        "return window.lfdReview.pointToClient(arguments[0]);",
        json!([i]),
    );
    (v["x"].as_f64().expect("x"), v["y"].as_f64().expect("y"))
}

#[test]
fn select_apply_save_reopen_in_chromium() {
    if !browser_available("select_apply_save_reopen_in_chromium") {
        return;
    }
    let art = artefact_dir(env!("CARGO_TARGET_TMPDIR"));
    let dir = scratch("main");
    let file = dir.join("exec-positioning-ep0.toml");
    let state = lfd_review::open(&options(&file)).expect("open review");
    let steps: Vec<u64> = state.review.steps.iter().map(|s| s.step_index).collect();
    let server = Server::start(state, 0).expect("server");
    let b = Browser::start(1400, 1200);
    open_page(&b, &server);
    b.screenshot(&art.join("01-loaded.png"));
    // An LWR policy reads no critique scale: the page offers no critique.
    assert_eq!(
        b.js(
            "return document.querySelectorAll('input[name=choice][data-feedback=critique]').length;",
            json!([])
        ),
        json!(0)
    );

    // Interactive tagging: play, tag a start and an end, pause.
    b.click("#speed");
    b.click("#speed option[value='2']");
    b.js("document.activeElement.blur();", json!([]));
    b.key(" ");
    std::thread::sleep(std::time::Duration::from_millis(400));
    b.key("t");
    std::thread::sleep(std::time::Duration::from_millis(600));
    b.key("t");
    b.key(" ");
    let tagged = b.js("return window.lfdReview.state.sel;", json!([]));
    let (t0, t1) = (
        tagged[0].as_u64().expect("tag start") as usize,
        tagged[1].as_u64().expect("tag end") as usize,
    );
    assert!(t0 < t1 && t1 < 110, "tagged segment {t0}..{t1}");
    b.click("input[name=choice][data-feedback=credit]");
    b.wait_for(
        "document.getElementById('preview-summary')",
        "the credit preview",
    );
    assert!(
        b.text("#preview-summary")
            .contains(&format!("adds {} point(s)", t1 - t0 + 1))
    );
    b.click("#add");
    b.wait_for(
        "document.querySelectorAll('#items li').length === 1",
        "the first item",
    );

    // Drag along the path from position 120 to 170.
    let (a, z) = (120usize, 170usize);
    let pts: Vec<(f64, f64)> = (a..=z).step_by(5).map(|i| point(&b, i)).collect();
    b.drag(&pts, 15);
    let sel = b.js("return window.lfdReview.state.sel;", json!([]));
    // Near the goal the robot is slow: consecutive points are a third of a
    // pixel apart there, so the pointer's whole-pixel end may pick a
    // neighbour of the last point; the rest of the test uses what was
    // selected.
    let end = sel[1].as_u64().expect("selection end") as usize;
    assert_eq!(sel[0], json!(a), "the drag starts where it was pressed");
    assert!(
        end.abs_diff(z) <= 2,
        "the drag selects the dragged stretch: {sel}"
    );
    let z = end;
    assert!(
        b.text("#selection")
            .starts_with(&format!("steps {}–{}", steps[a], steps[z])),
        "{}",
        b.text("#selection")
    );
    b.click("input[name=choice][data-operator=turn_tightness]");
    b.click("select[data-operator=turn_tightness] option[value=more]");
    b.wait_for(
        "(document.getElementById('preview-summary')||{}).textContent && document.getElementById('preview-summary').textContent.includes('[more]')",
        "the operator preview",
    );
    let summary = b.text("#preview-summary");
    assert!(
        summary.contains(&format!("adds {} corrected point(s)", z - a + 1)),
        "{summary}"
    );
    b.screenshot(&art.join("02-preview-turn-tightness.png"));
    b.type_into("#note", "too wide at the end");
    b.click("#add");
    b.wait_for(
        "document.querySelectorAll('#items li').length === 2",
        "the second item",
    );
    b.click("#save");
    b.wait_for(
        "document.getElementById('save-status').textContent.startsWith('saved')",
        "the save",
    );
    b.screenshot(&art.join("03-saved.png"));

    // The file validates and applies to exactly the expected points.
    let text = std::fs::read_to_string(&file).expect("saved file");
    let parsed = AnnotationFile::parse(&file.display().to_string(), &text).expect("valid file");
    let ann = parsed.annotation();
    assert_eq!(ann.teacher, "browser-test");
    assert_eq!(ann.items.len(), 2);
    assert_eq!(
        ann.items[0].segment,
        Segment::Steps {
            first: steps[t0],
            last: steps[t1]
        }
    );
    assert_eq!(ann.items[0].feedback, Feedback::Credit);
    assert_eq!(
        ann.items[1].segment,
        Segment::Steps {
            first: steps[a],
            last: steps[z]
        }
    );
    assert_eq!(
        ann.items[1].feedback,
        Feedback::Operator {
            name: "turn_tightness".into(),
            param: Some("more".into())
        }
    );
    assert_eq!(ann.items[1].note.as_deref(), Some("too wide at the end"));

    let fresh = lfd_review::load(&options(&file)).expect("reload");
    let mut session = FeedbackSession::new(fresh.task().expect("task"), fresh.operators.clone())
        .expect("session");
    let batch = session.apply(&parsed, &fresh.trace).expect("applies");
    let executed: Vec<Vec<f64>> = fresh.trace.steps[a..=z]
        .iter()
        .map(|s| s.a.clone())
        .collect();
    let expected = fresh
        .operators
        .correct_actions("turn_tightness", Some("more"), &executed)
        .expect("operator");
    let credit = t1 - t0 + 1;
    assert_eq!(batch.points.len(), credit + (z - a + 1));
    for (k, p) in batch.points[..credit].iter().enumerate() {
        let s = &fresh.trace.steps[t0 + k];
        assert_eq!(
            (p.origin.step_index, &p.action, &p.observation),
            (s.step_index, &s.a, &s.z)
        );
    }
    for (k, p) in batch.points[credit..].iter().enumerate() {
        let s = &fresh.trace.steps[a + k];
        assert_eq!(p.origin.step_index, s.step_index);
        assert_eq!(p.observation, s.z, "an action operator keeps z");
        assert_eq!(
            p.action, expected[k],
            "corrected action at step {}",
            s.step_index
        );
        assert!(
            p.action[0] < s.a[0] && p.action[1] >= s.a[1],
            "more = v dec, omega inc"
        );
    }

    // `lfd apply` takes it: demonstrations plus the two items' points.
    let r = repo();
    let out = dir.join("train.parquet");
    let report = lfd_pipeline::apply::apply(&lfd_pipeline::apply::ApplyOptions {
        datasets: vec![
            r.join("fixtures/datasets/demo-positioning.parquet"),
            r.join("fixtures/datasets/exec-positioning.parquet"),
        ],
        annotations: vec![file.clone()],
        task: None,
        operators: lfd_pipeline::apply::OperatorChoice::TaskDefault,
        policy: None,
        kappa: None,
        out: out.clone(),
    })
    .expect("lfd apply accepts the saved file");
    assert_eq!(
        report.sources.get("correction").copied(),
        Some((z - a + 1) as u64),
        "{report:?}"
    );
    assert_eq!(
        report.sources.get("positive_credit").copied(),
        Some(credit as u64),
        "{report:?}"
    );
    assert_eq!(report.annotations[0].points, batch.points.len() as u64);

    // Reopen: the items come back; delete the credit and save again.
    drop(server);
    let server =
        Server::start(lfd_review::open(&options(&file)).expect("reopen"), 0).expect("server");
    open_page(&b, &server);
    b.wait_for(
        "document.querySelectorAll('#items li').length === 2",
        "the reopened items",
    );
    assert!(b.text("#file-banner").contains("opened 2 item(s)"));
    b.click("#items li[data-index='0'] button.delete");
    b.click("#save");
    b.wait_for(
        "document.getElementById('save-status').textContent.startsWith('saved 1 item')",
        "the second save",
    );
    b.screenshot(&art.join("04-reopened-edited.png"));
    let again =
        AnnotationFile::parse("f", &std::fs::read_to_string(&file).expect("file")).expect("valid");
    assert_eq!(again.annotation().items.len(), 1);
    assert_eq!(again.annotation().items[0], ann.items[1]);
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("dir")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn malformed_file_is_shown_and_not_overwritten_in_chromium() {
    if !browser_available("malformed_file_is_shown_and_not_overwritten_in_chromium") {
        return;
    }
    let art = artefact_dir(env!("CARGO_TARGET_TMPDIR"));
    let dir = scratch("malformed");
    let file = dir.join("broken.toml");
    let garbage = "version = 1\nteacher = \"x\"\n[execution]\nlog_sha256 = \"nope\"\nepisode = 0\n";
    std::fs::write(&file, garbage).expect("write");
    let server =
        Server::start(lfd_review::open(&options(&file)).expect("open"), 0).expect("server");
    let b = Browser::start(1400, 1200);
    open_page(&b, &server);
    let banner = b.text("#file-banner");
    assert!(
        banner.contains("broken.toml:4"),
        "names the file and line: {banner}"
    );
    assert!(banner.contains("will not be overwritten"), "{banner}");
    // Add an item and try to save over it.
    let pts: Vec<(f64, f64)> = (40..=80).step_by(10).map(|i| point(&b, i)).collect();
    b.drag(&pts, 10);
    b.click("input[name=choice][data-feedback=credit]");
    b.wait_for("document.getElementById('preview-summary')", "the preview");
    b.click("#add");
    b.wait_for(
        "document.querySelectorAll('#items li').length === 1",
        "the item",
    );
    b.click("#save");
    b.wait_for(
        "document.getElementById('save-status').className.includes('bad')",
        "the refusal",
    );
    assert!(b.text("#save-status").contains("was not overwritten"));
    b.screenshot(&art.join("05-malformed-refused.png"));
    assert_eq!(
        std::fs::read_to_string(&file).expect("file"),
        garbage,
        "untouched"
    );
    // Save as: a new file beside it, the broken one still untouched.
    b.click("#save-as");
    b.wait_for(
        "document.getElementById('save-status').textContent.startsWith('saved')",
        "the save as",
    );
    let new = dir.join("broken.1.toml");
    AnnotationFile::parse("n", &std::fs::read_to_string(&new).expect("new file")).expect("valid");
    assert_eq!(
        std::fs::read_to_string(&file).expect("file"),
        garbage,
        "still untouched"
    );
}

#[test]
fn a_dwl_review_shows_its_sources_and_offers_only_what_dwl_uses_in_chromium() {
    if !browser_available(
        "a_dwl_review_shows_its_sources_and_offers_only_what_dwl_uses_in_chromium",
    ) {
        return;
    }
    let art = artefact_dir(env!("CARGO_TARGET_TMPDIR"));
    let dir = scratch("dwl");
    let support = lfd_policy::SupportStats::from_distances(&[0.3; 10]);
    let policy = lfd_policy::PolicySummary {
        kind: lfd_policy::PolicyKind::Dwl,
        sub_policies: ["demo", "feedback_p", "feedback_c"]
            .iter()
            .map(|n| lfd_policy::SubPolicySummary {
                name: (*n).to_owned(),
                role: lfd_policy::SubPolicyRole::Source,
                method: lfd_policy::Method::Lwr,
                points: 10,
                support,
            })
            .collect(),
    };
    let input = dir.join("dwl.parquet");
    lfd_review::synthetic::write_execution_of(
        &input,
        600,
        Some(&serde_json::to_value(&policy).expect("json")),
    )
    .expect("dataset");
    let file = dir.join("dwl.toml");
    let (_server, b) = serve(input, None, &file);

    // Only corrections and credit, each with where it goes.
    let offers = b.js(
        "return [...document.querySelectorAll('#choices .offer')].map(e => [e.dataset.offer, e.textContent]);",
        json!([]),
    );
    let offers = offers.as_array().expect("offers");
    assert_eq!(offers.len(), 2, "{offers:?}");
    assert_eq!(offers[0][0], "operator");
    assert!(offers[0][1].as_str().expect("text").contains("feedback_c"));
    assert_eq!(offers[1][0], "credit");
    assert!(offers[1][1].as_str().expect("text").contains("feedback_p"));
    let critiques = b.js(
        "return document.querySelectorAll('input[name=choice][data-feedback=critique]').length;",
        json!([]),
    );
    assert_eq!(critiques, json!(0), "no critique for dwl");
    // The colour key names the three sources; the path colours by source.
    let key = b.js(
        "return [...document.querySelectorAll('#sublegend .keyitem')].map(e => e.dataset.subPolicy);",
        json!([]),
    );
    assert_eq!(key, json!(["demo", "feedback_p", "feedback_c"]));
    assert!(b.text("#policy-note").contains("Policy kind dwl"));
    assert!(b.text("#runinfo").contains("dwl policy"));
    b.click("#color-mode");
    b.click("#color-mode option[value='sub_policy']");
    b.wait_for(
        "window.lfdReview.state.colorMode === 'sub_policy'",
        "the sub-policy colouring",
    );
    assert_eq!(
        b.js(
            "return document.getElementById('legend').hidden;",
            json!([])
        ),
        json!(true),
        "the support legend gives way to the source key"
    );
    // Credit a stretch and save: the file holds only what dwl uses.
    let pts: Vec<(f64, f64)> = (100..=160).step_by(6).map(|i| point(&b, i)).collect();
    b.drag(&pts, 10);
    b.click("input[name=choice][data-feedback=credit]");
    b.wait_for("document.getElementById('preview-summary')", "the preview");
    b.click("#add");
    b.wait_for(
        "document.querySelectorAll('#items li').length === 1",
        "the item",
    );
    b.screenshot(&art.join("06-dwl-sources.png"));
    b.click("#save");
    b.wait_for(
        "document.getElementById('save-status').textContent.startsWith('saved')",
        "the save",
    );
    let text = std::fs::read_to_string(&file).expect("saved");
    let parsed = AnnotationFile::parse("dwl.toml", &text).expect("valid");
    assert_eq!(parsed.annotation().items.len(), 1);
    assert_eq!(parsed.annotation().items[0].feedback, Feedback::Credit);
}

/// A trajectory-following execution made in the simulated world: a policy
/// fitted on one subgoal demonstration along the study's sinusoid, run
/// along it; its log (the bundle attached) and the bundle.
fn trajectory_run(dir: &Path) -> (PathBuf, PathBuf) {
    use lfd_world::{
        DemonstrationTeacherConfig, EpisodeSpec, PositioningWorld, SubgoalTeacher, study_subgoals,
    };
    let world = PositioningWorld::trajectory_following().expect("world");
    let path = lfd_task::Trajectory::study_sinusoid();
    let spec = EpisodeSpec::trajectory_demonstration(0, path.clone(), 1, "sim-subgoal");
    let mut teacher = SubgoalTeacher::new(
        DemonstrationTeacherConfig::default(),
        &world.config().profile,
        &study_subgoals(),
        2,
    )
    .expect("teacher");
    let demo = world.run_demonstration(&spec, &mut teacher).expect("demo");
    let mut d = lfd_policy::Dataset::new(3, 2).expect("dims");
    for (i, s) in demo.steps.iter().enumerate() {
        d.push(
            lfd_policy::PointMeta::new(i as u64, lfd_policy::SourceKind::Demonstration, "sim"),
            &s.z,
            &s.a,
        )
        .expect("point");
    }
    let policy =
        lfd_testkit::bundles::lwr_policy(&lfd_task::TrajectoryFollowing::new(), "demonstration", d);
    let file = lfd_testkit::bundles::bundle_file(&policy, "rmp200");
    let bundle = dir.join("trajectory.lfdb");
    std::fs::write(&bundle, &file.bytes).expect("bundle");
    let exec = world
        .run_execution(
            &EpisodeSpec::trajectory_execution(1, path, 3),
            &policy,
            &file,
        )
        .expect("execution");
    let log = dir.join("trajectory-exec.mcap");
    std::fs::write(&log, &exec.log.expect("log").bytes).expect("log");
    (log, bundle)
}

#[test]
fn a_trajectory_run_is_drawn_over_its_target_path_in_chromium() {
    if !browser_available("a_trajectory_run_is_drawn_over_its_target_path_in_chromium") {
        return;
    }
    let art = artefact_dir(env!("CARGO_TARGET_TMPDIR"));
    let dir = scratch("trajectory");
    let (input, bundle) = trajectory_run(&dir);
    let (_server, b) = serve(input, Some(bundle), &dir.join("advice.toml"));
    // The page has the reference path, the sinusoid from the log, and its
    // key; the task's operators are Table 5.1's.
    let n = b.js(
        "return (window.lfdReview.state.data.trajectory || []).length;",
        json!([]),
    );
    let expected = lfd_task::Trajectory::study_sinusoid()
        .waypoints_world()
        .len();
    assert_eq!(n, json!(expected));
    let end = b.js(
        "const t = window.lfdReview.state.data.trajectory; return t[t.length - 1];",
        json!([]),
    );
    let end: Vec<f64> = serde_json::from_value(end).expect("a point");
    assert_eq!(end, [4.0, lfd_task::Trajectory::study_sinusoid_y_m(4.0)]);
    assert_eq!(
        b.js(
            "return document.getElementById('trajectory-key').hidden;",
            json!([])
        ),
        json!(false)
    );
    let ops = b.js(
        "return [...document.querySelectorAll('input[name=choice][data-feedback=operator]')].map(e => e.dataset.operator);",
        json!([]),
    );
    let ops = ops.to_string();
    assert!(
        ops.contains("tr_static_large") && ops.contains("rot_static_small"),
        "{ops}"
    );
    // The whole path and the sinusoid are in view: its end is on the
    // canvas.
    let inside = b.js(
        "const c = document.getElementById('map').getBoundingClientRect(); \
         const p = window.lfdReview.pointToClient(window.lfdReview.state.n - 1); \
         return p.x > c.left && p.x < c.right && p.y > c.top && p.y < c.bottom;",
        json!([]),
    );
    assert_eq!(inside, json!(true));
    b.screenshot(&art.join("07-trajectory.png"));
}

/// A ball-interception execution made in the simulated world: a `bc`
/// policy of a few teacher demonstrations (their changes of speed), run
/// from a start of its own; its log (the bundle attached) and the bundle.
fn ball_run(dir: &Path) -> (PathBuf, PathBuf) {
    use lfd_world::ball::{BallStart, BallTeacher};
    use lfd_world::{EpisodeSpec, PositioningWorld};
    let world = PositioningWorld::ball_interception().expect("world");
    let mut d = lfd_policy::Dataset::new(6, 2).expect("dims");
    let mut id = 0u64;
    for k in 0..4u32 {
        let start = BallStart::draw(31, u64::from(k)).expect("start");
        let spec = EpisodeSpec::ball_demonstration(k, start, 1, "ball-teacher");
        let demo = world
            .run_demonstration(&spec, &mut BallTeacher::default())
            .expect("demo");
        let mut last = [0.0, 0.0];
        for s in &demo.steps {
            let change = [s.a[0] - last[0], s.a[1] - last[1]];
            last = [s.a[0], s.a[1]];
            d.push(
                lfd_policy::PointMeta::new(id, lfd_policy::SourceKind::Demonstration, "sim"),
                &s.z,
                &change,
            )
            .expect("point");
            id += 1;
        }
    }
    let policy = lfd_testkit::bundles::bc_policy(&lfd_task::BallInterception::new(), d);
    let file = lfd_testkit::bundles::bundle_file(&policy, lfd_world::ball::BALL_PROFILE_NAME);
    let bundle = dir.join("ball.lfdb");
    std::fs::write(&bundle, &file.bytes).expect("bundle");
    // A start whose run lasts a while, so there is a path to critique.
    let exec = (10..40u64)
        .map(|i| {
            let start = BallStart::draw(32, i).expect("start");
            world
                .run_execution(&EpisodeSpec::ball_execution(9, start, 3), &policy, &file)
                .expect("execution")
        })
        .find(|r| r.steps.len() >= 45)
        .expect("a run of 1.5 s among 30 starts");
    let log = dir.join("ball-exec.mcap");
    std::fs::write(&log, &exec.log.expect("log").bytes).expect("log");
    (log, bundle)
}

#[test]
fn a_ball_run_is_drawn_with_the_ball_and_offers_critiques_only_in_chromium() {
    if !browser_available("a_ball_run_is_drawn_with_the_ball_and_offers_critiques_only_in_chromium")
    {
        return;
    }
    let art = artefact_dir(env!("CARGO_TARGET_TMPDIR"));
    let dir = scratch("ball");
    let (input, bundle) = ball_run(&dir);
    let (_server, b) = serve(input, Some(bundle), &dir.join("critique.toml"));
    // The ball's path: one point per displayed step, where the sensor saw it.
    let counts = b.js(
        "const d = window.lfdReview.state.data; \
         return [d.ball.length, d.steps.x.length, d.ball.filter(p => p).length];",
        json!([]),
    );
    let counts: Vec<usize> = serde_json::from_value(counts).expect("counts");
    assert_eq!(counts[0], counts[1]);
    assert_eq!(counts[2], counts[1], "every step saw the ball");
    assert_eq!(
        b.js(
            "return document.getElementById('ball-key').hidden;",
            json!([])
        ),
        json!(false)
    );
    // A bc review offers critiques only: no operator, no credit.
    let offered = b.js(
        "return [...document.querySelectorAll('input[name=choice]')].map(e => e.dataset.feedback);",
        json!([]),
    );
    let offered: Vec<String> = serde_json::from_value(offered).expect("choices");
    assert!(!offered.is_empty(), "something is offered");
    assert!(offered.iter().all(|f| f == "critique"), "{offered:?}");
    assert!(
        b.text("#policy-note").contains("Policy kind bc"),
        "{}",
        b.text("#policy-note")
    );
    // The ball's first point is on the canvas too.
    let inside = b.js(
        "const c = document.getElementById('map').getBoundingClientRect(); \
         const p = window.lfdReview.state.data.ball[0]; \
         const q = window.lfdReview.worldToClient(p[0], p[1]); \
         return q.x > c.left && q.x < c.right && q.y > c.top && q.y < c.bottom;",
        json!([]),
    );
    assert_eq!(inside, json!(true));
    b.screenshot(&art.join("08-ball.png"));
}

/// A racetrack execution made in the simulated world (the simplified
/// racetrack of thesis 7.2, range-finders, task `racetrack-ranges`): a `dwl`
/// policy whose three sources (`demo`, `feedback_p`, `feedback_c`) are the
/// track teacher's demonstrations of three seeds, run from the track's
/// start; its log (the track, the odometry origin and the bundle in it) and
/// the bundle.
fn racetrack_run(dir: &Path) -> (PathBuf, PathBuf) {
    use std::sync::Arc;

    use lfd_world::teachers::track::TrackTeacher;
    use lfd_world::{DemonstrationTeacherConfig, EpisodeSpec, PositioningWorld};
    let world = PositioningWorld::racetrack_ranges().expect("world");
    let track = Arc::new(lfd_track::shipped::simplified_racetrack().expect("shipped track"));
    let mut id = 0u64;
    let mut source = |seed: u64| {
        let spec =
            EpisodeSpec::track_demonstration(seed as u32, Arc::clone(&track), seed, "sim-teleop");
        let mut teacher = TrackTeacher::new(
            DemonstrationTeacherConfig::default(),
            &world.config().profile,
            Arc::clone(&track),
            seed,
        )
        .expect("teacher");
        let demo = world.run_demonstration(&spec, &mut teacher).expect("demo");
        let mut d = lfd_policy::Dataset::new(5, 2).expect("dims");
        for s in &demo.steps {
            // The task's action: the speed and the heading change of a step.
            let a = [s.a[0], s.a[1] * lfd_task::CONTROL_PERIOD_S];
            d.push(
                lfd_policy::PointMeta::new(id, lfd_policy::SourceKind::Demonstration, "sim"),
                &s.z,
                &a,
            )
            .expect("point");
            id += 1;
        }
        d
    };
    let sources = [
        ("demo", source(0)),
        ("feedback_p", source(1)),
        ("feedback_c", source(2)),
    ];
    let policy = lfd_testkit::bundles::dwl_policy(&lfd_task::RacetrackRanges::new(), sources);
    let file = lfd_testkit::bundles::bundle_file(&policy, lfd_world::racetrack::TRACK_PROFILE_NAME);
    let bundle = dir.join("racetrack.lfdb");
    std::fs::write(&bundle, &file.bytes).expect("bundle");
    let exec = world
        .run_execution(
            &EpisodeSpec::track_execution(7, Arc::clone(&track), 7),
            &policy,
            &file,
        )
        .expect("execution");
    eprintln!(
        "racetrack run: {} steps, {:?}, completion {:?} %",
        exec.steps.len(),
        exec.end,
        exec.metrics.get("completion_percent")
    );
    let log = dir.join("racetrack-exec.mcap");
    std::fs::write(&log, &exec.log.expect("log").bytes).expect("log");
    (log, bundle)
}

#[test]
fn a_racetrack_run_is_drawn_inside_its_track_with_its_sources_in_chromium() {
    if !browser_available("a_racetrack_run_is_drawn_inside_its_track_with_its_sources_in_chromium")
    {
        return;
    }
    let art = artefact_dir(env!("CARGO_TARGET_TMPDIR"));
    let dir = scratch("racetrack");
    let (input, bundle) = racetrack_run(&dir);
    let (_server, b) = serve(input, Some(bundle), &dir.join("racetrack.toml"));
    // The track from the log, in the run's odometry frame (the log says
    // where that frame starts: the track's start).
    let track = b.js(
        "const t = window.lfdReview.state.data.track; \
         return t && [t.name, t.origin, t.left.length, t.right.length, t.inset.left.length];",
        json!([]),
    );
    let n = lfd_track::shipped::simplified_racetrack()
        .expect("shipped")
        .centreline_m()
        .len();
    assert_eq!(track, json!(["simplified-racetrack", "log", n, n, n]));
    assert_eq!(
        b.js(
            "return document.getElementById('track-key').hidden;",
            json!([])
        ),
        json!(false)
    );
    assert!(
        b.text("#track-key").contains("simplified-racetrack"),
        "{}",
        b.text("#track-key")
    );
    // A dwl review: its sources keyed and named per step, corrections and
    // credit offered.
    let key = b.js(
        "return [...document.querySelectorAll('#sublegend .keyitem')].map(e => e.dataset.subPolicy);",
        json!([]),
    );
    assert_eq!(key, json!(["demo", "feedback_p", "feedback_c"]));
    let used = b.js(
        "return [...new Set(window.lfdReview.state.data.steps.sub_policy)].sort();",
        json!([]),
    );
    let used: Vec<i64> = serde_json::from_value(used).expect("sources");
    assert!(
        !used.is_empty() && used.iter().all(|k| (0..3).contains(k)),
        "every step names one of the three sources: {used:?}"
    );
    assert!(b.text("#policy-note").contains("Policy kind dwl"));
    let offered = b.js(
        "return [...document.querySelectorAll('#choices .offer')].map(e => e.dataset.offer);",
        json!([]),
    );
    assert_eq!(offered, json!(["operator", "credit"]));
    // The path lies inside the track: every step within the borders (the
    // world stops a run that leaves the inset track), the start and the
    // end on the canvas.
    let t = lfd_track::shipped::simplified_racetrack().expect("shipped");
    let xy = b.js(
        "const s = window.lfdReview.state.data.steps; return s.x.map((x, i) => [x, s.y[i]]);",
        json!([]),
    );
    let xy: Vec<[f64; 2]> = serde_json::from_value(xy).expect("path");
    assert!(xy.len() > 30, "{} steps", xy.len());
    let outside = xy.iter().filter(|p| !t.contains(**p, 0.0)).count();
    assert_eq!(outside, 0, "steps outside the track's borders");
    let inside = b.js(
        "const c = document.getElementById('map').getBoundingClientRect(); \
         const on = (p) => p.x > c.left && p.x < c.right && p.y > c.top && p.y < c.bottom; \
         const t = window.lfdReview.state.data.track; \
         const f = t.left[t.left.length - 1]; \
         return [on(window.lfdReview.pointToClient(0)), \
                 on(window.lfdReview.pointToClient(window.lfdReview.state.n - 1)), \
                 on(window.lfdReview.worldToClient(f[0], f[1]))];",
        json!([]),
    );
    assert_eq!(inside, json!([true, true, true]));
    b.screenshot(&art.join("09-racetrack.png"));
    // Coloured by source: the key becomes the legend.
    b.click("#color-mode");
    b.click("#color-mode option[value='sub_policy']");
    b.wait_for(
        "window.lfdReview.state.colorMode === 'sub_policy'",
        "the source colouring",
    );
    // Close the open list (Escape also clears the page's empty selection).
    b.key("\u{E00C}");
    b.screenshot(&art.join("10-racetrack-sources.png"));
}
