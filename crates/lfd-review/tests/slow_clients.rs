//! The review server under slow and idle clients (loopback only, bounded in
//! count and time): the page keeps answering while idle and trickling
//! connections hold every slot, a trickled request is cut off at its
//! deadline, and the oldest idle connection makes room for a new one.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use lfd_review::{OperatorChoice, ReviewOptions, ReviewState, Server, ServerLimits};

/// Generous liveness bound for one request of the page.
const ANSWER_WITHIN: Duration = Duration::from_secs(5);

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn state(name: &str) -> ReviewState {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("review-slow-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    let r = repo();
    lfd_review::open(&ReviewOptions {
        input: r.join("fixtures/datasets/exec-positioning.parquet"),
        annotations: Some(d.join("a.toml")),
        operators: OperatorChoice::TaskDefault,
        teacher: Some("slow-test".into()),
        ..ReviewOptions::default()
    })
    .expect("open review")
}

fn connect(addr: SocketAddr) -> TcpStream {
    TcpStream::connect_timeout(&addr, Duration::from_secs(5)).expect("connect")
}

/// The status of a response read from `s` (whole response, until close).
fn status_of(s: &mut TcpStream) -> std::io::Result<u16> {
    let mut buf = Vec::new();
    s.read_to_end(&mut buf)?;
    let text = String::from_utf8_lossy(&buf);
    text.split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| std::io::Error::other(format!("no status line in {text:?}")))
}

/// One GET of the page, with every wait bounded by [`ANSWER_WITHIN`].
fn get(addr: SocketAddr, path: &str) -> std::io::Result<(u16, Duration)> {
    let t0 = Instant::now();
    let mut s = TcpStream::connect_timeout(&addr, ANSWER_WITHIN)?;
    s.set_read_timeout(Some(ANSWER_WITHIN))?;
    s.set_write_timeout(Some(ANSWER_WITHIN))?;
    s.write_all(
        format!(
            "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nConnection: close\r\n\r\n",
            addr.port()
        )
        .as_bytes(),
    )?;
    let status = status_of(&mut s)?;
    Ok((status, t0.elapsed()))
}

