//! The listener: one thread per connection, a bounded number of sessions, `GET /healthz`,
//! and every failure of one connection kept inside it.

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::protocol::frame::CloseFrame;
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::{Message, WebSocket};

use super::msgpack;
use super::session::{CallError, Session};
use crate::calib::Calibration;
use crate::policy::Factory;

/// Longest HTTP request head read before the WebSocket handshake.
const MAX_HEAD: usize = 16 * 1024;

/// Most connections in their HTTP handshake at once (beyond the sessions), so a flood of idle
/// sockets cannot take every thread.
const MAX_HANDSHAKES: usize = 32;

/// How long a connection the server closes keeps reading (and dropping) what its client
/// still sends, so the client reads the frames that say why; see [`linger`].
const LINGER: Duration = Duration::from_secs(2);

/// Limits of a server.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Most sessions (connections past the handshake) at once.
    pub max_sessions: usize,
    /// Largest message accepted (bytes).
    pub max_message: usize,
    /// A connection silent for this long is closed (its session freed).
    pub idle: Duration,
}

/// A bound server; [`Server::run`] serves until [`Server::stopper`]'s flag is set.
#[derive(Debug)]
pub struct Server {
    listener: TcpListener,
    shared: Arc<Shared>,
}

#[derive(Debug)]
struct Shared {
    factory: Arc<Factory>,
    calib: Option<Arc<Calibration>>,
    metadata: Vec<u8>,
    limits: Limits,
    sessions: AtomicUsize,
    handshakes: AtomicUsize,
    served: AtomicUsize,
    stop: AtomicBool,
}

/// Stops a running server from another thread.
#[derive(Debug, Clone)]
pub struct Stopper {
    shared: Arc<Shared>,
    addr: SocketAddr,
}

impl Stopper {
    /// Stops accepting; sessions already open finish on their own.
    pub fn stop(&self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        // wake the blocking accept
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_secs(1));
    }

    /// Sessions open now.
    pub fn sessions(&self) -> usize {
        self.shared.sessions.load(Ordering::SeqCst)
    }

    /// Sessions served since the start.
    pub fn served(&self) -> usize {
        self.shared.served.load(Ordering::SeqCst)
    }
}

impl Server {
    /// Binds `addr`; `metadata` is the frame every client gets on connect, `calib` the camera
    /// calibration sessions use when a client sends none.
    pub fn bind(
        addr: &str,
        factory: Arc<Factory>,
        calib: Option<Arc<Calibration>>,
        metadata: Vec<u8>,
        limits: Limits,
    ) -> Result<Self> {
        anyhow::ensure!(limits.max_sessions >= 1, "--max-sessions must be at least 1");
        let listener = TcpListener::bind(addr).with_context(|| format!("cannot listen on {addr}"))?;
        let shared = Arc::new(Shared {
            factory,
            calib,
            metadata,
            limits,
            sessions: AtomicUsize::new(0),
            handshakes: AtomicUsize::new(0),
            served: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
        });
        Ok(Server { listener, shared })
    }

    /// The address it listens on (the port chosen when bound to port 0).
    pub fn local_addr(&self) -> Result<SocketAddr> {
        Ok(self.listener.local_addr()?)
    }

    /// What stops it.
    pub fn stopper(&self) -> Result<Stopper> {
        Ok(Stopper { shared: self.shared.clone(), addr: self.local_addr()? })
    }

    /// Accepts connections until stopped; each runs on a thread of its own.
    pub fn run(&self) -> Result<()> {
        for conn in self.listener.incoming() {
            if self.shared.stop.load(Ordering::SeqCst) {
                break;
            }
            let stream = match conn {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("serve: accept failed: {e}");
                    std::thread::sleep(Duration::from_millis(50));
                    continue;
                }
            };
            let Some(guard) = Count::enter(&self.shared, Counter::Handshakes, MAX_HANDSHAKES) else {
                drop(stream); // too many half-open connections: refuse at the TCP level
                continue;
            };
            let shared = self.shared.clone();
            let spawned = std::thread::Builder::new().name("ltm-session".into()).spawn(move || {
                let peer = stream.peer_addr().map_or("?".into(), |a| a.to_string());
                if let Err(e) = connection(stream, &shared, guard) {
                    eprintln!("serve: {peer}: {e:#}");
                }
            });
            if let Err(e) = spawned {
                eprintln!("serve: cannot start a connection thread: {e}");
            }
        }
        Ok(())
    }
}

