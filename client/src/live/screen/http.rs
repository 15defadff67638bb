//! The little HTTP/1.1 the patient screen needs: read one request head, answer `GET` of the
//! page, the view as JSON, or the view stream as Server-Sent Events, and refuse the rest.
//!
//! Only what a browser's `GET` sends is understood: a request line and headers, no body.
//! Every connection answers one request and closes (`Connection: close`), except the event
//! stream, which stays open until the browser leaves. Parsing is pure ([`parse_head`]) and
//! fuzzed (`fuzz/fuzz_targets/http_head.rs`).

use std::io::{self, Read, Write};

/// The longest request head accepted, bytes: a browser's GET is well under 2 KiB.
pub const MAX_HEAD_BYTES: usize = 8 * 1024;

/// Why a request could not be read.
#[derive(Debug, thiserror::Error)]
pub enum HttpError {
    /// The head did not end within [`MAX_HEAD_BYTES`].
    #[error("request head longer than {MAX_HEAD_BYTES} bytes")]
    TooLarge,
    /// The connection closed before the head ended.
    #[error("connection closed before the request head ended")]
    Truncated,
    /// Not an HTTP/1.x request line.
    #[error("malformed request: {0}")]
    Malformed(&'static str),
    /// Reading the socket failed (including its read timeout).
    #[error("reading the request: {0}")]
    Io(#[from] io::Error),
}

/// A request's method and path (without its query string).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RequestHead {
    /// `GET`, `HEAD`, …
    pub method: String,
    /// The path, e.g. `/events`.
    pub path: String,
}

/// What a request asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// `/`: the page.
    Page,
    /// `/events`: the view stream.
    Events,
    /// `/view.json`: the latest view, once.
    View,
    /// `/favicon.ico`: nothing (so the browser stops asking).
    Favicon,
    /// Any other path.
    NotFound,
    /// Not a `GET`.
    MethodNotAllowed,
}

impl RequestHead {
    /// The route of this request.
    pub fn route(&self) -> Route {
        if self.method != "GET" {
            return Route::MethodNotAllowed;
        }
        match self.path.as_str() {
            "/" | "/index.html" => Route::Page,
            "/events" => Route::Events,
            "/view.json" => Route::View,
            "/favicon.ico" => Route::Favicon,
            _ => Route::NotFound,
        }
    }
}

/// Parses a request head (the bytes up to and including the blank line).
pub fn parse_head(head: &[u8]) -> Result<RequestHead, HttpError> {
    let text = std::str::from_utf8(head).map_err(|_| HttpError::Malformed("not UTF-8"))?;
    let line = text
        .split("\r\n")
        .next()
        .ok_or(HttpError::Malformed("no request line"))?;
    let mut parts = line.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(HttpError::Malformed(
            "request line is not `METHOD PATH HTTP/1.x`",
        ));
    };
    if !version.starts_with("HTTP/1.") {
        return Err(HttpError::Malformed("not HTTP/1.x"));
    }
    if method.is_empty() || !method.bytes().all(|b| b.is_ascii_uppercase()) {
        return Err(HttpError::Malformed("method is not an uppercase token"));
    }
    if !target.starts_with('/') {
        return Err(HttpError::Malformed("path does not start with /"));
    }
    let path = target.split(['?', '#']).next().unwrap_or(target);
    Ok(RequestHead {
        method: method.to_string(),
        path: path.to_string(),
    })
}

/// Reads a request head from the connection, up to its blank line. The caller sets the
/// socket's read timeout, so a client that sends nothing cannot hold its thread.
pub fn read_head(conn: &mut impl Read) -> Result<Vec<u8>, HttpError> {
    let mut head = Vec::with_capacity(1024);
    let mut buf = [0u8; 1024];
    loop {
        let n = conn.read(&mut buf)?;
        if n == 0 {
            return Err(HttpError::Truncated);
        }
        // The blank line may straddle two reads: search from three bytes before the new ones.
        let from = head.len().saturating_sub(3);
        head.extend_from_slice(&buf[..n]);
        if let Some(end) = head[from..].windows(4).position(|w| w == b"\r\n\r\n") {
            head.truncate(from + end + 4);
            return Ok(head);
        }
        if head.len() > MAX_HEAD_BYTES {
            return Err(HttpError::TooLarge);
        }
    }
}

/// Writes a whole response and its body; the connection closes after it.
pub fn respond(
    conn: &mut impl Write,
    status: &str,
    content_type: &str,
    body: &[u8],
) -> io::Result<()> {
    write!(
        conn,
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    )?;
    conn.write_all(body)?;
    conn.flush()
}

