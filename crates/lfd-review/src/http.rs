//! A small HTTP/1.1 server on `std::net`, for one local user.
//!
//! Why hand-written: the page needs four GET routes and three POST routes
//! on loopback, one request per connection. A framework (hyper, axum,
//! tiny_http) would bring an async runtime or a thread pool, TLS options and
//! a routing layer we would have to constrain back down; this file is the
//! whole attack surface, and it is small enough to read.
//!
//! Rules: it listens on 127.0.0.1 only; it answers only requests whose
//! `Host` is `127.0.0.1:PORT` or `localhost:PORT` (a page on another site
//! that resolves its name to 127.0.0.1, DNS rebinding, gets 421), and POSTs
//! only from no `Origin` or our own (no cross-site writes); request heads
//! are at most 16 KiB and bodies at most [`crate::api::MAX_BODY_BYTES`];
//! one request per connection (`Connection: close`); every response says
//! `Cache-Control: no-store` and a Content-Security-Policy that lets the
//! page load nothing but this server's own assets. Headers that could be
//! read two ways are refused: a second `Host` or `Origin`, a
//! `Content-Length` that is not plain digits, a header name with spaces, a
//! folded header line.
//!
//! Slow and idle clients cannot starve the page: a client has
//! [`ServerLimits::request_deadline`] in all to send its whole request head
//! and body (not per read), and [`ServerLimits::response_deadline`] to take
//! the response; at most [`ServerLimits::max_connections`] connections are
//! served at once, and when a new one arrives at that limit the oldest
//! connection that is still sending its request (or not taking its
//! response) is closed to make room. A connection whose request is being
//! answered is never closed; only when every connection is in that state is
//! a new one refused with 503.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::Error;
use crate::api::{MAX_BODY_BYTES, Request, Response, ReviewState, handle};

const MAX_HEAD_BYTES: usize = 16 * 1024;

const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; \
                   connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// How many clients the server serves at once and how long each may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServerLimits {
    /// Connections served at once; a new one beyond it closes the oldest
    /// connection that is still sending its request or not taking its
    /// response.
    pub max_connections: usize,
    /// Time a client has for its whole request, head and body, from the
    /// moment it is accepted (a deadline, not a per-read timeout: a client
    /// sending a byte now and then is cut off when it runs out).
    pub request_deadline: Duration,
    /// Time a client has to take the whole response.
    pub response_deadline: Duration,
}

impl Default for ServerLimits {
    /// 32 connections, 10 s for the request, 10 s for the response.
    fn default() -> Self {
        Self {
            max_connections: 32,
            request_deadline: Duration::from_secs(10),
            response_deadline: Duration::from_secs(10),
        }
    }
}

/// A running review server.
#[derive(Debug)]
pub struct Server {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Server {
    /// Listens on `127.0.0.1:port` (0: any free port) and serves `state`
    /// on a background thread until [`Server::shutdown`] or drop, with the
    /// default [`ServerLimits`].
    pub fn start(state: ReviewState, port: u16) -> Result<Self, Error> {
        Self::start_with_limits(state, port, ServerLimits::default())
    }

    /// [`Server::start`] with other limits (tests use short deadlines).
    pub fn start_with_limits(
        state: ReviewState,
        port: u16,
        limits: ServerLimits,
    ) -> Result<Self, Error> {
        let bind = SocketAddr::from((Ipv4Addr::LOCALHOST, port));
        let listener = TcpListener::bind(bind).map_err(|source| Error::Bind {
            addr: bind.to_string(),
            source,
        })?;
        let addr = listener.local_addr().map_err(|source| Error::Bind {
            addr: bind.to_string(),
            source,
        })?;
        let stop = Arc::new(AtomicBool::new(false));
        let state = Arc::new(Mutex::new(state));
        let stop2 = stop.clone();
        let limits = ServerLimits {
            max_connections: limits.max_connections.max(1),
            ..limits
        };
        let thread = std::thread::Builder::new()
            .name("lfd-review-accept".into())
            .spawn(move || accept_loop(&listener, addr, &state, &stop2, limits))
            .map_err(|source| Error::Bind {
                addr: addr.to_string(),
                source,
            })?;
        Ok(Self {
            addr,
            stop,
            thread: Some(thread),
        })
    }

    /// The address served (always 127.0.0.1).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's URL.
    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/", self.addr.port())
    }

    /// Blocks until the server stops (it stops only on shutdown).
    pub fn wait(mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    /// Stops accepting and waits for the accept thread.
    pub fn shutdown(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wake the blocking accept.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_secs(1));
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.stop_now();
        }
    }
}

