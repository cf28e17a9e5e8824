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
//! page load nothing but this server's own assets.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::Error;
use crate::api::{MAX_BODY_BYTES, Request, Response, ReviewState, handle};

const MAX_HEAD_BYTES: usize = 16 * 1024;
const MAX_CONNECTIONS: usize = 32;
const READ_TIMEOUT: Duration = Duration::from_secs(10);

const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; \
                   connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// A running review server.
#[derive(Debug)]
pub struct Server {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Server {
    /// Listens on `127.0.0.1:port` (0: any free port) and serves `state`
    /// on a background thread until [`Server::shutdown`] or drop.
    pub fn start(state: ReviewState, port: u16) -> Result<Self, Error> {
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
        let thread = std::thread::Builder::new()
            .name("lfd-review-accept".into())
            .spawn(move || accept_loop(&listener, addr, &state, &stop2))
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

fn accept_loop(
    listener: &TcpListener,
    addr: SocketAddr,
    state: &Arc<Mutex<ReviewState>>,
    stop: &Arc<AtomicBool>,
) {
    let active = Arc::new(AtomicUsize::new(0));
    for conn in listener.incoming() {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let Ok(stream) = conn else { continue };
        // Loopback only: the listener is bound to 127.0.0.1, so a peer from
        // elsewhere cannot arrive; checked anyway.
        if !stream.peer_addr().is_ok_and(|p| p.ip().is_loopback()) {
            continue;
        }
        if active.load(Ordering::SeqCst) >= MAX_CONNECTIONS {
            let mut s = stream;
            let _ = write_response(
                &mut s,
                &Response {
                    status: 503,
                    content_type: "text/plain; charset=utf-8",
                    body: b"too many connections".to_vec(),
                },
                false,
            );
            continue;
        }
        active.fetch_add(1, Ordering::SeqCst);
        let (state, active2) = (state.clone(), active.clone());
        let spawned = std::thread::Builder::new()
            .name("lfd-review-conn".into())
            .spawn(move || {
                serve_connection(stream, addr, &state);
                active2.fetch_sub(1, Ordering::SeqCst);
            });
        if spawned.is_err() {
            active.fetch_sub(1, Ordering::SeqCst);
        }
    }
}

/// A request head and body, or the response that refuses it.
pub(crate) fn read_request(
    stream: &mut impl Read,
    addr: SocketAddr,
) -> Result<(Request, bool), Response> {
    let refuse = |status: u16, msg: &str| Response {
        status,
        content_type: "text/plain; charset=utf-8",
        body: msg.as_bytes().to_vec(),
    };
    let mut reader = BufReader::new(stream);
    let mut head_bytes = 0usize;
    let mut lines = Vec::new();
    loop {
        let mut line = Vec::new();
        let n = (&mut reader)
            .take((MAX_HEAD_BYTES - head_bytes + 1) as u64)
            .read_until(b'\n', &mut line)
            .map_err(|_| refuse(400, "unreadable request"))?;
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
        let Some((name, value)) = h.split_once(':') else {
            return Err(refuse(400, "malformed header"));
        };
        let value = value.trim();
        match name.trim().to_ascii_lowercase().as_str() {
            "host" if host.replace(value.to_owned()).is_some() => {
                return Err(refuse(400, "more than one Host header"));
            }
            "origin" => origin = Some(value.to_owned()),
            "content-length" => {
                let n = value
                    .parse::<usize>()
                    .map_err(|_| refuse(400, "bad Content-Length"))?;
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
    reader
        .read_exact(&mut body)
        .map_err(|_| refuse(400, "request body shorter than its Content-Length"))?;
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

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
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

fn serve_connection(mut stream: TcpStream, addr: SocketAddr, state: &Arc<Mutex<ReviewState>>) {
    let _ = stream.set_read_timeout(Some(READ_TIMEOUT));
    let _ = stream.set_write_timeout(Some(READ_TIMEOUT));
    let (response, head_only) = match read_request(&mut stream, addr) {
        Ok((req, head_only)) => {
            let response = match state.lock() {
                Ok(mut s) => handle(&mut s, &req),
                Err(poisoned) => handle(&mut poisoned.into_inner(), &req),
            };
            (response, head_only)
        }
        Err(refusal) => (refusal, false),
    };
    let _ = write_response(&mut stream, &response, head_only);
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
}
