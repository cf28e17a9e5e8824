//! The server and its JSON API without a browser: fixed routes and path
//! refusal, loopback bind and Host checks, the review payload, previews
//! against the operator set, item checks, atomic saves, and annotation
//! files that are malformed, foreign, changed on disk or appeared meanwhile.

#[path = "browser/webdriver.rs"]
mod webdriver;

use std::path::{Path, PathBuf};

use lfd_feedback::AnnotationFile;
use lfd_review::{
    AnnotationDoc, FileState, OperatorChoice, Request, Response, ReviewOptions, ReviewState,
    Server, SupportSource, handle,
};
use serde_json::{Value, json};
use webdriver::{http, http_raw};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("review-api-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn options(annotations: &Path, bundle: bool) -> ReviewOptions {
    let r = repo();
    ReviewOptions {
        input: r.join("fixtures/datasets/exec-positioning.parquet"),
        bundle: bundle.then(|| r.join("fixtures/bundles/positioning-small.lfdb")),
        annotations: Some(annotations.to_path_buf()),
        demos: vec![r.join("fixtures/datasets/demo-positioning.parquet")],
        operators: OperatorChoice::TaskDefault,
        teacher: Some("api-test".into()),
        ..ReviewOptions::default()
    }
}

fn state(annotations: &Path) -> ReviewState {
    lfd_review::open(&options(annotations, true)).expect("open review")
}

fn req(method: &str, path: &str, body: Option<Value>) -> Request {
    Request {
        method: method.into(),
        path: path.into(),
        body: body
            .map(|b| serde_json::to_vec(&b).expect("json"))
            .unwrap_or_default(),
    }
}

fn json_of(r: &Response) -> Value {
    serde_json::from_slice(&r.body).expect("JSON body")
}

/// Step indices of the displayed positions.
fn idx(s: &ReviewState) -> Vec<u64> {
    s.review.steps.iter().map(|v| v.step_index).collect()
}

fn item(ix: &[u64], a: usize, b: usize, feedback: &str, op: Option<(&str, Option<&str>)>) -> Value {
    let mut v = json!({ "steps": [ix[a], ix[b]], "feedback": feedback });
    if let Some((name, param)) = op {
        v["operator"] = json!(name);
        if let Some(p) = param {
            v["param"] = json!(p);
        }
    }
    v
}

#[test]
fn fixed_routes_only_no_file_is_ever_served_by_path() {
    let dir = scratch("routes");
    let mut s = state(&dir.join("a.toml"));
    let page = handle(&mut s, &req("GET", "/", None));
    assert_eq!(page.status, 200);
    let html = String::from_utf8(page.body).expect("utf8");
    assert!(html.contains("<script src=\"/app.js\"></script>"));
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "no external reference"
    );
    for (path, ty) in [
        ("/app.js", "text/javascript"),
        ("/app.css", "text/css"),
        ("/favicon.svg", "image/svg+xml"),
        ("/api/review", "application/json"),
    ] {
        let r = handle(&mut s, &req("GET", path, None));
        assert_eq!(r.status, 200, "{path}");
        assert!(r.content_type.starts_with(ty), "{path}: {}", r.content_type);
        let text = String::from_utf8_lossy(&r.body);
        assert!(!text.contains("https://"), "{path} references the network");
    }
    for path in [
        "/etc/passwd",
        "/../Cargo.toml",
        "/Cargo.toml",
        "/fixtures/logs/exec-positioning.mcap",
        "/api/review/../../Cargo.toml",
        "/app.js/../../../etc/passwd",
        "//etc/passwd",
        "/%2e%2e/Cargo.toml",
        "/a.toml",
        "/api/file",
    ] {
        let r = handle(&mut s, &req("GET", path, None));
        assert_eq!(r.status, 404, "{path}");
        assert!(
            !String::from_utf8_lossy(&r.body).contains("[workspace]"),
            "{path}"
        );
    }
    assert_eq!(
        handle(&mut s, &req("DELETE", "/api/save", None)).status,
        405
    );
    assert_eq!(handle(&mut s, &req("POST", "/", None)).status, 405);
}

fn listening_address(port: u16) -> Option<String> {
    let table = std::fs::read_to_string("/proc/net/tcp").ok()?;
    let want = format!(":{port:04X}");
    table.lines().skip(1).find_map(|l| {
        let cols: Vec<&str> = l.split_whitespace().collect();
        // local_address, state 0A = LISTEN
        (cols.get(1)?.ends_with(&want) && *cols.get(3)? == "0A").then(|| cols[1].to_owned())
    })
}