/// Where a connection is in its one request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Receiving the request: the client is in control of the pace.
    Reading,
    /// The request is complete and being answered: never cut.
    Handling,
    /// Sending the response: the client is in control of the pace again.
    Writing,
}

/// A connection as the accept loop sees it.
#[derive(Debug)]
struct Slot {
    id: u64,
    accepted: Instant,
    phase: Phase,
    /// Closed by the accept loop to make room (the thread then ends).
    closed: bool,
    /// A second handle on the socket, to close it from the accept loop.
    stream: TcpStream,
}

/// The connections being served.
#[derive(Debug, Default)]
struct Connections {
    slots: Mutex<Vec<Slot>>,
}

impl Connections {
    fn lock(&self) -> MutexGuard<'_, Vec<Slot>> {
        self.slots
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn set_phase(&self, id: u64, phase: Phase) {
        if let Some(s) = self.lock().iter_mut().find(|s| s.id == id) {
            s.phase = phase;
        }
    }

    fn remove(&self, id: u64) {
        self.lock().retain(|s| s.id != id);
    }
}

/// Removes its connection from the table when the connection's thread ends,
/// however it ends.
struct SlotGuard {
    id: u64,
    connections: Arc<Connections>,
}

impl Drop for SlotGuard {
    fn drop(&mut self) {
        self.connections.remove(self.id);
    }
}

/// The connection that makes room for a new one: the oldest of those whose
/// client sets the pace (still sending its request, or not taking its
/// response), `None` when every open connection is being answered. A pure
/// function of the table, so the rule is tested without sockets.
fn victim(slots: &[(u64, Instant, Phase)]) -> Option<u64> {
    slots
        .iter()
        .filter(|(_, _, phase)| *phase != Phase::Handling)
        .min_by_key(|(id, accepted, _)| (*accepted, *id))
        .map(|(id, _, _)| *id)
}

/// Refuses a connection from the accept loop without ever blocking it.
fn refuse_busy(stream: TcpStream) {
    let mut s = stream;
    let _ = s.set_nonblocking(true);
    let _ = write_response(
        &mut s,
        &Response {
            status: 503,
            content_type: "text/plain; charset=utf-8",
            body: b"too many connections".to_vec(),
        },
        false,
    );
}

fn accept_loop(
    listener: &TcpListener,
    addr: SocketAddr,
    state: &Arc<Mutex<ReviewState>>,
    stop: &Arc<AtomicBool>,
    limits: ServerLimits,
) {
    let connections = Arc::new(Connections::default());
    let mut next_id = 0u64;
    for conn in listener.incoming() {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let Ok(stream) = conn else {
            // Out of descriptors or memory: do not spin; the connections
            // being served end within their deadlines.
            std::thread::sleep(Duration::from_millis(10));
            continue;
        };
        let accepted = Instant::now();
        // Loopback only: the listener is bound to 127.0.0.1, so a peer from
        // elsewhere cannot arrive; checked anyway.
        if !stream.peer_addr().is_ok_and(|p| p.ip().is_loopback()) {
            continue;
        }
        let Ok(handle_for_close) = stream.try_clone() else {
            refuse_busy(stream);
            continue;
        };
        let id = next_id;
        next_id += 1;
        {
            let mut table = connections.lock();
            let open = table.iter().filter(|s| !s.closed).count();
            if open >= limits.max_connections {
                let candidates: Vec<(u64, Instant, Phase)> = table
                    .iter()
                    .filter(|s| !s.closed)
                    .map(|s| (s.id, s.accepted, s.phase))
                    .collect();
                match victim(&candidates).and_then(|v| table.iter_mut().find(|s| s.id == v)) {
                    Some(old) => {
                        // Its blocked read or write returns at once and
                        // its thread ends, removing the slot.
                        old.closed = true;
                        let _ = old.stream.shutdown(std::net::Shutdown::Both);
                    }
                    None => {
                        drop(table);
                        refuse_busy(stream);
                        continue;
                    }
                }
            }
            // Closed connections whose threads have not ended yet still hold
            // a thread: bound those too.
            if table.len() >= 2 * limits.max_connections {
                drop(table);
                refuse_busy(stream);
                continue;
            }
            table.push(Slot {
                id,
                accepted,
                phase: Phase::Reading,
                closed: false,
                stream: handle_for_close,
            });
        }
        let guard = SlotGuard {
            id,
            connections: connections.clone(),
        };
        let state = state.clone();
        let spawned = std::thread::Builder::new()
            .name("lfd-review-conn".into())
            .spawn(move || serve_connection(&stream, accepted, addr, &state, &guard, limits));
        // A thread that could not start dropped its guard: the slot is gone.
        drop(spawned);
    }
}

