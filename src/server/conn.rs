//! HTTP/1.1 connections with deadlines and a cap ([`HttpLimits`]): what `axum::serve`
//! does not do (it runs without a timer, so a silent, half-sent or kept-alive connection
//! stays open for ever and holds a shutdown).
//!
//! Each connection is in one phase, and each phase but a request in progress has a deadline:
//!
//! | phase | closed when |
//! |---|---|
//! | accepted, no request yet | its head is not complete `header_read_timeout` after the accept |
//! | kept alive after a response | no byte of a next request for `idle_timeout` |
//! | a head arriving | it is not complete `header_read_timeout` after its first byte |
//! | a request in progress | never by the watchdog (an event stream lasts); its body must be complete `body_read_timeout` after the head, else the handler gets [`BodyTimeout`] (408) |
//!
//! The [`Registry`] holds at most `max_connections`; at the cap a new connection closes the
//! longest-idle one (silent, kept alive or with a half-sent head), else the one whose request
//! body has been arriving longest (a stalled upload), and with neither it is answered 503 and
//! closed: a handler at work or an event stream is never closed for another connection. On shutdown every connection without a request in progress closes at once,
//! the others finish their request (no keep-alive), and the caller closes what is left after
//! `shutdown_grace`.

use crate::service::HttpLimits;
use crate::service::http_limits::BodyTimeout;
use axum::body::Body;
use hyper::body::{Body as HttpBody, Frame, Incoming, SizeHint};
use hyper_util::rt::{TokioIo, TokioTimer};
use std::collections::HashMap;
use std::convert::Infallible;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::TcpStream;
use tokio::sync::{Notify, Semaphore};
use tokio::time::{Instant, Sleep};
use tokio_util::sync::CancellationToken;
use tower::ServiceExt;

/// How often the cap's and the refusals' warnings are logged at most.
const WARN_EVERY: Duration = Duration::from_secs(10);
/// Refusals (503 at the cap) in progress at most, and how long each may take.
pub const REFUSING: usize = 32;
const REFUSE_LINGER: Duration = Duration::from_secs(1);
/// What a connection over the cap gets when no connection is idle.
const REFUSED: &[u8] = b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\nconnection: close\r\nretry-after: 1\r\ncontent-length: 77\r\n\r\n{\"error\":\"too many connections (http.max_connections), all busy: try again\"}\n";

/// Where a connection is (see the module's table).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// No byte of a request yet; `first`: none has been served on it.
    Waiting { since: Instant, first: bool },
    /// A head arriving since its first byte.
    Head { since: Instant },
    /// A request whose body has been arriving since its head.
    Body { since: Instant },
    /// A request in progress (its body complete or not read, to the end of its response).
    Request,
}

/// One connection's phase, shared by its reader, its service and its watchdog.
#[derive(Debug)]
pub struct ConnState {
    phase: Mutex<Phase>,
    changed: Notify,
    /// Closed for a newer connection at the cap.
    evict: CancellationToken,
}

impl ConnState {
    fn new(now: Instant) -> Self {
        ConnState {
            phase: Mutex::new(Phase::Waiting { since: now, first: true }),
            changed: Notify::new(),
            evict: CancellationToken::new(),
        }
    }

    fn phase(&self) -> Phase {
        *self.phase.lock().expect("connection phase")
    }

    fn set(&self, p: Phase) {
        *self.phase.lock().expect("connection phase") = p;
        self.changed.notify_one();
    }

    /// Bytes arrived: a waiting connection starts a head.
    fn on_bytes(&self) {
        let mut p = self.phase.lock().expect("connection phase");
        if matches!(*p, Phase::Waiting { .. }) {
            *p = Phase::Head { since: Instant::now() };
            drop(p);
            self.changed.notify_one();
        }
    }

    /// When the watchdog closes it in its present phase, and why; `None` in a request.
    fn deadline(&self, limits: &HttpLimits) -> Option<(Instant, &'static str)> {
        match self.phase() {
            Phase::Waiting { since, first: true } => Some((since + limits.header_read_timeout, "no request head")),
            Phase::Waiting { since, first: false } => Some((since + limits.idle_timeout, "idle")),
            Phase::Head { since } => Some((since + limits.header_read_timeout, "request head incomplete")),
            // The body's own deadline is the handler's (a 408 from it).
            Phase::Body { .. } | Phase::Request => None,
        }
    }