#[test]
fn server_listens_on_loopback_only_and_refuses_other_hosts() {
    let dir = scratch("server");
    let server = Server::start(state(&dir.join("a.toml")), 0).expect("start");
    let addr = server.addr();
    assert!(
        addr.ip().is_loopback() && addr.ip().to_string() == "127.0.0.1",
        "{addr}"
    );
    assert_eq!(server.url(), format!("http://127.0.0.1:{}/", addr.port()));
    if let Some(local) = listening_address(addr.port()) {
        assert_eq!(
            local,
            format!("0100007F:{:04X}", addr.port()),
            "kernel's view: 127.0.0.1 only"
        );
    }
    let port = addr.port();
    let get = |host: Option<&str>, path: &str| {
        let host = host.map_or_else(String::new, |h| format!("Host: {h}\r\n"));
        http_raw(
            addr,
            &format!("GET {path} HTTP/1.1\r\n{host}Connection: close\r\n\r\n"),
            b"",
        )
        .expect("request")
    };
    assert_eq!(get(Some(&format!("127.0.0.1:{port}")), "/").status, 200);
    assert_eq!(
        get(Some(&format!("localhost:{port}")), "/api/review").status,
        200
    );
    let ok = get(Some(&format!("127.0.0.1:{port}")), "/?x=../../etc/passwd");
    assert_eq!(ok.status, 200, "query strings are ignored");
    let csp = ok
        .headers
        .iter()
        .find(|(k, _)| k == "content-security-policy")
        .map(|(_, v)| v.clone());
    assert!(
        csp.is_some_and(|v| v.contains("default-src 'none'") && v.contains("connect-src 'self'"))
    );
    for host in [
        Some("evil.example"),
        Some(&format!("evil.example:{port}") as &str),
        Some("127.0.0.1:1"),
        None,
    ] {
        assert_eq!(get(host, "/").status, 421, "Host {host:?}");
    }
    assert_eq!(
        get(Some(&format!("127.0.0.1:{port}")), "/../../Cargo.toml").status,
        404
    );
    assert_eq!(
        get(
            Some(&format!("127.0.0.1:{port}")),
            "/crates/lfd-review/Cargo.toml"
        )
        .status,
        404
    );

    let post = |origin: &str, body: &[u8], len: Option<usize>| {
        let head = format!(
            "POST /api/check HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n{origin}Content-Type: application/json\r\n\
             Content-Length: {}\r\n\r\n",
            len.unwrap_or(body.len())
        );
        http_raw(addr, &head, body).expect("post")
    };
    let body = br#"{"teacher":"t","items":[]}"#;
    assert_eq!(post("", body, None).status, 200);
    assert_eq!(
        post(&format!("Origin: http://127.0.0.1:{port}\r\n"), body, None).status,
        200
    );
    assert_eq!(
        post("Origin: http://evil.example\r\n", body, None).status,
        403,
        "no cross-site writes"
    );
    assert_eq!(post("", b"{", Some(64 * 1024 * 1024)).status, 413);
    assert_eq!(post("", b"{not json", None).status, 400);
    let garbage = http_raw(addr, "\x16\x03\x01 garbage\r\n\r\n", b"").expect("garbage");
    assert!(
        garbage.status == 400 || garbage.status == 505,
        "{}",
        garbage.status
    );
    let h2 = http_raw(addr, "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n", b"").expect("h2");
    assert_eq!(h2.status, 505);
    server.shutdown();
    assert!(std::net::TcpStream::connect(addr).is_err(), "stopped");
}