/// A socket read or written against a deadline for the whole exchange:
/// each read (write) waits at most for the time left, and none starts
/// after the deadline.
struct DeadlineStream<'a> {
    stream: &'a TcpStream,
    deadline: Instant,
}

impl DeadlineStream<'_> {
    fn time_left(&self) -> std::io::Result<Duration> {
        let left = self.deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            Err(std::io::ErrorKind::TimedOut.into())
        } else {
            Ok(left)
        }
    }
}

/// A socket timeout is `WouldBlock` on Unix: say `TimedOut` for both.
fn timed_out(e: std::io::Error) -> std::io::Error {
    match e.kind() {
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => {
            std::io::ErrorKind::TimedOut.into()
        }
        _ => e,
    }
}

impl Read for DeadlineStream<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let left = self.time_left()?;
        self.stream.set_read_timeout(Some(left))?;
        (&*self.stream).read(buf).map_err(timed_out)
    }
}

impl Write for DeadlineStream<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let left = self.time_left()?;
        self.stream.set_write_timeout(Some(left))?;
        (&*self.stream).write(buf).map_err(timed_out)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        (&*self.stream).flush()
    }
}

/// A request head and body, or the response that refuses it. A read that
/// times out (the deadline of a [`DeadlineStream`]) is a 408.
pub(crate) fn read_request(
    stream: &mut impl Read,
    addr: SocketAddr,
) -> Result<(Request, bool), Response> {
    let refuse = |status: u16, msg: &str| Response {
        status,
        content_type: "text/plain; charset=utf-8",
        body: msg.as_bytes().to_vec(),
    };
    let unreadable = |e: &std::io::Error| {
        if e.kind() == std::io::ErrorKind::TimedOut {
            refuse(408, "the request did not arrive in time")
        } else {
            refuse(400, "unreadable request")
        }
    };
    let mut reader = BufReader::new(stream);
    let mut head_bytes = 0usize;
    let mut lines = Vec::new();
    loop {
        let mut line = Vec::new();
        let n = (&mut reader)
            .take((MAX_HEAD_BYTES - head_bytes + 1) as u64)
            .read_until(b'\n', &mut line)
            .map_err(|e| unreadable(&e))?;
        if n == 0 {
            return Err(refuse(400, "connection closed before the request ended"));
        }
        head_bytes += n;
        if head_bytes > MAX_HEAD_BYTES {
            return Err(refuse(431, "request head too large"));
        }
        let text = String::from_utf8(line).map_err(|_| refuse(400, "request head is not UTF-8"))?;
        let text = text.trim_end_matches(['\r', '\n']).to_owned();
        if text.is_empty() {
            if lines.is_empty() {
                continue; // tolerate a leading blank line
            }
            break;
        }
        lines.push(text);
    }
    let mut first = lines[0].split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (first.next(), first.next(), first.next(), first.next())
    else {
        return Err(refuse(400, "malformed request line"));
    };
    if !version.starts_with("HTTP/1.") {
        return Err(refuse(505, "HTTP/1.x only"));
    }
    let mut host = None;
    let mut origin = None;
    let mut length: Option<usize> = None;
    let mut head_only = false;
    for h in &lines[1..] {
        // A header name is a token: no spaces before the colon, and no
        // folded continuation line (one that starts with a space), which
        // other parsers would read as part of the previous header.
        let Some((name, value)) = h.split_once(':') else {
            return Err(refuse(400, "malformed header"));
        };
        if !is_token(name) {
            return Err(refuse(400, "malformed header name"));
        }
        let value = value.trim_matches([' ', '\t']);
        match name.to_ascii_lowercase().as_str() {
            "host" if host.replace(value.to_owned()).is_some() => {
                return Err(refuse(400, "more than one Host header"));
            }
            "origin" if origin.replace(value.to_owned()).is_some() => {
                return Err(refuse(400, "more than one Origin header"));
            }
            "content-length" => {
                // 1*DIGIT only: no sign, no spaces, no list.
                if value.is_empty() || !value.bytes().all(|b| b.is_ascii_digit()) {
                    return Err(refuse(400, "bad Content-Length"));
                }
                // Digits too many for a usize are a body far too large.
                let n = value.parse::<usize>().unwrap_or(usize::MAX);
                if length.replace(n).is_some_and(|m| m != n) {
                    return Err(refuse(400, "conflicting Content-Length headers"));
                }
            }
            "transfer-encoding" => {
                return Err(refuse(501, "chunked request bodies are not accepted"));
            }
            _ => {}
        }
    }
    let port = addr.port();
    let allowed = [format!("127.0.0.1:{port}"), format!("localhost:{port}")];
    match &host {
        Some(h) if allowed.iter().any(|a| a.eq_ignore_ascii_case(h)) => {}
        _ => {
            return Err(refuse(
                421,
                "this server answers only requests for 127.0.0.1 or localhost on its own port",
            ));
        }
    }
    if method == "POST" {
        let ok_origin = origin.as_ref().is_none_or(|o| {
            allowed
                .iter()
                .any(|a| o.eq_ignore_ascii_case(&format!("http://{a}")))
        });
        if !ok_origin {
            return Err(refuse(403, "cross-origin request refused"));
        }
    }
    if method == "HEAD" {
        head_only = true;
    }
    let length = length.unwrap_or(0);
    if length > MAX_BODY_BYTES {
        return Err(refuse(413, "request body too large"));
    }
    let mut body = vec![0u8; length];
    reader.read_exact(&mut body).map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            refuse(400, "request body shorter than its Content-Length")
        } else {
            unreadable(&e)
        }
    })?;
    let path = target.split(['?', '#']).next().unwrap_or("").to_owned();
    Ok((
        Request {
            method: method.to_owned(),
            path,
            body,
        },
        head_only,
    ))
}