/// Which bounded count a [`Count`] holds a slot of.
#[derive(Debug, Clone, Copy)]
enum Counter {
    Handshakes,
    Sessions,
}

/// A slot of a bounded count, released on drop (also when its thread panics).
#[derive(Debug)]
struct Count {
    shared: Arc<Shared>,
    which: Counter,
}

impl Count {
    fn counter(shared: &Shared, which: Counter) -> &AtomicUsize {
        match which {
            Counter::Handshakes => &shared.handshakes,
            Counter::Sessions => &shared.sessions,
        }
    }

    fn enter(shared: &Arc<Shared>, which: Counter, max: usize) -> Option<Count> {
        let c = Count::counter(shared, which);
        c.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| (n < max).then_some(n + 1)).ok()?;
        Some(Count { shared: shared.clone(), which })
    }
}

impl Drop for Count {
    fn drop(&mut self) {
        Count::counter(&self.shared, self.which).fetch_sub(1, Ordering::SeqCst);
    }
}

/// A stream that first replays the bytes already read from it (the HTTP head).
#[derive(Debug)]
struct Replay<S> {
    head: Vec<u8>,
    at: usize,
    inner: S,
}

impl<S: Read> Read for Replay<S> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.at < self.head.len() {
            let n = buf.len().min(self.head.len() - self.at);
            buf[..n].copy_from_slice(&self.head[self.at..self.at + n]);
            self.at += n;
            if self.at == self.head.len() {
                self.head = Vec::new();
                self.at = 0;
            }
            return Ok(n);
        }
        self.inner.read(buf)
    }
}

impl<S: Write> Write for Replay<S> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.inner.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// Reads the HTTP request head (up to the blank line), at most [`MAX_HEAD`] bytes.
fn read_head(s: &mut TcpStream) -> Result<Vec<u8>> {
    let mut head = Vec::with_capacity(1024);
    let mut buf = [0u8; 1024];
    loop {
        let n = s.read(&mut buf).context("reading the request")?;
        anyhow::ensure!(n > 0, "closed before sending a request");
        head.extend_from_slice(&buf[..n]);
        if head.windows(4).any(|w| w == b"\r\n\r\n") {
            return Ok(head);
        }
        anyhow::ensure!(head.len() <= MAX_HEAD, "request head over {MAX_HEAD} bytes");
    }
}