#[test]
fn review_payload_colours_steps_by_the_bundle_or_says_which_thresholds() {
    let dir = scratch("payload");
    let mut s = state(&dir.join("a.toml"));
    let v = json_of(&handle(&mut s, &req("GET", "/api/review", None)));
    let n = s.review.trace.steps.len();
    assert_eq!(n, 210, "211 rows, one without an action");
    for col in [
        "step_index",
        "t_s",
        "x",
        "y",
        "theta",
        "v",
        "omega",
        "support",
        "class",
        "sub_policy",
    ] {
        assert_eq!(v["steps"][col].as_array().map(Vec::len), Some(n), "{col}");
    }
    assert_eq!(v["support"]["source"], "bundle");
    let black = v["support"]["thresholds"][0]["stats"]["black_below"]
        .as_f64()
        .expect("threshold");
    assert!((black - (0.013744166341310026 + 0.013744166341310026f64.sqrt())).abs() < 1e-12);
    // The fixture's recorded distances (0.02..0.08) are all under it.
    assert!(
        v["steps"]["class"]
            .as_array()
            .expect("classes")
            .iter()
            .all(|c| c == 0)
    );
    let offered: Vec<String> = s
        .review
        .operators
        .offered()
        .into_iter()
        .map(|o| o.name)
        .collect();
    let shown: Vec<String> = v["operator_set"]["operators"]
        .as_array()
        .expect("operators")
        .iter()
        .map(|o| o["name"].as_str().expect("name").to_owned())
        .collect();
    assert_eq!(shown, offered, "exactly the task's list");
    assert_eq!(v["operator_set"]["name"], "positioning-table-5-3");
    // The colour key: the bundle's one sub-policy, then the name the
    // fixture's steps record (an older stand-in runtime's).
    assert_eq!(v["sub_policies"], json!(["main", "left"]));
    assert_eq!(v["policy"]["kind"], "lwr");
    assert_eq!(v["policy"]["source"], "bundle");
    let offered: Vec<&str> = v["feedback"]
        .as_array()
        .expect("feedback")
        .iter()
        .map(|f| f["feedback"].as_str().expect("feedback"))
        .collect();
    assert_eq!(offered, ["operator", "credit"], "no critique for lwr");
    assert_eq!(v["demos"].as_array().map(Vec::len), Some(2));
    assert!(v["goal"].is_array());
    assert_eq!(v["annotation"]["state"], "new");

    let plain = lfd_review::open(&options(&dir.join("a.toml"), false)).expect("no bundle");
    assert_eq!(plain.review.support.source, SupportSource::Recorded);
    assert!(
        plain
            .review
            .support
            .description
            .starts_with("No bundle: thresholds from this execution's own")
    );
}

/// A racetrack run (a synthetic `dwl` execution log with the shipped
/// simplified track in its metadata and range-finder frames): the payload
/// has the track, its borders, inset borders and centreline in the run's
/// odometry frame (here the track's own, the track starting at the origin
/// heading +x), and the sources of the steps; the review's context is the
/// track's. A run without a track has none.
#[test]
fn a_racetrack_run_carries_its_track_and_its_sources() {
    let dir = scratch("track");
    let track = lfd_track::shipped::simplified_racetrack().expect("shipped track");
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
    let log = dir.join("track.mcap");
    lfd_dataset::synthetic::write_synthetic_log(
        &log,
        &lfd_dataset::synthetic::SyntheticSpec {
            duration_s: 9.5,
            episode_s: 4.0,
            execution: true,
            task: lfd_task::RacetrackRanges::NAME.into(),
            ranges: true,
            policy_json: Some(serde_json::to_string(&policy).expect("json")),
            track: Some(track.to_toml("The track this execution drove (test).")),
            ..lfd_dataset::synthetic::SyntheticSpec::default()
        },
    )
    .expect("log");
    let opts = ReviewOptions {
        input: log,
        annotations: Some(dir.join("a.toml")),
        operators: OperatorChoice::TaskDefault,
        ..ReviewOptions::default()
    };
    let mut s = lfd_review::open(&opts).expect("open");
    assert_eq!(s.review.task_name, lfd_task::RacetrackRanges::NAME);
    let view = s.review.track.clone().expect("the run's track");
    assert!(!view.origin_logged);
    assert_eq!(view.odometry_origin, [0.0, 0.0, 0.0]);
    let ctx = &s.review.trace.context;
    assert_eq!(ctx.track.as_deref(), Some(&*view.track));
    assert!(ctx.world_from_odometry.is_some() && ctx.world_from_goal.is_none());

    let v = json_of(&handle(&mut s, &req("GET", "/api/review", None)));
    let t = &v["track"];
    assert_eq!(t["name"], "simplified-racetrack");
    assert_eq!(t["width_m"], 1.5);
    assert_eq!(t["inset_m"], 0.3);
    assert_eq!(t["origin"], "track_start");
    assert_eq!(t["closed"], false);
    // The logged text rounds points to 0.1 mm.
    assert!((t["length_m"].as_f64().expect("length") - track.length_m()).abs() < 1e-3);
    let n = track.centreline_m().len();
    for side in [
        &t["left"],
        &t["right"],
        &t["centreline"],
        &t["inset"]["left"],
        &t["inset"]["right"],
    ] {
        assert_eq!(side.as_array().map(Vec::len), Some(n), "{side}");
    }
    let first = |k: &Value| -> Vec<f64> { serde_json::from_value(k[0].clone()).expect("a point") };
    // The start: left (+y) and right at half the width, the inset ones
    // the robot's radius nearer the centreline.
    assert_eq!(first(&t["left"]), [0.0, 0.75]);
    assert_eq!(first(&t["right"]), [0.0, -0.75]);
    assert!((first(&t["inset"]["left"])[1] - 0.45).abs() < 1e-12);
    assert!((first(&t["inset"]["right"])[1] + 0.45).abs() < 1e-12);
    assert_eq!(first(&t["centreline"]), [0.0, 0.0]);
    // No goal is drawn for a racetrack run; its steps name their sources.
    assert!(v["goal"].is_null());
    assert_eq!(
        v["sub_policies"],
        json!(["demo", "feedback_p", "feedback_c"])
    );
    let sources: Vec<i64> =
        serde_json::from_value(v["steps"]["sub_policy"].clone()).expect("sources");
    assert!(!sources.is_empty() && sources.iter().all(|k| (0..3).contains(k)));
    assert_eq!(v["policy"]["kind"], "dwl");

    // A positioning run has no track.
    let mut plain = state(&dir.join("b.toml"));
    assert!(plain.review.track.is_none());
    let v = json_of(&handle(&mut plain, &req("GET", "/api/review", None)));
    assert!(v["track"].is_null());
}