/// Whether `s` is an HTTP token (a header name): visible ASCII, no
/// separators, not empty.
fn is_token(s: &str) -> bool {
    !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"!#$%&'*+-.^_`|~".contains(&b))
}

/// A request as the server parsed it, for the fuzz entry point.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParsedRequest {
    /// Method, path and body.
    pub request: Request,
    /// A `HEAD` request: the response is sent without its body.
    pub head_only: bool,
}

/// Parses `bytes` as one whole request to a server on 127.0.0.1:4000,
/// exactly as a connection is read (head, headers, `Host` and `Origin`
/// rules, body framing), or the status it is refused with.
pub fn parse_request_bytes(bytes: &[u8]) -> Result<ParsedRequest, u16> {
    let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, 4000));
    let mut input = bytes;
    read_request(&mut input, addr)
        .map(|(request, head_only)| ParsedRequest { request, head_only })
        .map_err(|refusal| refusal.status)
}

/// Entry points for fuzz targets: each takes arbitrary bytes, returns
/// nothing and never panics (a panic is the bug a fuzzer finds).
pub mod fuzzing {
    /// Parses `bytes` as one HTTP request exactly as the review server
    /// does ([`super::parse_request_bytes`]) and checks what a parse
    /// promises (in debug builds, as fuzzers build): an accepted request's
    /// path has no query string or fragment, and its body is within
    /// [`crate::api::MAX_BODY_BYTES`].
    pub fn request(bytes: &[u8]) {
        if let Ok(parsed) = super::parse_request_bytes(bytes) {
            debug_assert!(!parsed.request.path.contains(['?', '#']));
            debug_assert!(parsed.request.body.len() <= crate::api::MAX_BODY_BYTES);
        }
    }
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        409 => "Conflict",
        413 => "Payload Too Large",
        421 => "Misdirected Request",
        422 => "Unprocessable Content",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        501 => "Not Implemented",
        503 => "Service Unavailable",
        505 => "HTTP Version Not Supported",
        _ => "Status",
    }
}

fn write_response(stream: &mut impl Write, r: &Response, head_only: bool) -> std::io::Result<()> {
    let head = format!(
        "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nConnection: close\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\n\
         Referrer-Policy: no-referrer\r\nContent-Security-Policy: {CSP}\r\n\r\n",
        r.status,
        reason(r.status),
        r.content_type,
        r.body.len()
    );
    stream.write_all(head.as_bytes())?;
    if !head_only {
        stream.write_all(&r.body)?;
    }
    stream.flush()
}