fn http(s: &mut TcpStream, status: &str, body: &str) -> Result<()> {
    let r = format!(
        "HTTP/1.1 {status}\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    s.write_all(r.as_bytes())?;
    Ok(())
}

fn connection(mut stream: TcpStream, shared: &Arc<Shared>, handshake: Count) -> Result<()> {
    let limits = shared.limits;
    stream.set_read_timeout(Some(limits.idle))?;
    stream.set_write_timeout(Some(limits.idle))?;
    stream.set_nodelay(true)?;
    let head = read_head(&mut stream)?;
    let mut headers = [httparse::EMPTY_HEADER; 32];
    let mut req = httparse::Request::new(&mut headers);
    if req.parse(&head).is_err() {
        return http(&mut stream, "400 Bad Request", "not an HTTP request\n");
    }
    let upgrade = req.headers.iter().any(|h| h.name.eq_ignore_ascii_case("upgrade"));
    if !upgrade {
        return match req.path {
            Some("/healthz") => http(&mut stream, "200 OK", "OK\n"),
            _ => http(&mut stream, "404 Not Found", "GET /healthz, or a WebSocket\n"),
        };
    }
    let cfg =
        WebSocketConfig::default().max_message_size(Some(limits.max_message)).max_frame_size(Some(limits.max_message));
    let replay = Replay { head, at: 0, inner: stream };
    let mut ws = tungstenite::accept_with_config(replay, Some(cfg)).map_err(|e| anyhow::anyhow!("handshake: {e}"))?;
    drop(handshake);
    let Some(slot) = Count::enter(shared, Counter::Sessions, limits.max_sessions) else {
        let n = limits.max_sessions;
        let msg = format!("server busy: all {n} sessions in use (--max-sessions {n}); try again later");
        refuse(&mut ws, msg.clone(), CloseCode::Again, "server busy");
        anyhow::bail!("{msg}");
    };
    shared.served.fetch_add(1, Ordering::SeqCst);
    ws.send(Message::binary(shared.metadata.clone()))?;
    let session = match Session::new(shared.factory.clone(), shared.calib.clone()) {
        Ok(s) => s,
        Err(e) => {
            refuse(&mut ws, format!("server error: {e:#}"), CloseCode::Error, "server error");
            return Err(e);
        }
    };
    let served = serve(&mut ws, session, slot, limits);
    if served.is_err() {
        linger(&mut ws.get_mut().inner);
    }
    served
}

/// Closes a session before it serves: the reason as a text frame, a close frame, then
/// [`linger`]. Send errors are ignored: the client may already be gone, and the caller
/// reports the reason either way.
fn refuse(ws: &mut WebSocket<Replay<TcpStream>>, text: String, code: CloseCode, reason: &'static str) {
    let _ = ws.send(Message::text(text));
    let _ = ws.close(Some(CloseFrame { code, reason: reason.into() }));
    let _ = ws.flush();
    linger(&mut ws.get_mut().inner);
}

/// The server's half of a close it starts (a refused message, an idle client, an internal
/// error): its last frames are already sent; this shuts its write side and reads and drops
/// what the client is still sending, until the client closes or [`LINGER`] is over. Closing
/// a socket with unread bytes makes the kernel answer with a reset, which can reach the
/// client before those frames, so it would see "connection reset" instead of why.
fn linger(stream: &mut TcpStream) {
    let _ = stream.shutdown(Shutdown::Write);
    let deadline = Instant::now() + LINGER;
    let mut buf = vec![0u8; 64 << 10];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() || stream.set_read_timeout(Some(left)).is_err() {
            return;
        }
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => return,
            Ok(_) => {}
        }
    }
}

/// Serves calls until the client closes; the session and its slot are freed before the
/// close is answered, so a client that reconnects after its close finds the slot free.
fn serve<S: Read + Write>(ws: &mut WebSocket<S>, session: Session, slot: Count, limits: Limits) -> Result<()> {
    let mut session = session;
    loop {
        let msg = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => return Ok(()),
            Err(tungstenite::Error::Capacity(e)) => {
                let text = format!("message refused: {e} bytes (the limit is --max-message-mb)");
                let _ = ws.send(Message::text(text.clone()));
                let _ = ws.close(Some(CloseFrame { code: CloseCode::Size, reason: "message too big".into() }));
                let _ = ws.flush();
                anyhow::bail!("{text}");
            }
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) =>
            {
                let _ = ws.close(Some(CloseFrame { code: CloseCode::Away, reason: "idle".into() }));
                let _ = ws.flush();
                anyhow::bail!("idle for {} s, closed", limits.idle.as_secs());
            }
            Err(e) => return Err(e.into()),
        };
        let reply = match msg {
            Message::Binary(b) => match msgpack::decode(&b) {
                Ok(v) => match session.call(&v) {
                    Ok(r) => Message::binary(r),
                    Err(CallError::Bad(e)) => Message::text(e.0),
                    Err(CallError::Internal(e)) => {
                        let _ = ws.send(Message::text(format!("server error: {e:#}")));
                        let _ = ws.close(Some(CloseFrame { code: CloseCode::Error, reason: "server error".into() }));
                        return Err(e);
                    }
                },
                Err(e) => Message::text(e.to_string()),
            },
            Message::Text(_) => Message::text("expected binary msgpack frames (openpi_client.msgpack_numpy), got text"),
            Message::Close(_) => {
                drop(session);
                drop(slot);
                let _ = ws.flush(); // tungstenite queued the close reply
                return Ok(());
            }
            _ => continue, // ping / pong: tungstenite answers pings itself
        };
        ws.send(reply)?;
    }
}