    /// Idle since when (for the cap's choice), `None` with a request in progress.
    fn idle_since(&self) -> Option<Instant> {
        match self.phase() {
            Phase::Waiting { since, .. } | Phase::Head { since } => Some(since),
            Phase::Body { .. } | Phase::Request => None,
        }
    }

    /// Which the cap closes first: the longest idle, then the longest stalled upload.
    fn eviction_rank(&self) -> Option<(u8, Instant)> {
        match self.phase() {
            Phase::Waiting { since, .. } | Phase::Head { since } => Some((0, since)),
            Phase::Body { since } => Some((1, since)),
            Phase::Request => None,
        }
    }

    /// The body has come (or is not there): the request is the handler's.
    fn body_done(&self) {
        let mut p = self.phase.lock().expect("connection phase");
        if matches!(*p, Phase::Body { .. }) {
            *p = Phase::Request;
        }
    }
}

/// The connections held, at most `max_connections`.
#[derive(Debug)]
pub struct Registry {
    max: usize,
    inner: Mutex<Inner>,
}

#[derive(Debug, Default)]
struct Inner {
    next: u64,
    conns: HashMap<u64, Arc<ConnState>>,
    evicted: u64,
    refused: u64,
    warned: Option<Instant>,
}

impl Inner {
    /// Whether a warning about the cap may be logged now (at most one every
    /// [`WARN_EVERY`]); if so, it counts as logged.
    fn warning_due(&mut self, now: Instant) -> bool {
        let due = self.warned.is_none_or(|w| now - w >= WARN_EVERY);
        if due {
            self.warned = Some(now);
        }
        due
    }
}

/// A connection's place in the [`Registry`]; leaving drops it.
pub struct Slot {
    id: u64,
    registry: Arc<Registry>,
    pub state: Arc<ConnState>,
}

impl Drop for Slot {
    fn drop(&mut self) {
        self.registry.inner.lock().expect("connection registry").conns.remove(&self.id);
    }
}

impl Registry {
    pub fn new(max: usize) -> Arc<Self> {
        Arc::new(Registry { max: max.max(1), inner: Mutex::new(Inner::default()) })
    }

    /// Connections held now.
    pub fn len(&self) -> usize {
        self.inner.lock().expect("connection registry").conns.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A slot for a new connection: at the cap the longest-idle connection is closed for
    /// it; `None` when every one has a request in progress.
    pub fn admit(self: &Arc<Self>) -> Option<Slot> {
        let now = Instant::now();
        let mut g = self.inner.lock().expect("connection registry");
        if g.conns.len() >= self.max {
            let oldest = g.conns.iter().filter_map(|(id, c)| Some((c.eviction_rank()?, *id))).min().map(|(_, id)| id);
            let Some(id) = oldest else {
                g.refused += 1;
                if g.warning_due(now) {
                    tracing::warn!(
                        "http: {} connections (http.max_connections), each with a request at work: new ones get 503 ({} so far)",
                        self.max,
                        g.refused
                    );
                }
                return None;
            };
            if let Some(c) = g.conns.remove(&id) {
                c.evict.cancel();
            }
            g.evicted += 1;
            if g.warning_due(now) {
                tracing::warn!(
                    "http: {} connections (http.max_connections): closing the longest-idle ones for new ones ({} so far)",
                    self.max,
                    g.evicted
                );
            }
        }
        g.next += 1;
        let id = g.next;
        let state = Arc::new(ConnState::new(now));
        g.conns.insert(id, state.clone());
        Some(Slot { id, registry: self.clone(), state })
    }
}

/// Answer a connection over the cap 503 and close it: the answer, then what the client
/// sent is read and dropped for at most `REFUSE_LINGER` (closing with unread data would
/// reset the connection and lose the answer). At most [`REFUSING`] at once, so refusals too
/// stay within the descriptors kept beside the cap; beyond that the connection is closed
/// at once.
pub fn refuse(stream: TcpStream, refusing: &Arc<Semaphore>) {
    let Ok(permit) = refusing.clone().try_acquire_owned() else { return };
    tokio::spawn(async move {
        let _permit = permit;
        let mut s = stream;
        let _ = tokio::time::timeout(REFUSE_LINGER, async {
            s.write_all(REFUSED).await?;
            s.shutdown().await?;
            let mut buf = [0u8; 1024];
            while s.read(&mut buf).await? > 0 {}
            Ok::<_, std::io::Error>(())
        })
        .await;
    });
}

/// The refusals in progress at most (see [`refuse`]).
pub fn refusals() -> Arc<Semaphore> {
    Arc::new(Semaphore::new(REFUSING))
}

/// The socket, telling its [`ConnState`] when bytes arrive.
struct Tracked {
    io: TcpStream,
    state: Arc<ConnState>,
}

impl AsyncRead for Tracked {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.io).poll_read(cx, buf);
        if matches!(r, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.state.on_bytes();
        }
        r
    }
}