#[test]
fn a_log_is_converted_in_memory_to_the_same_steps_as_its_dataset() {
    let dir = scratch("log");
    let mut opts = options(&dir.join("a.toml"), true);
    opts.input = repo().join("fixtures/logs/exec-positioning.mcap");
    let before: Vec<_> = temp_dirs();
    let from_log = lfd_review::load(&opts).expect("log");
    let from_dataset = lfd_review::load(&options(&dir.join("a.toml"), true)).expect("dataset");
    assert_eq!(from_log.steps, from_dataset.steps);
    assert_eq!(from_log.log_sha256, from_dataset.log_sha256);
    assert_eq!(temp_dirs(), before, "the temporary conversion is removed");
    let mut bad = opts.clone();
    bad.input = repo().join("Cargo.toml");
    let e = lfd_review::load(&bad).expect_err("not a log");
    assert!(
        e.to_string()
            .contains("neither an MCAP log nor a Parquet steps dataset"),
        "{e}"
    );
}

fn temp_dirs() -> Vec<String> {
    let prefix = format!("lfd-review-{}-", std::process::id());
    let mut v: Vec<String> = std::fs::read_dir(std::env::temp_dir())
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn preview_shows_exactly_what_the_operator_set_computes() {
    let dir = scratch("preview");
    let mut s = state(&dir.join("a.toml"));
    let ix = idx(&s);
    let (a, b) = (20, 60);
    let r = handle(
        &mut s,
        &req(
            "POST",
            "/api/preview",
            Some(
                json!({ "item": item(&ix, a, b, "operator", Some(("turn_tightness", Some("more")))) }),
            ),
        ),
    );
    assert_eq!(r.status, 200);
    let v = json_of(&r);
    let executed: Vec<Vec<f64>> = s.review.trace.steps[a..=b]
        .iter()
        .map(|st| st.a.clone())
        .collect();
    let expected = s
        .review
        .operators
        .correct_actions("turn_tightness", Some("more"), &executed)
        .expect("op");
    let got: Vec<Vec<f64>> = v["points"]
        .as_array()
        .expect("points")
        .iter()
        .map(|p| {
            p["a"]
                .as_array()
                .expect("a")
                .iter()
                .map(|x| x.as_f64().expect("f"))
                .collect()
        })
        .collect();
    assert_eq!(got, expected);
    assert_eq!(v["range"], json!([a, b]));

    // An LWR policy does not read critique scales: no preview of one.
    let crit = handle(
        &mut s,
        &req(
            "POST",
            "/api/preview",
            Some(json!({ "item": item(&ix, 5, 9, "critique", None) })),
        ),
    );
    assert_eq!(crit.status, 422);
    let e = json_of(&crit)["error"].as_str().expect("error").to_owned();
    assert!(
        e.contains("critique") && e.contains("`lwr`") && e.contains("`bc`"),
        "{e}"
    );

    let reset = json_of(&handle(
        &mut s,
        &req(
            "POST",
            "/api/preview",
            Some(json!({ "item": item(&ix, 100, 120, "operator", Some(("reset_goal", None))) })),
        ),
    ));
    assert_eq!(reset["points"].as_array().map(Vec::len), Some(21));
    assert_eq!(
        reset["points"][0]["a"], reset["executed"][0]["a"],
        "reset_goal keeps the actions"
    );

    let bad = handle(
        &mut s,
        &req(
            "POST",
            "/api/preview",
            Some(json!({ "item": item(&ix, 1, 2, "operator", Some(("turn_tightness", None))) })),
        ),
    );
    assert_eq!(bad.status, 422);
    assert!(
        json_of(&bad)["error"]
            .as_str()
            .expect("e")
            .contains("turn_tightness")
    );
}

#[test]
fn check_names_the_item_and_the_reason() {
    let dir = scratch("check");
    let mut s = state(&dir.join("a.toml"));
    let ix = idx(&s);
    let check = |s: &mut ReviewState, items: Vec<Value>| {
        let r = handle(
            s,
            &req(
                "POST",
                "/api/check",
                Some(json!({ "teacher": "t", "items": items })),
            ),
        );
        (r.status, json_of(&r))
    };
    let ok = vec![
        item(&ix, 0, 10, "credit", None),
        item(&ix, 20, 30, "operator", Some(("no_turning", None))),
    ];
    let (st, v) = check(&mut s, ok);
    assert_eq!(st, 200, "{v}");
    assert_eq!(v["summary"]["points"], 22);
    let (st, v) = check(
        &mut s,
        vec![item(&ix, 0, 10, "operator", Some(("fly", None)))],
    );
    assert_eq!(st, 422);
    let e = v["error"].as_str().expect("error");
    let fly = format!("item 1 (fly, steps {}-{}): ", ix[0], ix[10]);
    assert!(e.starts_with(&fly) && e.contains("fly"), "{e}");
    let (st, v) = check(
        &mut s,
        vec![
            item(&ix, 0, 10, "credit", None),
            item(&ix, 5, 30, "operator", Some(("no_turning", None))),
        ],
    );
    assert_eq!(st, 422);
    let e = v["error"].as_str().expect("error");
    let second = format!("item 2 (no_turning, steps {}-{}): ", ix[5], ix[30]);
    let first = format!("item 1 (credit, steps {}-{})", ix[0], ix[10]);
    assert!(
        e.starts_with(&second) && e.contains(&first) && e.contains("cannot be both credited"),
        "{e}"
    );
    assert_cites_no_internal_line(e);
    let (st, v) = check(
        &mut s,
        vec![json!({ "steps": [0, 100000], "feedback": "credit" })],
    );
    assert_eq!(st, 422);
    assert!(v["error"].as_str().expect("e").contains("outside"), "{v}");
    let (st, _) = check(
        &mut s,
        vec![json!({ "steps": [0, 1], "feedback": "praise" })],
    );
    assert_eq!(st, 422);
    let r = handle(
        &mut s,
        &req(
            "POST",
            "/api/check",
            Some(json!({ "teacher": "  ", "items": [] })),
        ),
    );
    assert_eq!(r.status, 422, "a blank teacher is refused");
}

/// An error of `/api/check` speaks of items, never of lines of the
/// in-memory TOML the teacher never sees.
fn assert_cites_no_internal_line(e: &str) {
    assert!(
        !e.contains("line") && !e.contains("annotation:"),
        "cites the internal TOML: {e}"
    );
}

#[test]
fn check_errors_cite_the_item_never_a_line_of_the_internal_toml() {
    let dir = scratch("check-cite");
    let mut s = state(&dir.join("a.toml"));
    let ix = idx(&s);
    let mut check = |items: Vec<Value>| {
        let r = handle(
            &mut s,
            &req(
                "POST",
                "/api/check",
                Some(json!({ "teacher": "t", "items": items })),
            ),
        );
        assert_eq!(r.status, 422, "{}", String::from_utf8_lossy(&r.body));
        json_of(&r)["error"].as_str().expect("error").to_owned()
    };
    // Two identical items: the later one names the earlier by number.
    let credit = item(&ix, 40, 80, "credit", None);
    let e = check(vec![
        item(&ix, 0, 5, "operator", Some(("reset_goal", None))),
        credit.clone(),
        credit,
    ]);
    let cited = format!("item 2 (credit, steps {}-{})", ix[40], ix[80]);
    assert!(
        e.starts_with(&format!("item 3 (credit, steps {}-{}): ", ix[40], ix[80]))
            && e.contains(&cited),
        "{e}"
    );
    assert_cites_no_internal_line(&e);
    // An error the parser of the canonical form finds (an empty operator
    // name) is about the item too.
    let e = check(vec![
        item(&ix, 0, 5, "credit", None),
        json!({ "steps": [ix[10], ix[20]], "feedback": "operator", "operator": "" }),
    ]);
    assert!(
        e.starts_with(&format!("item 2 (operator, steps {}-{}): ", ix[10], ix[20])),
        "{e}"
    );
    assert_cites_no_internal_line(&e);
    // A time segment outside the execution: the item by its times.
    let e = check(vec![
        json!({ "time_s": [1.5, 2.25], "feedback": "credit" }),
        json!({ "time_s": [9000.0, 9001.0], "feedback": "credit" }),
    ]);
    assert!(e.starts_with("item 2 (credit, 9000-9001 s): "), "{e}");
    assert!(e.contains("outside"), "{e}");
    assert_cites_no_internal_line(&e);
    // A whole-annotation error names no item and no line.
    let r = handle(
        &mut s,
        &req(
            "POST",
            "/api/check",
            Some(json!({ "teacher": "  ", "items": [item(&ix, 0, 5, "credit", None)] })),
        ),
    );
    let e = json_of(&r)["error"].as_str().expect("error").to_owned();
    assert_eq!(r.status, 422, "{e}");
    assert!(!e.starts_with("item "), "{e}");
    assert_cites_no_internal_line(&e);
}

#[test]
fn each_save_as_takes_the_next_free_number_of_the_opened_file() {
    let dir = scratch("save-as");
    let file = dir.join("ann.toml");
    let mut s = state(&file);
    let ix = idx(&s);
    let (st, v) = save(&mut s, vec![item(&ix, 0, 3, "credit", None)], false);
    assert_eq!(st, 200, "{v}");
    let mut written = Vec::new();
    for n in 1..=3 {
        let shown = json_of(&handle(&mut s, &req("GET", "/api/review", None)));
        let expected = dir.join(format!("ann.{n}.toml"));
        assert_eq!(
            shown["annotation"]["save_as_path"],
            expected.display().to_string(),
            "the page names the next save-as file"
        );
        let items = vec![item(&ix, 0, 3 + n, "credit", None)];
        let (st, v) = save(&mut s, items, true);
        assert_eq!(st, 200, "{v}");
        assert_eq!(v["path"], expected.display().to_string(), "save as #{n}");
        written.push((
            expected.clone(),
            std::fs::read_to_string(&expected).expect("written"),
        ));
    }
    assert!(!dir.join("ann.1.1.toml").exists());
    // A name taken by a dangling link is skipped, and the link is kept.
    #[cfg(unix)]
    {
        let link = dir.join("ann.4.toml");
        std::os::unix::fs::symlink(dir.join("nowhere"), &link).expect("symlink");
        let (st, v) = save(&mut s, vec![item(&ix, 0, 9, "credit", None)], true);
        assert_eq!(st, 200, "{v}");
        assert_eq!(v["path"], dir.join("ann.5.toml").display().to_string());
        assert!(link.symlink_metadata().is_ok() && !dir.join("nowhere").exists());
    }
    for (path, text) in written {
        assert_eq!(
            std::fs::read_to_string(&path).expect("kept"),
            text,
            "{} was never overwritten",
            path.display()
        );
    }
}

fn save(s: &mut ReviewState, items: Vec<Value>, save_as: bool) -> (u16, Value) {
    let r = handle(
        s,
        &req(
            "POST",
            "/api/save",
            Some(json!({ "teacher": "api-test", "items": items, "save_as": save_as })),
        ),
    );
    (r.status, json_of(&r))
}

#[cfg(unix)]
fn inode(p: &Path) -> u64 {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(p).expect("meta").ino()
}

#[test]
fn saves_are_validated_atomic_and_never_clobber_a_changed_file() {
    let dir = scratch("save");
    let file = dir.join("sub/a.toml");
    let mut s = state(&file);
    let ix = idx(&s);
    let first = vec![item(&ix, 0, 10, "credit", None)];
    let (st, v) = save(&mut s, first, false);
    assert_eq!(st, 200, "{v}");
    let text = std::fs::read_to_string(&file).expect("written, directory created");
    let parsed = AnnotationFile::parse("a", &text).expect("valid");
    assert_eq!(parsed.annotation().to_toml(), text, "canonical form");
    assert_eq!(parsed.annotation().task.as_deref(), Some("positioning"));
    assert_eq!(
        parsed.annotation().operator_set.as_deref(),
        Some("positioning-table-5-3")
    );

    // A second save replaces the file by rename: a new inode, no temp left.
    #[cfg(unix)]
    let before = inode(&file);
    let (st, _) = save(
        &mut s,
        vec![
            item(&ix, 0, 10, "credit", None),
            item(&ix, 40, 50, "credit", None),
        ],
        false,
    );
    assert_eq!(st, 200);
    #[cfg(unix)]
    assert_ne!(
        inode(&file),
        before,
        "replaced by rename, not rewritten in place"
    );
    let names: Vec<String> = std::fs::read_dir(file.parent().expect("dir"))
        .expect("dir")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["a.toml".to_owned()], "no temporary file left");

    // An invalid annotation is not written.
    let kept = std::fs::read_to_string(&file).expect("file");
    let (st, v) = save(
        &mut s,
        vec![
            item(&ix, 0, 10, "credit", None),
            item(&ix, 5, 6, "credit", None),
        ],
        false,
    );
    assert_eq!(st, 422, "{v}");
    assert_eq!(std::fs::read_to_string(&file).expect("file"), kept);

    // Changed on disk since it was opened: refused, the change is kept.
    let edited = format!("{kept}# edited by hand\n");
    std::fs::write(&file, &edited).expect("edit");
    let (st, v) = save(&mut s, vec![item(&ix, 0, 3, "credit", None)], false);
    assert_eq!((st, v["kind"].as_str()), (409, Some("conflict")), "{v}");
    assert_eq!(std::fs::read_to_string(&file).expect("file"), edited);

    // A new file that appears before the first save is not replaced either.
    let other = dir.join("b.toml");
    let mut s2 = state(&other);
    std::fs::write(&other, "someone else's\n").expect("write");
    let (st, v) = save(&mut s2, vec![item(&ix, 0, 3, "credit", None)], false);
    assert_eq!((st, v["kind"].as_str()), (409, Some("conflict")), "{v}");
    assert_eq!(
        std::fs::read_to_string(&other).expect("file"),
        "someone else's\n"
    );

    // A write that cannot happen leaves nothing behind.
    let blocked = dir.join("plain-file");
    std::fs::write(&blocked, "x").expect("write");
    let e = lfd_review::write_atomically(&blocked.join("a.toml"), b"x", true)
        .expect_err("parent is a file");
    assert!(e.to_string().contains("plain-file"), "{e}");
}

