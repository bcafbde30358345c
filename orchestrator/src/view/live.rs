//! The live view: the Foxglove SDK's WebSocket server (subprotocol `foxglove.sdk.v1`)
//! serving the chain to the Foxglove app while it runs (`run --live`), after an in-process
//! simulation (`simulate --live`) or from a finished run directory (`replay DIR --live`).
//!
//! A running chain is read from its run board by a thread of the orchestrator that maps
//! the board read-only in spirit (it only loads): the newest recorded frame that every
//! robot has completed, at most [`MAX_FPS`] times a second of wall clock. Robots do not
//! know it is there: the trajectory is the same with and without `--live`. A finished
//! recording streams at the pace of simulated time ([`LiveServer::stream`],
//! [`paced_frames`]).

use std::net::{SocketAddr, TcpListener, ToSocketAddrs};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::{Context, WebSocketServerHandle};
use wavechain_agent::board::Board;

use super::scene::{step_ns, Channels, SceneSpec};
use crate::record::Recording;
use crate::setup::Setup;

/// Waits up to `wait` for `subscribed()` to hold, then 300 ms more: a client that
/// subscribes topic by topic (the Foxglove app's panels, RViz beside a script) gets its
/// other subscriptions in before the first frame. `false` if interrupted (SIGINT) while
/// waiting: the stream is not started. The one rule of `--live`'s and `--ros2`'s streams.
pub fn wait_for_subscriber(wait: Duration, subscribed: impl Fn() -> bool) -> bool {
    let until = Instant::now() + wait;
    while !subscribed() && Instant::now() < until {
        if crate::signals::interrupted().is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    true
}

/// The default address of `--live` (loopback: nothing is exposed unless asked).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// At most this many frames a second of wall clock.
pub const MAX_FPS: f64 = 30.0;
/// How long a finished stream waits after its last frame before the caller may stop the
/// server (which drops the messages still queued for a client).
const DRAIN: Duration = Duration::from_secs(1);

#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("--live {addr}: not an address (HOST:PORT, e.g. {DEFAULT_ADDR})")]
    BadAddr { addr: String },
    #[error("--live {addr}: cannot listen there: {source} (is another live view or program using the port? pick another with --live HOST:PORT)")]
    InUse { addr: String, source: std::io::Error },
    #[error("--live {addr}: the WebSocket server did not start: {source}")]
    Start { addr: String, source: foxglove::FoxgloveError },
}

/// A started live server and its channels.
pub struct LiveServer {
    handle: Option<WebSocketServerHandle>,
    channels: Channels,
    addr: SocketAddr,
    _ctx: Arc<Context>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer").field("addr", &self.addr).finish()
    }
}