impl AsyncWrite for Tracked {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.io).poll_write(cx, buf)
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }
    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.io).poll_write_vectored(cx, bufs)
    }
    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

/// A request body that must be complete by a deadline, else [`BodyTimeout`].
struct TimedBody {
    inner: Incoming,
    sleep: Pin<Box<Sleep>>,
    limit: Duration,
    state: Arc<ConnState>,
}

impl HttpBody for TimedBody {
    type Data = hyper::body::Bytes;
    type Error = Box<dyn std::error::Error + Send + Sync>;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Self::Data>, Self::Error>>> {
        if let Poll::Ready(r) = Pin::new(&mut self.inner).poll_frame(cx) {
            if r.is_none() || self.inner.is_end_stream() {
                self.state.body_done();
            }
            return Poll::Ready(r.map(|f| f.map_err(Into::into)));
        }
        if self.sleep.as_mut().poll(cx).is_ready() {
            return Poll::Ready(Some(Err(Box::new(BodyTimeout(self.limit)))));
        }
        Poll::Pending
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

/// A response body that ends its connection's request when it is done (dropped).
struct RequestDone(Arc<ConnState>);

impl Drop for RequestDone {
    fn drop(&mut self) {
        self.0.set(Phase::Waiting { since: Instant::now(), first: false });
    }
}

struct DoneBody {
    inner: Body,
    _done: RequestDone,
}

impl HttpBody for DoneBody {
    type Data = hyper::body::Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Self::Data>, Self::Error>>> {
        Pin::new(&mut self.inner).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

/// Serve one connection with `app` until it ends, its deadline passes, it is evicted,
/// or `kill` is cancelled; from `shutdown` on, without keep-alive (and closed at once
/// with no request in progress).
pub async fn serve(
    stream: TcpStream,
    slot: Slot,
    app: axum::Router,
    limits: HttpLimits,
    shutdown: CancellationToken,
    kill: CancellationToken,
) {
    let state = slot.state.clone();
    let svc_state = state.clone();
    let svc = hyper::service::service_fn(move |req: hyper::Request<Incoming>| {
        let phase = if req.body().is_end_stream() { Phase::Request } else { Phase::Body { since: Instant::now() } };
        svc_state.set(phase);
        let done = RequestDone(svc_state.clone());
        let limit = limits.body_read_timeout;
        let state = svc_state.clone();
        let req =
            req.map(|inner| Body::new(TimedBody { inner, sleep: Box::pin(tokio::time::sleep(limit)), limit, state }));
        let app = app.clone();
        async move {
            let resp = app.oneshot(req).await.unwrap_or_else(|e: Infallible| match e {});
            Ok::<_, Infallible>(resp.map(|inner| Body::new(DoneBody { inner, _done: done })))
        }
    });
    let io = TokioIo::new(Tracked { io: stream, state: state.clone() });
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder.timer(TokioTimer::new()).header_read_timeout(None);
    let conn = builder.serve_connection(io, svc);
    tokio::pin!(conn);
    let mut stopping = false;
    loop {
        let deadline = state.deadline(&limits);
        let at = deadline.map_or_else(|| Instant::now() + Duration::from_secs(3600), |d| d.0);
        tokio::select! {
            r = conn.as_mut() => {
                if let Err(e) = r {
                    tracing::debug!("http connection: {e}");
                }
                break;
            }
            _ = state.changed.notified() => {}
            _ = tokio::time::sleep_until(at), if deadline.is_some() => {
                // The phase may have changed since `deadline` was read: only its own deadline counts.
                if let Some((d, why)) = state.deadline(&limits)
                    && d <= Instant::now()
                {
                    tracing::debug!("http connection closed: {why} within its deadline");
                    break;
                }
            }
            _ = state.evict.cancelled() => break,
            _ = kill.cancelled() => break,
            _ = shutdown.cancelled(), if !stopping => {
                stopping = true;
                if state.idle_since().is_some() {
                    break;
                }
                conn.as_mut().graceful_shutdown();
            }
        }
        if stopping && state.idle_since().is_some() {
            break;
        }
    }
    drop(slot);
}