#[test]
fn malformed_and_foreign_files_open_with_a_message_and_are_not_overwritten() {
    let dir = scratch("refused");
    let file = dir.join("bad.toml");
    let garbage = "version = 1\nteacher = \"t\"\n[[item]\nsteps = [1, 2]\n";
    std::fs::write(&file, garbage).expect("write");
    let mut s = state(&file);
    let ix = idx(&s);
    assert_eq!(s.doc.state, FileState::Refused);
    let msg = s.doc.message.clone().expect("message");
    assert!(msg.contains("bad.toml:3"), "names file and line: {msg}");
    assert!(msg.contains("will not be overwritten"), "{msg}");
    let v = json_of(&handle(&mut s, &req("GET", "/api/review", None)));
    assert_eq!(v["annotation"]["state"], "refused");
    assert_eq!(
        v["annotation"]["text"], garbage,
        "the page shows the file as found"
    );
    let (st, v) = save(&mut s, vec![item(&ix, 0, 3, "credit", None)], false);
    assert_eq!((st, v["kind"].as_str()), (409, Some("refused")), "{v}");
    assert_eq!(std::fs::read_to_string(&file).expect("file"), garbage);
    let (st, v) = save(&mut s, vec![item(&ix, 0, 3, "credit", None)], true);
    assert_eq!(st, 200, "{v}");
    assert_eq!(v["path"], dir.join("bad.1.toml").display().to_string());
    assert_eq!(std::fs::read_to_string(&file).expect("file"), garbage);

    // Foreign: a valid annotation of another log.
    let foreign = dir.join("foreign.toml");
    let text = format!(
        "version = 1\nteacher = \"t\"\n[execution]\nlog_sha256 = \"{}\"\nepisode = 0\n[[item]]\nsteps = [1, 2]\ncredit = true\n",
        "ab".repeat(32)
    );
    std::fs::write(&foreign, &text).expect("write");
    let mut f = state(&foreign);
    assert_eq!(f.doc.state, FileState::Refused);
    assert!(
        f.doc
            .message
            .as_deref()
            .is_some_and(|m| m.contains("is about log abababababab episode 0"))
    );
    assert_eq!(
        save(&mut f, vec![item(&ix, 0, 3, "credit", None)], false).0,
        409
    );
    assert_eq!(std::fs::read_to_string(&foreign).expect("file"), text);

    // With force, an explicit save replaces it.
    let mut forced = lfd_review::open(&ReviewOptions {
        force: true,
        ..options(&foreign, true)
    })
    .expect("open");
    assert_eq!(
        save(&mut forced, vec![item(&ix, 0, 3, "credit", None)], false).0,
        200
    );
    assert!(AnnotationFile::parse("f", &std::fs::read_to_string(&foreign).expect("file")).is_ok());
}