/// How long a disconnected page waits before it reconnects, ms (sent as SSE `retry`).
pub const RECONNECT_MS: u32 = 1000;

/// Starts an event stream: the head, and the reconnection delay.
pub fn start_events(conn: &mut impl Write) -> io::Result<()> {
    write!(
        conn,
        "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: keep-alive\r\n\r\nretry: {RECONNECT_MS}\n\n"
    )?;
    conn.flush()
}

/// Sends one event whose data is `data`, which must be one line (JSON from serde_json is).
pub fn send_event(conn: &mut impl Write, data: &str) -> io::Result<()> {
    // A newline would end the event early and corrupt the stream; serde_json never writes
    // one, so this is a caller's bug, refused rather than sent.
    if data.contains(['\n', '\r']) {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "an event's data must be one line",
        ));
    }
    conn.write_all(b"data: ")?;
    conn.write_all(data.as_bytes())?;
    conn.write_all(b"\n\n")?;
    conn.flush()
}

/// Sends an SSE comment, which browsers ignore: it keeps idle proxies from closing the
/// stream and finds a browser that has gone.
pub fn send_keepalive(conn: &mut impl Write) -> io::Result<()> {
    conn.write_all(b": keepalive\n\n")?;
    conn.flush()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_browsers_get_is_routed_by_its_path() {
        let head = b"GET /events?x=1 HTTP/1.1\r\nHost: 127.0.0.1:8080\r\nAccept: text/event-stream\r\n\r\n";
        let r = parse_head(head).unwrap();
        assert_eq!(r.path, "/events");
        assert_eq!(r.route(), Route::Events);
        for (line, route) in [
            ("GET / HTTP/1.1", Route::Page),
            ("GET /view.json HTTP/1.0", Route::View),
            ("GET /nothing HTTP/1.1", Route::NotFound),
            ("POST / HTTP/1.1", Route::MethodNotAllowed),
        ] {
            let r = parse_head(format!("{line}\r\n\r\n").as_bytes()).unwrap();
            assert_eq!(r.route(), route, "{line}");
        }
    }

    #[test]
    fn what_is_not_an_http_request_is_malformed() {
        for bad in [
            &b"\r\n\r\n"[..],
            b"GET\r\n\r\n",
            b"GET / HTTP/2\r\n\r\n",
            b"get / HTTP/1.1\r\n\r\n",
            b"GET relative HTTP/1.1\r\n\r\n",
            b"GET / HTTP/1.1 extra\r\n\r\n",
            b"\xff\xfe / HTTP/1.1\r\n\r\n",
        ] {
            assert!(
                matches!(parse_head(bad), Err(HttpError::Malformed(_))),
                "{bad:?}"
            );
        }
    }

    /// A reader that hands out its bytes a few at a time, as a socket may.
    struct Trickle<'a>(&'a [u8], usize);

    impl Read for Trickle<'_> {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            let n = self.1.min(self.0.len()).min(buf.len());
            buf[..n].copy_from_slice(&self.0[..n]);
            self.0 = &self.0[n..];
            Ok(n)
        }
    }

    #[test]
    fn the_head_ends_at_its_blank_line_however_it_arrives() {
        let request = b"GET / HTTP/1.1\r\nHost: x\r\n\r\nnext request bytes";
        for chunk in [1, 2, 3, 5, 1024] {
            let head = read_head(&mut Trickle(request, chunk)).unwrap();
            assert_eq!(
                head, b"GET / HTTP/1.1\r\nHost: x\r\n\r\n",
                "chunks of {chunk}"
            );
        }
        assert!(matches!(
            read_head(&mut Trickle(b"GET / HTTP/1.1\r\n", 4)),
            Err(HttpError::Truncated)
        ));
        let endless = vec![b'a'; 3 * MAX_HEAD_BYTES];
        assert!(matches!(
            read_head(&mut Trickle(&endless, 1024)),
            Err(HttpError::TooLarge)
        ));
    }

    #[test]
    fn events_are_one_data_line_each() {
        let mut out = Vec::new();
        start_events(&mut out).unwrap();
        send_event(&mut out, r#"{"view":1}"#).unwrap();
        send_keepalive(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\n"));
        assert!(text.ends_with("retry: 1000\n\ndata: {\"view\":1}\n\n: keepalive\n\n"));
        assert!(send_event(&mut Vec::new(), "a\nb").is_err());
    }
}
