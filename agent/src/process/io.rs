//! What a robot process touches besides the kernel: its board slot (through its
//! writer), the board's shared words, its transport port, and bounded waits that re-check
//! the stop word and the parent after every slice.

use std::sync::atomic::Ordering;
use std::time::Duration;

use super::{RobotArgs, RobotEnd, RobotError};
use crate::board::{Board, Header, Slot, SlotWriter};
use crate::robot::Counters;
use crate::transport::{Domain, Port, TransportError};

pub struct Io<'a> {
    pub board: &'a Board,
    pub me: &'a SlotWriter<'a>,
    pub port: Port,
    pub j: usize,
    pub n: usize,
    pub run_id: u64,
    slice: Duration,
    parent: u64,
    timeouts: u64,
    // Keeps the transport's node alive as long as the port.
    _domain: Domain,
}

/// Whether our parent is still the orchestrator that made the board.
pub fn parent_is(pid: u64) -> bool {
    !crate::orphan::orphaned(pid)
}

/// Waits, slice by slice, until the orchestrator has created this robot's services and
/// its neighbours' ([`SlotWriter::wait_services`]): it spawns every robot first, so that
/// no robot inherits (and closes again at exec) its descriptors of thousands of services.
/// Ends early if the run stops or the parent is gone; the orchestrator's start-up
/// deadline bounds the whole wait.
pub fn wait_for_services(board: &Board, me: &SlotWriter) -> Result<Option<RobotEnd>, RobotError> {
    let h = board.header();
    let slice = Duration::from_millis(h.wait_slice_ms.max(1));
    while !me.wait_services(slice) {
        if let Some(end) = ended(board, h.orchestrator_pid)? {
            return Ok(Some(end));
        }
    }
    Ok(None)
}

/// End if the run stopped or the parent is gone: what every wait slice checks.
fn ended(board: &Board, parent: u64) -> Result<Option<RobotEnd>, RobotError> {
    if board.stop_requested() {
        return Ok(Some(RobotEnd::Stopped));
    }
    if !parent_is(parent) {
        return Err(RobotError::Orphaned(parent));
    }
    Ok(None)
}

impl<'a> Io<'a> {
    pub fn open(board: &'a Board, me: &'a SlotWriter<'a>, args: &RobotArgs) -> Result<Io<'a>, RobotError> {
        let h = board.header();
        let n = board.n_agents();
        let domain = Domain::new(&args.domain)?;
        let port = Port::open(&domain, args.index, n)?;
        Ok(Io {
            board,
            me,
            port,
            j: args.index,
            n,
            run_id: h.run_id,
            slice: Duration::from_millis(h.wait_slice_ms.max(1)),
            parent: h.orchestrator_pid,
            timeouts: 0,
            _domain: domain,
        })
    }

    pub fn header(&self) -> &'a Header {
        self.board.header()
    }

    pub fn slot(&self) -> &'a Slot {
        self.board.slot(self.j)
    }

    /// The length of one wait slice.
    pub fn slice(&self) -> Duration {
        self.slice
    }

    /// A wait slice ran out: count it, and end if the run stopped or the parent is gone.
    pub fn check_alive(&mut self) -> Result<Option<RobotEnd>, RobotError> {
        self.timeouts += 1;
        self.slot().wait_timeouts.store(self.timeouts, Ordering::Relaxed);
        self.alive()
    }

    /// End if the run stopped or the parent is gone (nothing counted).
    fn alive(&self) -> Result<Option<RobotEnd>, RobotError> {
        ended(self.board, self.parent)
    }

    /// One wait of up to `max` on the port: `Some(true)` woken, `Some(false)` ran out,
    /// `None` a signal interrupted it (SIGCONT: the parent-death signal, whose handler
    /// raised the stop word, or the end of a `freeze` fault; see `crate::orphan`).
    pub fn wait_once(&mut self, max: Duration) -> Result<Option<bool>, RobotError> {
        match self.port.wait(max) {
            Ok(woken) => Ok(Some(woken)),
            Err(TransportError::Interrupted { .. }) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }

    /// Wait up to `max` for a wake event; if none came, [`Io::check_alive`]; if a signal
    /// interrupted it, the same checks, not counted.
    pub fn wait(&mut self, max: Duration) -> Result<Option<RobotEnd>, RobotError> {
        match self.wait_once(max)? {
            Some(true) => Ok(None),
            Some(false) => self.check_alive(),
            None => self.alive(),
        }
    }

    /// [`Io::wait`] for a wait that is expected to run out (for the release, through a
    /// pause, lingering at the end of a run): not counted as a timed-out wait.
    pub fn wait_uncounted(&mut self, max: Duration) -> Result<Option<RobotEnd>, RobotError> {
        match self.wait_once(max)? {
            Some(true) => Ok(None),
            Some(false) | None => self.alive(),
        }
    }

    /// Mirror the kernel's counters on the board (the supervisor reads them live).
    pub fn write_counters(&self, c: Counters) {
        let s = self.slot();
        s.rejected.store(c.rejected, Ordering::Relaxed);
        s.stale.store(c.stale, Ordering::Relaxed);
        s.dropped.store(c.dropped, Ordering::Relaxed);
    }
}