impl LiveServer {
    /// Listen on `addr` (`HOST:PORT`; port 0 picks a free one). Prints the address.
    pub fn start(addr: &str) -> Result<LiveServer, LiveError> {
        let sock: SocketAddr = addr
            .to_socket_addrs()
            .ok()
            .and_then(|mut a| a.next())
            .ok_or_else(|| LiveError::BadAddr { addr: addr.to_string() })?;
        if sock.port() != 0 {
            // A clear error for a port in use (the SDK's own is less direct).
            drop(TcpListener::bind(sock).map_err(|source| LiveError::InUse { addr: addr.to_string(), source })?);
        }
        let ctx = Context::new();
        let channels = Channels::new(&ctx).map_err(|source| LiveError::Start { addr: addr.to_string(), source })?;
        let handle = ctx
            .websocket_server()
            .name("wavechain")
            .bind(sock.ip().to_string(), sock.port())
            .start_blocking()
            .map_err(|source| LiveError::Start { addr: addr.to_string(), source })?;
        let addr = SocketAddr::new(sock.ip(), handle.port());
        // Tests and users read this line to find the port.
        eprintln!("live view: ws://{addr} (Foxglove: Open connection > Foxglove WebSocket)");
        Ok(LiveServer { handle: Some(handle), channels, addr, _ctx: ctx })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Publish one frame (all robots' positions in agent order).
    pub fn publish(&self, spec: &SceneSpec, setup: &Setup, step: u64, positions: &[[f64; 3]]) {
        self.channels.log_frame(spec, setup, step, positions, None);
    }

    /// Stream a finished recording at the pace of simulated time, after waiting up to
    /// `wait` for a client to subscribe to a channel. The frames sent are
    /// [`paced_frames`]: every recorded frame when they are 1/[`MAX_FPS`] s of simulated
    /// time apart or more, otherwise the first of each 1/[`MAX_FPS`] s of simulated time;
    /// the last frame always. Each goes out at its simulated time from the start, and
    /// never sooner than 1/[`MAX_FPS`] s of wall clock after the one before (a slow
    /// machine makes the stream late, not faster).
    pub fn stream(&self, setup: &Setup, rec: &Recording, wait: Duration) {
        let subscribed =
            || self.channels.chain.has_sinks() || self.channels.error.has_sinks() || self.channels.plan.has_sinks();
        if !wait_for_subscriber(wait, subscribed) {
            return;
        }
        let spec = SceneSpec::new(setup);
        let n = rec.n_agents;
        let done = pace(setup, rec, MAX_FPS, &mut |f| {
            self.channels.log_frame(&spec, setup, rec.steps[f], &rec.positions[f * n..(f + 1) * n], rec.leaders.get(f));
        });
        if !done {
            return;
        }
        // Logging only queues a message for each client; the SDK drops what is still
        // queued when the server stops, so the last frames get time to go out.
        std::thread::sleep(DRAIN);
    }

    /// Close the listening socket and the connections.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(h) = self.handle.take() {
            h.stop().wait_blocking();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Publish a running chain from its board until `stop` is set (then the last complete
/// frame once more). Reads only: the newest recorded frame that every robot has
/// completed, of the robots drawn (at most `scene::MAX_SHOWN`).
pub fn watch_board(server: &LiveServer, setup: &Setup, board_path: &Path, stop: &AtomicBool) {
    let spec = SceneSpec::live(setup);
    read_board(setup, board_path, stop, &spec.shown, MAX_FPS, &mut |step, positions| {
        server.publish(&spec, setup, step, positions)
    });
}

/// Hand a running chain's frames to `publish` until `stop` is set (then the last
/// complete frame once more): the newest recorded frame that every robot has completed,
/// at most `fps` times a second of wall clock, as `(step, positions in agent order)`
/// with the robots `read` filled in (the others NaN). The live view and the ROS 2 node
/// both watch a run so; the robots do not know it.
pub fn read_board(
    setup: &Setup,
    board_path: &Path,
    stop: &AtomicBool,
    read: &[usize],
    fps: f64,
    publish: &mut dyn FnMut(u64, &[[f64; 3]]),
) {
    let board = match Board::open(board_path) {
        Ok(b) => b,
        Err(e) => {
            tracing::warn!("watching the run: cannot map the run board {}: {e}", board_path.display());
            return;
        }
    };
    let steps = setup.recorded_steps();
    let n = setup.n_agents;
    let mut sent: Option<usize> = None;
    // The board hands out a robot's whole recording: bound the copying to ~50 MB/s.
    let bytes = (read.len() * steps.len() * 24) as f64;
    let period = Duration::from_secs_f64((1.0 / fps).max(bytes / 50e6));
    let mut positions = vec![[f64::NAN; 3]; n];
    loop {
        let stopping = stop.load(Ordering::Acquire);
        // Robots lost under hold/bridge stop progressing: they do not hold the view back.
        let done = (0..n)
            .filter(|&j| board.slot(j).lost_after.load(Ordering::Acquire) == 0)
            .map(|j| board.slot(j).progress.load(Ordering::Acquire))
            .min()
            .unwrap_or(0);
        let complete = steps.iter().take_while(|&&k| k < done).count();
        if complete > 0 && sent != Some(complete - 1) {
            let f = complete - 1;
            for &j in read {
                // A lost robot: its last recorded frame.
                let rec = board.records(j);
                let have = steps.iter().take_while(|&&k| k < board.slot(j).progress.load(Ordering::Acquire)).count();
                positions[j] = rec[f.min(have.saturating_sub(1))];
            }
            publish(steps[f], &positions);
            sent = Some(f);
        }
        if stopping {
            return;
        }
        std::thread::sleep(period);
    }
}

/// Hand a finished recording's frames to `publish` (by frame index) at the pace of
/// simulated time: the frames [`paced_frames_at`] `fps` picks, each at its simulated
/// time from the start and never sooner than 1/`fps` s of wall clock after the one
/// before (a slow machine makes the stream late, not faster). Returns false when
/// interrupted (SIGINT/SIGTERM) before the end.
pub fn pace(setup: &Setup, rec: &Recording, fps: f64, publish: &mut dyn FnMut(usize)) -> bool {
    let times: Vec<f64> = rec.steps.iter().map(|&k| setup.t_of(k)).collect();
    let min_gap = Duration::from_secs_f64(1.0 / fps);
    let start = Instant::now();
    let mut last_sent: Option<Instant> = None;
    for f in paced_frames_at(&times, fps) {
        let due = start + Duration::from_secs_f64(times[f].max(0.0));
        let due = last_sent.map_or(due, |t| due.max(t + min_gap));
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        if crate::signals::interrupted().is_some() {
            return false;
        }
        publish(f);
        last_sent = Some(Instant::now());
    }
    true
}

/// The frames a finished recording streams, by their simulated times (seconds, in
/// order): the first frame of each 1/[`MAX_FPS`] s slot of simulated time
/// (`floor(t * MAX_FPS)`), so at least one frame per 1/[`MAX_FPS`] s of simulated time
/// wherever the recording has one and at most [`MAX_FPS`] a simulated second, and the
/// last frame always.
pub fn paced_frames(times: &[f64]) -> Vec<usize> {
    paced_frames_at(times, MAX_FPS)
}

/// [`paced_frames`] at `fps` frames a second of simulated time.
pub fn paced_frames_at(times: &[f64], fps: f64) -> Vec<usize> {
    let slot = |t: f64| (t * fps).floor();
    let mut frames = Vec::new();
    for (f, &t) in times.iter().enumerate() {
        let first_of_slot = f == 0 || slot(t) > slot(times[f - 1]);
        if first_of_slot || f + 1 == times.len() {
            frames.push(f);
        }
    }
    frames
}

/// Simulated time of a step in nanoseconds (re-exported for the tests' matching).
pub fn t_ns(setup: &Setup, step: u64) -> u64 {
    step_ns(setup, step)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_frames_stream_one_per_slot_and_the_last() {
        // 595 frames 1/180 s apart: 3.3 s of simulated time.
        let times: Vec<f64> = (0..595).map(|f| f as f64 / 180.0).collect();
        let sent = paced_frames(&times);
        assert_eq!(sent.first(), Some(&0));
        assert_eq!(sent.last(), Some(&594));
        assert!(sent.windows(2).all(|w| w[0] < w[1]));
        // Every slot of 1/30 s holding a frame holds a sent one, and only one (but the last).
        let slot = |f: usize| (times[f] * MAX_FPS).floor() as i64;
        for f in 0..times.len() {
            assert!(sent.iter().any(|&g| slot(g) == slot(f)), "slot of frame {f} has no sent frame");
        }
        let body = &sent[..sent.len() - 1];
        assert!(body.windows(2).all(|w| slot(w[0]) < slot(w[1])));
        // One frame a slot from slot 0 to the last frame's (which may be its slot's first).
        let slots: std::collections::BTreeSet<i64> = sent.iter().map(|&f| slot(f)).collect();
        assert_eq!(slots.len(), slot(594) as usize + 1);
        assert!(sent.len() - slots.len() <= 1, "only the last frame may share its slot");
    }

    #[test]
    fn sparse_frames_all_stream() {
        let times: Vec<f64> = (0..40).map(|f| f as f64 * 0.05).collect();
        assert_eq!(paced_frames(&times), (0..40).collect::<Vec<_>>());
        assert_eq!(paced_frames(&[0.0]), vec![0]);
        assert!(paced_frames(&[]).is_empty());
    }
}
