//! The screen's HTTP server: one accepting thread, and one thread per connection, so a slow
//! browser holds only its own thread. Each browser's view stream reads from its own
//! [`Subscription`]; nothing here ever waits on the IPC thread or it on us.

use std::io;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use super::PAGE_HTML;
use super::http::{self, HttpError, Route};
use super::hub::{Hub, Subscription};

/// Connections served at once; past it a browser is told to come back later (503). Every
/// screen and test page in a lab fits many times over.
pub const MAX_CONNECTIONS: usize = 64;

/// How long a connection may take to send its request.
pub const READ_TIMEOUT: Duration = Duration::from_secs(5);

/// How long one write to a browser may block. A browser that takes longer (stalled, its
/// machine asleep) loses its stream; its page reconnects once it can.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(5);

/// An idle stream sends a comment this often, so a browser that left is noticed.
pub const KEEPALIVE: Duration = Duration::from_secs(10);

/// Starts serving on `listener`; returns the accepting thread.
pub fn spawn(listener: TcpListener, hub: Arc<Hub>) -> io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name("screen-accept".into())
        .spawn(move || accept_loop(&listener, &hub))
}

/// Counts a connection while its thread lives.
struct Open(Arc<AtomicUsize>);

impl Drop for Open {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

fn accept_loop(listener: &TcpListener, hub: &Arc<Hub>) {
    let open = Arc::new(AtomicUsize::new(0));
    for conn in listener.incoming() {
        // A failed accept (the peer reset before we took it, too many files) is that
        // connection's problem, not the server's.
        let Ok(mut conn) = conn else { continue };
        if open.fetch_add(1, Ordering::AcqRel) >= MAX_CONNECTIONS {
            open.fetch_sub(1, Ordering::AcqRel);
            let _ = http::respond(
                &mut conn,
                "503 Service Unavailable",
                "text/plain",
                b"too many connections\n",
            );
            continue;
        }
        let guard = Open(Arc::clone(&open));
        let hub = Arc::clone(hub);
        // Without a thread the connection is dropped, and its page reconnects.
        let _ = std::thread::Builder::new()
            .name("screen-browser".into())
            .spawn(move || {
                let _guard = guard;
                let _ = serve(conn, &hub);
            });
    }
}

/// Answers one connection's request.
fn serve(mut conn: TcpStream, hub: &Hub) -> Result<(), HttpError> {
    conn.set_read_timeout(Some(READ_TIMEOUT))?;
    conn.set_write_timeout(Some(WRITE_TIMEOUT))?;
    // Views are small and each must leave at once, not wait for a fuller segment.
    conn.set_nodelay(true)?;
    let head = match http::read_head(&mut conn).and_then(|h| http::parse_head(&h)) {
        Ok(head) => head,
        Err(HttpError::Malformed(why)) => {
            http::respond(&mut conn, "400 Bad Request", "text/plain", why.as_bytes())?;
            return Ok(());
        }
        Err(e) => return Err(e),
    };
    match head.route() {
        Route::Page => http::respond(
            &mut conn,
            "200 OK",
            "text/html; charset=utf-8",
            PAGE_HTML.as_bytes(),
        )?,
        Route::View => match hub.latest() {
            Some(view) => http::respond(&mut conn, "200 OK", "application/json", view.as_bytes())?,
            None => http::respond(
                &mut conn,
                "503 Service Unavailable",
                "text/plain",
                b"no view yet\n",
            )?,
        },
        Route::Events => stream(&mut conn, hub.subscribe())?,
        Route::Favicon => http::respond(&mut conn, "204 No Content", "text/plain", b"")?,
        Route::NotFound => http::respond(&mut conn, "404 Not Found", "text/plain", b"not found\n")?,
        Route::MethodNotAllowed => http::respond(
            &mut conn,
            "405 Method Not Allowed",
            "text/plain",
            b"only GET\n",
        )?,
    }
    Ok(())
}

/// Streams views to one browser until it leaves or stalls past [`WRITE_TIMEOUT`].
fn stream(conn: &mut TcpStream, views: Subscription) -> io::Result<()> {
    http::start_events(conn)?;
    loop {
        match views.next(KEEPALIVE) {
            Some(view) => http::send_event(conn, &view)?,
            None => http::send_keepalive(conn)?,
        }
    }
}

/// The address to show people for `addr`: a wildcard listen address is reached through
/// the machine's own name or address, which the caller knows better than we do.
pub fn url_of(addr: SocketAddr) -> String {
    format!("http://{addr}/")
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use std::io::{BufRead, BufReader, Read, Write};

    fn start() -> (SocketAddr, Arc<Hub>) {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let hub = Arc::new(Hub::default());
        spawn(listener, Arc::clone(&hub)).unwrap();
        (addr, hub)
    }

    fn get(addr: SocketAddr, path: &str) -> String {
        let mut c = TcpStream::connect(addr).unwrap();
        write!(c, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        let mut out = String::new();
        c.read_to_string(&mut out).unwrap();
        out
    }

    #[test]
    fn the_page_and_the_view_are_served_and_unknown_paths_are_not() {
        let (addr, hub) = start();
        let page = get(addr, "/");
        assert!(page.starts_with("HTTP/1.1 200 OK\r\nContent-Type: text/html"));
        assert!(page.contains("<html"));
        assert!(get(addr, "/view.json").starts_with("HTTP/1.1 503"));
        hub.publish(Arc::from(r#"{"view":7}"#));
        assert!(get(addr, "/view.json").ends_with("\r\n\r\n{\"view\":7}"));
        assert!(get(addr, "/x").starts_with("HTTP/1.1 404"));
        let mut c = TcpStream::connect(addr).unwrap();
        c.write_all(b"BREW / HTCPCP/1.0\r\n\r\n").unwrap();
        let mut out = String::new();
        c.read_to_string(&mut out).unwrap();
        assert!(out.starts_with("HTTP/1.1 400"), "{out}");
    }

    /// Reads one stream's events until `last` arrives; returns how many it saw.
    fn read_until(conn: TcpStream, last: &str) -> usize {
        let mut seen = 0;
        for line in BufReader::new(conn).lines() {
            let line = line.unwrap();
            if let Some(d) = line.strip_prefix("data: ") {
                seen += 1;
                if d.ends_with(last) {
                    return seen;
                }
            }
        }
        panic!("the stream ended before {last}");
    }

    #[test]
    fn a_stalled_browser_never_blocks_publishing_and_the_others_get_the_newest_view() {
        let (addr, hub) = start();
        // One browser asks for the stream and never reads: its socket buffers fill.
        let mut stalled = TcpStream::connect(addr).unwrap();
        stalled.write_all(b"GET /events HTTP/1.1\r\n\r\n").unwrap();
        let mut reader = TcpStream::connect(addr).unwrap();
        reader.write_all(b"GET /events HTTP/1.1\r\n\r\n").unwrap();
        while hub.browsers() < 2 {
            std::thread::sleep(Duration::from_millis(5));
        }
        let reading = std::thread::spawn(move || read_until(reader, "#last"));
        // 2000 views of 64 KiB: 128 MiB, far past what the stalled socket can buffer. If a
        // publish waited for that browser, this loop would never end.
        let filler = "x".repeat(64 * 1024);
        for n in 0..2000 {
            hub.publish(Arc::from(format!("{n} {filler}")));
        }
        hub.publish(Arc::from(format!("{filler} #last")));
        let seen = reading.join().unwrap();
        assert!(seen >= 1, "the reading browser got the last view");
        assert!(
            hub.dropped() > 0,
            "the stalled browser's oldest views were dropped"
        );
        drop(stalled);
    }

    #[test]
    fn a_wildcard_listen_address_is_served_on_the_loopback_too() {
        let listener = TcpListener::bind("0.0.0.0:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        spawn(listener, Arc::new(Hub::default())).unwrap();
        let addr: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
        assert!(get(addr, "/").starts_with("HTTP/1.1 200 OK"));
    }

    #[test]
    fn a_stream_gets_the_latest_view_then_each_new_one() {
        let (addr, hub) = start();
        hub.publish(Arc::from("1"));
        let mut c = TcpStream::connect(addr).unwrap();
        c.write_all(b"GET /events HTTP/1.1\r\n\r\n").unwrap();
        let mut lines = BufReader::new(c).lines();
        let mut data = move || loop {
            let line = lines.next().unwrap().unwrap();
            if let Some(d) = line.strip_prefix("data: ") {
                return d.to_string();
            }
        };
        assert_eq!(data(), "1");
        // The subscription exists once the first view arrived.
        hub.publish(Arc::from("2"));
        assert_eq!(data(), "2");
        assert_eq!(hub.browsers(), 1);
    }
}
