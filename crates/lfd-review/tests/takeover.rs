//! The review page shows a teacher's takeovers: an execution whose steps
//! `first..=last` were driven by a teacher (`action_source` = `teleop`, as
//! `lfd convert` writes a takeover) gets one takeover span in
//! `/api/review`, per-step flags, and the page draws them (timeline band,
//! path band and a `T` marker) from that span.

use std::path::{Path, PathBuf};

use lfd_review::{OperatorChoice, Request, ReviewOptions, handle};
use serde_json::Value;

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("review-takeover-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn review(dir: &Path, takeover: Option<(usize, usize)>) -> Value {
    let input = dir.join("exec.parquet");
    lfd_review::synthetic::write_execution_with(&input, 200, None, takeover).expect("dataset");
    let mut state = lfd_review::open(&ReviewOptions {
        input,
        annotations: Some(dir.join("a.toml")),
        operators: OperatorChoice::TaskDefault,
        teacher: Some("takeover-test".into()),
        ..ReviewOptions::default()
    })
    .expect("open review");
    let r = handle(
        &mut state,
        &Request {
            method: "GET".into(),
            path: "/api/review".into(),
            body: Vec::new(),
        },
    );
    assert_eq!(r.status, 200);
    serde_json::from_slice(&r.body).expect("JSON")
}

#[test]
fn takeovers_are_in_the_review_and_drawn_by_the_page() {
    let dir = scratch("api");
    let v = review(&dir, Some((60, 119)));
    let spans = v["takeovers"].as_array().expect("takeovers");
    assert_eq!(spans.len(), 1, "{spans:?}");
    assert_eq!(
        (spans[0]["first"].as_u64(), spans[0]["last"].as_u64()),
        (Some(60), Some(119))
    );
    let t0 = spans[0]["t_start_s"].as_f64().expect("t");
    let t1 = spans[0]["t_end_s"].as_f64().expect("t");
    assert!(
        (t0 - 2.0).abs() < 1e-6 && (t1 - 119.0 / 30.0).abs() < 1e-6,
        "{t0} {t1}"
    );
    let flags: Vec<u64> = v["steps"]["takeover"]
        .as_array()
        .expect("flags")
        .iter()
        .map(|f| f.as_u64().expect("0 or 1"))
        .collect();
    assert_eq!(flags.len(), 200);
    assert_eq!(flags.iter().sum::<u64>(), 60);
    assert!(flags[60..120].iter().all(|f| *f == 1));
    // The takeover steps have no prediction: no support, no sub-policy.
    assert!(v["steps"]["support"][80].is_null());
    assert_eq!(v["steps"]["sub_policy"][80], -1);

    // Without a takeover: no span, no flag.
    let plain = review(&scratch("plain"), None);
    assert_eq!(plain["takeovers"].as_array().map(Vec::len), Some(0));

    // The page draws what the API gives: the span on the map and the
    // timeline, and the key.
    let js = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/app.js"))
        .expect("app.js");
    for drawn in [
        "for (const tk of d.takeovers) strokeRange(",
        "for (const tk of d.takeovers) marker(",
        "ctx.fillText('takeover'",
        "$('takeover-key').hidden = !d.takeovers.length",
    ] {
        assert!(js.contains(drawn), "app.js lacks {drawn}");
    }
    let html =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/index.html"))
            .expect("index.html");
    assert!(html.contains("id=\"takeover-key\""));
}