fn serve_connection(
    stream: &TcpStream,
    accepted: Instant,
    addr: SocketAddr,
    state: &Arc<Mutex<ReviewState>>,
    slot: &SlotGuard,
    limits: ServerLimits,
) {
    let mut incoming = DeadlineStream {
        stream,
        deadline: accepted + limits.request_deadline,
    };
    let (response, head_only) = match read_request(&mut incoming, addr) {
        Ok((req, head_only)) => {
            slot.connections.set_phase(slot.id, Phase::Handling);
            let response = match state.lock() {
                Ok(mut s) => handle(&mut s, &req),
                Err(poisoned) => handle(&mut poisoned.into_inner(), &req),
            };
            (response, head_only)
        }
        Err(refusal) => (refusal, false),
    };
    slot.connections.set_phase(slot.id, Phase::Writing);
    let mut outgoing = DeadlineStream {
        stream,
        deadline: Instant::now() + limits.response_deadline,
    };
    let _ = write_response(&mut outgoing, &response, head_only);
    let _ = stream.shutdown(std::net::Shutdown::Both);
}

#[cfg(test)]
mod tests {
    use super::*;

    const ADDR: &str = "127.0.0.1:4000";

    fn check(raw: &str, expected: Result<(&str, &str, &str), u16>) {
        let addr: SocketAddr = ADDR.parse().expect("addr");
        let got = read_request(&mut raw.as_bytes(), addr);
        match (got, expected) {
            (Ok((req, _)), Ok((method, path, body))) => {
                assert_eq!(
                    (req.method.as_str(), req.path.as_str(), req.body.as_slice()),
                    (method, path, body.as_bytes()),
                    "{raw:?}"
                );
            }
            (Err(resp), Err(status)) => assert_eq!(resp.status, status, "{raw:?}"),
            (Ok((req, _)), Err(status)) => panic!("{raw:?}: accepted {req:?}, wanted {status}"),
            (Err(resp), Ok(_)) => panic!(
                "{raw:?}: refused {} {}",
                resp.status,
                String::from_utf8_lossy(&resp.body)
            ),
        }
    }

    #[test]
    fn requests_are_framed_and_refused_by_rule() {
        let host = "Host: 127.0.0.1:4000\r\n";
        check(
            &format!("GET /app.js?v=1 HTTP/1.1\r\n{host}\r\n"),
            Ok(("GET", "/app.js", "")),
        );
        check(
            &format!("POST /api/save HTTP/1.1\r\n{host}Content-Length: 2\r\n\r\n{{}}"),
            Ok(("POST", "/api/save", "{}")),
        );
        check(
            "GET / HTTP/1.1\r\nHost: LOCALHOST:4000\r\n\r\n",
            Ok(("GET", "/", "")),
        );
        check("GET / HTTP/1.1\r\n\r\n", Err(421));
        check("GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", Err(421));
        check("GET / HTTP/1.1\r\nHost: 10.0.0.1:4000\r\n\r\n", Err(421));
        check(
            &format!("GET / HTTP/1.1\r\n{host}Host: 127.0.0.1:4000\r\n\r\n"),
            Err(400),
        );
        check(
            &format!("POST /api/save HTTP/1.1\r\n{host}Origin: http://a.example\r\n\r\n"),
            Err(403),
        );
        check(
            &format!(
                "POST /api/save HTTP/1.1\r\n{host}Content-Length: 2\r\nContent-Length: 3\r\n\r\n{{}}"
            ),
            Err(400),
        );
        check(
            &format!(
                "POST /api/save HTTP/1.1\r\n{host}Transfer-Encoding: chunked\r\n\r\n0\r\n\r\n"
            ),
            Err(501),
        );
        check(
            &format!("POST /api/save HTTP/1.1\r\n{host}Content-Length: 10\r\n\r\n{{}}"),
            Err(400),
        );
        check(&format!("GET / HTTP/2\r\n{host}\r\n"), Err(505));
        check("GET /\r\n\r\n", Err(400));
        check("", Err(400));
        let long = format!(
            "GET / HTTP/1.1\r\n{host}X: {}\r\n\r\n",
            "a".repeat(MAX_HEAD_BYTES)
        );
        check(&long, Err(431));
    }

