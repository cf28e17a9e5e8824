//! Frame time of the review page in headless Chromium, on synthetic
//! executions of 1,000 and 20,000 points (`lfd_review::synthetic`).
//!
//! For each size, in one browser session: a baseline (the page open and
//! idle, nothing redrawn: the requestAnimationFrame cadence itself), then
//! playback at 4x for 3 s, then a drag-selection along the path (60 pointer
//! moves, 25 ms apart). The page's own recorder (`lfdReview.perfStart/Stop`)
//! gives the interval between animation frames and the time spent drawing
//! each redrawn frame (map and timeline). Prints a table and writes
//! `target/review-artifacts/frame-times.json` plus a screenshot per size.
//!
//! Run: `cargo bench -p lfd-review --bench frame_time` (needs Debian's
//! chromium and chromium-driver; skipped, saying so, without them).

#[path = "../tests/browser/webdriver.rs"]
mod webdriver;

use std::path::{Path, PathBuf};
use std::time::Duration;

use lfd_review::{ReviewOptions, Server};
use serde_json::{Value, json};
use webdriver::{Browser, browser_available};

fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target"))
}

fn measure(b: &Browser, what: &str, act: &dyn Fn()) -> Value {
    b.js("window.lfdReview.perfStart();", json!([]));
    act();
    let v = b.js("return window.lfdReview.perfStop();", json!([]));
    json!({ "phase": what, "stats": v })
}

fn row(size: usize, m: &Value) -> String {
    let f = |k: &str, q: &str| {
        m["stats"][k][q]
            .as_f64()
            .map_or_else(|| "-".to_owned(), |v| format!("{v:.2}"))
    };
    let n = |k: &str| m["stats"][k]["n"].as_u64().unwrap_or(0);
    format!(
        "| {size:>6} | {:<9} | {:>6} | {:>7} | {:>7} | {:>7} | {:>6} | {:>7} | {:>7} | {:>7} |",
        m["phase"].as_str().unwrap_or("?"),
        n("interval_ms"),
        f("interval_ms", "p50"),
        f("interval_ms", "p95"),
        f("interval_ms", "max"),
        n("draw_ms"),
        f("draw_ms", "p50"),
        f("draw_ms", "p95"),
        f("draw_ms", "max"),
    )
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    if !browser_available("frame_time bench") {
        return;
    }
    let art = target_dir().join("review-artifacts");
    let work = target_dir().join("tmp/review-frame-time");
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).expect("work dir");
    let b = Browser::start(1400, 900);
    let mut all = Vec::new();
    let mut lines = vec![
        "|  steps | phase     | frames | int p50 | int p95 | int max | draws | draw p50 | draw p95 | draw max |".to_owned(),
        "|-------:|-----------|-------:|--------:|--------:|--------:|------:|---------:|---------:|---------:|".to_owned(),
    ];
    for size in [1_000usize, 20_000] {
        let data = work.join(format!("synthetic-{size}.parquet"));
        lfd_review::synthetic::write_execution(&data, size).expect("synthetic execution");
        let opts = ReviewOptions {
            input: data,
            annotations: Some(work.join(format!("synthetic-{size}.toml"))),
            ..ReviewOptions::default()
        };
        let server = Server::start(lfd_review::open(&opts).expect("open"), 0).expect("server");
        b.goto(&server.url());
        b.wait_for("window.lfdReview && window.lfdReview.ready", "the page");
        std::thread::sleep(Duration::from_millis(500));
        let idle = measure(&b, "idle", &|| std::thread::sleep(Duration::from_secs(2)));
        b.click("#speed");
        b.click("#speed option[value='4']");
        b.js("document.activeElement.blur();", json!([]));
        // Play from 60 %: each frame then redraws the played 60 % and more.
        b.js(
            "const s = document.getElementById('scrub'); s.value = String(Math.floor(arguments[0] * 0.6)); \
             s.dispatchEvent(new Event('input'));",
            json!([size]),
        );
        let play = measure(&b, "playback", &|| {
            b.click("#play");
            std::thread::sleep(Duration::from_secs(3));
            b.click("#play");
        });
        let (i0, i1) = (size / 5, size * 3 / 5);
        let pts: Vec<(f64, f64)> = (0..=60)
            .map(|k| {
                let i = i0 + (i1 - i0) * k / 60;
                let v = b.js(
                    "return window.lfdReview.pointToClient(arguments[0]);",
                    json!([i]),
                );
                (
                    v["x"].as_f64().unwrap_or(0.0),
                    v["y"].as_f64().unwrap_or(0.0),
                )
            })
            .collect();
        let drag = measure(&b, "drag", &|| b.drag(&pts, 25));
        // Panning: a drag that starts away from the path moves the view, so
        // every move re-renders the whole static layer (path, ticks, dots).
        let start = b.js(
            "const r = document.getElementById('map').getBoundingClientRect(); \
             for (let fy = 0.15; fy < 0.95; fy += 0.1) for (let fx = 0.1; fx < 0.95; fx += 0.1) { \
               const x = r.left + fx * r.width, y = r.top + fy * r.height; \
               if (window.lfdReview.pickDistance(x, y) > 40) return [x, y]; } return null;",
            json!([]),
        );
        let pan = start.as_array().map(|xy| {
            let (x, y) = (xy[0].as_f64().unwrap_or(0.0), xy[1].as_f64().unwrap_or(0.0));
            let pts: Vec<(f64, f64)> = (0..=60)
                .map(|k| (x + 2.0 * f64::from(k % 30) - 30.0, y + f64::from(k % 20)))
                .collect();
            measure(&b, "pan", &|| b.drag(&pts, 25))
        });
        // Zooming: wheel events over the map (the cached layers are scaled
        // during the gesture and redrawn 150 ms after it).
        let zoom = measure(&b, "zoom", &|| {
            for k in 0..40 {
                b.js(
                    "const c = document.getElementById('map'), r = c.getBoundingClientRect(); \
                     c.dispatchEvent(new WheelEvent('wheel', { deltaY: arguments[0], clientX: r.left + r.width / 2, \
                     clientY: r.top + r.height / 2, bubbles: true, cancelable: true }));",
                    json!([if k < 20 { -60 } else { 60 }]),
                );
                std::thread::sleep(Duration::from_millis(20));
            }
            std::thread::sleep(Duration::from_millis(300));
        });
        b.screenshot(&art.join(format!("frame-time-{size}.png")));
        for m in [Some(idle), Some(play), Some(drag), pan, Some(zoom)]
            .into_iter()
            .flatten()
        {
            lines.push(row(size, &m));
            all.push(json!({ "steps": size, "measurement": m }));
        }
        drop(server);
    }
    let ua = b.js("return navigator.userAgent;", json!([]));
    let report = json!({
        "what": "review page frame time in headless Chromium (software rendering, --disable-gpu); interval = between requestAnimationFrame callbacks, draw = map + timeline redraw per frame; ms",
        "user_agent": ua,
        "results": all,
    });
    std::fs::create_dir_all(&art).expect("artefacts");
    std::fs::write(
        art.join("frame-times.json"),
        serde_json::to_string_pretty(&report).unwrap_or_default(),
    )
    .expect("write report");
    println!("{}", lines.join("\n"));
    println!("(written {})", art.join("frame-times.json").display());
}