/// 32 clients that each send one byte of a request head every 500 ms, and
/// open a new connection when theirs is closed, until `stop` or 20 s (or
/// 2000 connections in all).
fn trickle(addr: SocketAddr, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<usize> {
    std::thread::spawn(move || {
        let head = format!(
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nX-Slow: ",
            addr.port()
        );
        let open = |n: &mut usize| {
            *n += 1;
            let s = TcpStream::connect_timeout(&addr, Duration::from_secs(1)).ok()?;
            s.set_write_timeout(Some(Duration::from_millis(200))).ok()?;
            Some(s)
        };
        let mut connects = 0usize;
        let mut clients: Vec<Option<TcpStream>> = (0..32).map(|_| open(&mut connects)).collect();
        let t0 = Instant::now();
        let mut byte = 0usize;
        while !stop.load(Ordering::SeqCst) && t0.elapsed() < Duration::from_secs(20) {
            for c in &mut clients {
                let b = head.as_bytes().get(byte).copied().unwrap_or(b'a');
                let alive = c.as_mut().is_some_and(|s| s.write_all(&[b]).is_ok());
                if !alive && connects < 2000 {
                    *c = open(&mut connects);
                }
            }
            byte += 1;
            std::thread::sleep(Duration::from_millis(500));
        }
        connects
    })
}

#[test]
fn the_page_answers_while_idle_and_slow_clients_hold_every_connection() {
    let server = Server::start(state("starve"), 0).expect("start");
    let addr = server.addr();
    // 40 clients that connect and send nothing.
    let idle: Vec<TcpStream> = (0..40).map(|_| connect(addr)).collect();
    // 32 that trickle a request head, and come back when cut off.
    let stop = Arc::new(AtomicBool::new(false));
    let slow = trickle(addr, stop.clone());
    std::thread::sleep(Duration::from_millis(1500));
    let mut answers = Vec::new();
    for round in 0..6 {
        for path in ["/", "/app.js", "/api/review"] {
            let got = get(addr, path);
            assert!(
                matches!(got, Ok((200, t)) if t < ANSWER_WITHIN),
                "round {round}, GET {path} with 40 idle and 32 slow clients connected: {got:?}"
            );
            answers.push(got.map(|(_, t)| t).unwrap_or_default());
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    stop.store(true, Ordering::SeqCst);
    let connects = slow.join().expect("slow clients");
    drop(idle);
    let slowest = answers.iter().max().copied().unwrap_or_default();
    eprintln!(
        "{} answers, slowest {slowest:?}; the slow clients connected {connects} times",
        answers.len()
    );
    server.shutdown();
}

#[test]
fn a_request_trickled_byte_by_byte_is_cut_off_at_its_deadline() {
    let limits = ServerLimits {
        request_deadline: Duration::from_secs(1),
        ..ServerLimits::default()
    };
    let server = Server::start_with_limits(state("deadline"), 0, limits).expect("start");
    let addr = server.addr();
    let mut s = connect(addr);
    s.set_read_timeout(Some(ANSWER_WITHIN)).expect("timeout");
    let mut writer = s.try_clone().expect("clone");
    // A byte every 100 ms: each read is quick, the request never ends.
    let trickler = std::thread::spawn(move || {
        let head = format!("GET / HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nX: ", addr.port());
        let t0 = Instant::now();
        let mut sent = 0usize;
        for b in head.bytes().chain(std::iter::repeat(b'a')) {
            if t0.elapsed() > ANSWER_WITHIN || writer.write_all(&[b]).is_err() {
                break;
            }
            sent += 1;
            std::thread::sleep(Duration::from_millis(100));
        }
        sent
    });
    let t0 = Instant::now();
    let status = status_of(&mut s);
    let waited = t0.elapsed();
    let sent = trickler.join().expect("trickler");
    assert!(
        matches!(status, Ok(408)),
        "a request still arriving after its 1 s deadline is answered 408 and closed: \
         {status:?} after {waited:?} ({sent} bytes sent)"
    );

    // An idle connection is answered the same way, not held.
    let mut idle = connect(addr);
    idle.set_read_timeout(Some(ANSWER_WITHIN)).expect("timeout");
    assert!(matches!(status_of(&mut idle), Ok(408)));
    server.shutdown();
}

#[test]
fn at_the_connection_limit_the_oldest_idle_connection_makes_room() {
    let limits = ServerLimits {
        max_connections: 2,
        ..ServerLimits::default()
    };
    let server = Server::start_with_limits(state("evict"), 0, limits).expect("start");
    let addr = server.addr();
    let mut oldest = connect(addr);
    std::thread::sleep(Duration::from_millis(100));
    let mut younger = connect(addr);
    std::thread::sleep(Duration::from_millis(100));
    let got = get(addr, "/");
    assert!(
        matches!(got, Ok((200, _))),
        "both slots held by idle clients: {got:?}"
    );
    // The oldest was closed to make room (end of stream, no response)...
    oldest
        .set_read_timeout(Some(ANSWER_WITHIN))
        .expect("timeout");
    let mut buf = [0u8; 64];
    assert!(
        matches!(oldest.read(&mut buf), Ok(0) | Err(_)),
        "the oldest idle connection is closed"
    );
    // ...and the younger one is still open (its read waits).
    younger
        .set_read_timeout(Some(Duration::from_millis(300)))
        .expect("timeout");
    let e = younger
        .read(&mut buf)
        .expect_err("still open, nothing sent");
    assert!(
        matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ),
        "{e}"
    );
    // It can still send its request and be answered.
    younger
        .write_all(
            format!(
                "GET /app.css HTTP/1.1\r\nHost: 127.0.0.1:{}\r\n\r\n",
                addr.port()
            )
            .as_bytes(),
        )
        .expect("send");
    younger
        .set_read_timeout(Some(ANSWER_WITHIN))
        .expect("timeout");
    assert_eq!(status_of(&mut younger).expect("answered"), 200);
    server.shutdown();
}