/// Opens the annotation file `path` for a review of the fixture on another
/// thread, failing the test instead of hanging when it does not return
/// within 10 s.
fn open_within_10_s(path: &Path) -> Result<AnnotationDoc, String> {
    let mut opts = options(path, false);
    opts.annotations = None;
    let review = lfd_review::load(&opts).expect("load");
    let path = path.to_path_buf();
    let (tx, rx) = std::sync::mpsc::channel();
    let shown = path.display().to_string();
    std::thread::spawn(move || {
        let _ = tx.send(AnnotationDoc::open(&path, &review, false).map_err(|e| e.to_string()));
    });
    rx.recv_timeout(std::time::Duration::from_secs(10))
        .unwrap_or_else(|_| panic!("opening {shown} hangs"))
}

#[test]
fn an_annotation_path_that_is_not_a_regular_file_is_refused_not_read() {
    for device in ["/dev/zero", "/dev/null"] {
        if Path::new(device).exists() {
            let e = open_within_10_s(Path::new(device)).expect_err(device);
            assert!(
                e.contains(device) && e.contains("not a regular file"),
                "{e}"
            );
        }
    }
    let dir = scratch("fifo");
    let fifo = dir.join("a.toml");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success());
    if made {
        let e = open_within_10_s(&fifo).expect_err("a FIFO with no writer");
        assert!(e.contains("a.toml") && e.contains("FIFO"), "{e}");
    }
    let e = open_within_10_s(&dir).expect_err("a directory");
    assert!(e.contains("directory"), "{e}");
}