    #[test]
    fn headers_that_could_be_read_two_ways_are_refused() {
        let host = "Host: 127.0.0.1:4000\r\n";
        let post = |headers: &str| format!("POST /api/save HTTP/1.1\r\n{host}{headers}\r\n{{}}");
        // A second Origin, even our own after a foreign one (or the reverse).
        for origins in [
            "Origin: http://a.example\r\nOrigin: http://127.0.0.1:4000\r\n",
            "Origin: http://127.0.0.1:4000\r\nOrigin: http://a.example\r\n",
            "Origin: http://127.0.0.1:4000\r\nOrigin: http://127.0.0.1:4000\r\n",
        ] {
            check(&post(&format!("{origins}Content-Length: 2\r\n")), Err(400));
        }
        check(
            &post("Origin: http://127.0.0.1:4000\r\nContent-Length: 2\r\n"),
            Ok(("POST", "/api/save", "{}")),
        );
        // Content-Length is digits and nothing else.
        for bad in [
            "+2", "-2", "2 2", "2,2", "0x2", "2.0", "", "\u{663}", "²", "2a", "+0",
        ] {
            check(&post(&format!("Content-Length: {bad}\r\n")), Err(400));
        }
        check(
            &post("Content-Length: 002\r\n"),
            Ok(("POST", "/api/save", "{}")),
        );
        check(
            &post("Content-Length:2\r\n"),
            Ok(("POST", "/api/save", "{}")),
        );
        check(
            &post("Content-Length: 99999999999999999999999\r\n"),
            Err(413),
        );
        // A header name is a token: no space before the colon, no folding.
        check(
            &format!("GET / HTTP/1.1\r\n{host}Host : 127.0.0.1:4000\r\n\r\n"),
            Err(400),
        );
        check(
            &format!("GET / HTTP/1.1\r\n{host}X-A: 1\r\n Host: a.example\r\n\r\n"),
            Err(400),
        );
        check("GET / HTTP/1.1\r\n\tHost: 127.0.0.1:4000\r\n\r\n", Err(400));
        check(&format!("GET / HTTP/1.1\r\n{host}: x\r\n\r\n"), Err(400));
    }

    #[test]
    fn the_connection_closed_to_make_room_is_the_oldest_not_being_answered() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        assert_eq!(victim(&[]), None);
        assert_eq!(
            victim(&[(7, at(5), Phase::Reading), (3, at(9), Phase::Reading)]),
            Some(7),
            "the oldest"
        );
        assert_eq!(
            victim(&[
                (1, at(0), Phase::Handling),
                (2, at(4), Phase::Writing),
                (3, at(2), Phase::Reading),
            ]),
            Some(3),
            "never one being answered"
        );
        assert_eq!(
            victim(&[(1, at(0), Phase::Handling), (2, at(1), Phase::Writing)]),
            Some(2),
            "a client not taking its response"
        );
        assert_eq!(
            victim(&[(1, at(0), Phase::Handling), (2, at(1), Phase::Handling)]),
            None,
            "all being answered: the new connection is refused instead"
        );
    }

    #[test]
    fn the_fuzz_entry_parses_like_a_connection_and_never_panics() {
        let host = "Host: 127.0.0.1:4000\r\n";
        let ok = format!("POST /api/check?x#y HTTP/1.1\r\n{host}Content-Length: 2\r\n\r\n{{}}");
        assert_eq!(
            parse_request_bytes(ok.as_bytes()),
            Ok(ParsedRequest {
                request: Request {
                    method: "POST".into(),
                    path: "/api/check".into(),
                    body: b"{}".to_vec(),
                },
                head_only: false,
            })
        );
        let head = format!("HEAD / HTTP/1.1\r\n{host}\r\n");
        assert!(parse_request_bytes(head.as_bytes()).is_ok_and(|p| p.head_only));
        assert_eq!(parse_request_bytes(b"GET / HTTP/1.1\r\n\r\n"), Err(421));
        assert_eq!(parse_request_bytes(b"\xff\xfe\r\n\r\n"), Err(400));
        // Mutations of a valid request (a fixed xorshift, so the run is the
        // same every time): every one is parsed or refused, none panics.
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut statuses = std::collections::BTreeSet::new();
        for _ in 0..20_000 {
            let mut bytes = ok.as_bytes().to_vec();
            for _ in 0..(next() % 4 + 1) {
                let i = (next() as usize) % (bytes.len() + 1);
                match next() % 3 {
                    0 if i < bytes.len() => bytes[i] = next() as u8,
                    1 if i < bytes.len() => {
                        bytes.remove(i);
                    }
                    _ => bytes.insert(i, b"\r\n :+0\xff"[(next() % 7) as usize]),
                }
            }
            fuzzing::request(&bytes);
            statuses.insert(parse_request_bytes(&bytes).map_or_else(|s| s, |_| 200));
        }
        assert!(
            statuses.contains(&200) && statuses.contains(&400),
            "{statuses:?}"
        );
        fuzzing::request(&[]);
        fuzzing::request(&vec![b'a'; 3 * MAX_HEAD_BYTES]);
    }
}
