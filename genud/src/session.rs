//! Sessions: a subject on `P/subject` becomes a pipeline built for it, handed from the
//! housekeeping thread (which may allocate) to the hot thread (which may not), and swapped in
//! at a session boundary: when no plate frame has come for [`SESSION_GAP`].
//!
//! Why a pause: a subject changes between people, never within a stance, and a pipeline
//! swapped while plates flow would cut a stance in two. A publisher that wants its frames
//! computed for its subject waits until genud's status names the subject's session, which
//! genud publishes as soon as it swaps.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use genu_daemon::pipeline::Pipeline;

/// How long the plates must be quiet before a new session's subject takes over.
pub const SESSION_GAP: Duration = Duration::from_millis(500);

/// A pipeline built for a session's subject, ready to be swapped in.
pub struct NextSession {
    /// Built with every buffer it will use, as at start-up.
    pub pipeline: Pipeline,
    /// The subject's `session_id`.
    pub session_id: u64,
}

/// One slot for the next session: the builder offers, the hot thread takes. A newer offer
/// replaces an older one that was not taken yet.
#[derive(Default)]
pub struct SessionSlot {
    pending: AtomicBool,
    next: Mutex<Option<Box<NextSession>>>,
}

impl SessionSlot {
    /// Puts `next` in the slot; returns the offer it replaced, for the caller to drop.
    pub fn offer(&self, next: Box<NextSession>) -> Option<Box<NextSession>> {
        let mut slot = self.next.lock().unwrap_or_else(|p| p.into_inner());
        let replaced = slot.replace(next);
        self.pending.store(true, Ordering::Release);
        replaced
    }

    /// True while an offer waits: one atomic load, for the hot loop to look at every wake-up.
    pub fn is_pending(&self) -> bool {
        self.pending.load(Ordering::Acquire)
    }

    /// Takes the offer, if any. Never blocks: a builder holding the lock means try again at
    /// the next wake-up.
    pub fn take(&self) -> Option<Box<NextSession>> {
        let mut slot = self.next.try_lock().ok()?;
        let next = slot.take();
        self.pending.store(false, Ordering::Release);
        next
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use genu_daemon::config::Config;

    fn next(id: u64) -> Box<NextSession> {
        Box::new(NextSession {
            pipeline: Pipeline::new(&Config::default()).unwrap(),
            session_id: id,
        })
    }

    #[test]
    fn the_newest_offer_wins_and_is_taken_once() {
        let slot = SessionSlot::default();
        assert!(!slot.is_pending() && slot.take().is_none());
        assert!(slot.offer(next(1)).is_none());
        let replaced = slot.offer(next(2)).unwrap();
        assert_eq!(replaced.session_id, 1);
        assert!(slot.is_pending());
        assert_eq!(slot.take().unwrap().session_id, 2);
        assert!(!slot.is_pending() && slot.take().is_none());
    }
}