#[test]
fn a_loaded_file_that_does_not_apply_opens_with_its_items_and_the_reason() {
    let dir = scratch("problem");
    let file = dir.join("p.toml");
    let s = state(&file);
    let text = format!(
        "version = 1\nteacher = \"kim\"\n[execution]\nlog_sha256 = \"{}\"\nepisode = 0\n\n[[item]]\nsteps = [5, 9]\noperator = \"fly\"\n",
        s.review.log_sha256
    );
    std::fs::write(&file, &text).expect("write");
    let mut s = state(&file);
    assert_eq!(s.doc.state, FileState::Loaded);
    assert_eq!(s.doc.teacher.as_deref(), Some("kim"));
    assert_eq!(s.doc.items.len(), 1);
    let m = s.doc.message.clone().expect("message");
    assert!(m.contains("p.toml:9") && m.contains("fly"), "{m}");
    let v = json_of(&handle(&mut s, &req("GET", "/api/review", None)));
    assert_eq!(v["annotation"]["items"][0]["operator"], "fly");
    assert_eq!(
        v["annotation"]["items"][0]["range"],
        json!([4, 8]),
        "positions of steps 5..=9"
    );
    assert_eq!(v["annotation"]["teacher"], "kim");
}

#[test]
fn the_api_works_over_tcp_end_to_end() {
    let dir = scratch("tcp");
    let file = dir.join("t.toml");
    let s = state(&file);
    let ix = idx(&s);
    let it = item(
        &ix,
        30,
        60,
        "operator",
        Some(("smooth_rotational_speed", Some("dec"))),
    );
    let server = Server::start(s, 0).expect("start");
    let r = http(
        server.addr(),
        "POST",
        "/api/save",
        Some(&json!({ "teacher": "tcp", "items": [it] })),
    )
    .expect("save");
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let parsed =
        AnnotationFile::parse("t", &std::fs::read_to_string(&file).expect("file")).expect("valid");
    assert_eq!(parsed.annotation().teacher, "tcp");
    let r = http(server.addr(), "GET", "/api/review", None).expect("review");
    let v: Value = serde_json::from_slice(&r.body).expect("json");
    assert_eq!(v["annotation"]["state"], "loaded");
    assert_eq!(v["annotation"]["path"], file.display().to_string());
}
