//! Announcing a session's subject on `P/subject` and waiting until genud computes with it.
//!
//! A publisher of a session (`genu replay TRIAL.toml`, `genu track --subject`) sends the
//! subject before its first frame and keeps the port open for as long as it runs: the
//! service keeps one sample of history, so a genud that starts later still learns who walks.
//! genud takes a new subject at a pause in the plates and then names its session in
//! `P/status`; [`announce`] waits for that, so the session's first frame is computed for its
//! subject, and says plainly when no genud answered or genud refused the subject.

use std::time::{Duration, Instant};

use genu_daemon::subject::{SubjectError, SubjectSettings};
use genu_schemas::clock::monotonic_ns;
use genu_schemas::ports::{IpcError, Outbox, Session};
use genu_schemas::{DaemonStatus, Subject};

/// How long to wait for a first status before deciding that no genud runs.
const FIRST_STATUS: Duration = Duration::from_millis(1500);
/// How long genud may take to start the session: it waits for the plates to pause, which a
/// publisher of another session could postpone.
const TAKE_UP: Duration = Duration::from_secs(10);

/// Why a subject could not be announced.
#[derive(Debug, thiserror::Error)]
pub enum AnnounceError {
    /// The settings do not fit the wire.
    #[error(transparent)]
    Subject(#[from] SubjectError),
    /// A port failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// genud counted the subject as refused; its log says why.
    #[error(
        "genud refused subject session {session_id:016x}: its log names the setting; fix the subject and start again"
    )]
    Refused {
        /// The refused session.
        session_id: u64,
    },
}

/// What genud did with the subject.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Uptake {
    /// genud's status names the session: every frame from now on is computed for it.
    InForce,
    /// No genud answered within 1.5 s; one that starts later takes the subject from history.
    NoDaemon,
    /// genud runs but did not start the session within 10 s (the plates never paused).
    NotYet,
}

/// A subject on `P/subject`, published for as long as this lives.
pub struct Announcement {
    _port: Outbox<Subject>,
    /// The session's id, as genud's status reports it.
    pub session_id: u64,
    /// What genud did with it.
    pub uptake: Uptake,
}

/// A session id no other session of this machine has: the clock and the process id.
pub fn new_session_id() -> u64 {
    let id = monotonic_ns() ^ (u64::from(std::process::id()) << 40);
    id.max(1)
}

/// Publishes `settings` as a new session's subject and waits for genud to take it up.
pub fn announce(
    session: &Session,
    settings: &SubjectSettings,
    origin: &str,
) -> Result<Announcement, AnnounceError> {
    let session_id = new_session_id();
    let subject = settings.to_wire(session_id, origin)?;
    // Subscribed before the subject goes out, so genud's answer cannot be missed.
    let status = session.inbox::<DaemonStatus>(4, 1)?;
    let port = session.outbox::<Subject>()?;
    port.send(subject)?;
    let uptake = await_uptake(session, &status, session_id)?;
    Ok(Announcement {
        _port: port,
        session_id,
        uptake,
    })
}

fn await_uptake(
    session: &Session,
    status: &genu_schemas::ports::Inbox<DaemonStatus>,
    session_id: u64,
) -> Result<Uptake, AnnounceError> {
    let Some(first) = status.next_within(session, FIRST_STATUS)? else {
        return Ok(Uptake::NoDaemon);
    };
    let refused_before = first.subjects_rejected;
    let deadline = Instant::now() + TAKE_UP;
    let mut latest = first;
    loop {
        if latest.subject_session_id == session_id {
            return Ok(Uptake::InForce);
        }
        if latest.subjects_rejected > refused_before {
            return Err(AnnounceError::Refused { session_id });
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(Uptake::NotYet);
        }
        match status.next_within(session, left)? {
            Some(s) => latest = s,
            None => return Ok(Uptake::NotYet),
        }
    }
}

/// One line for a person: what became of the subject.
pub fn uptake_line(a: &Announcement) -> String {
    match a.uptake {
        Uptake::InForce => format!(
            "genud computes session {:016x} for its subject",
            a.session_id
        ),
        Uptake::NoDaemon => format!(
            "no genud answered; the subject of session {:016x} stays on P/subject for one that starts",
            a.session_id
        ),
        Uptake::NotYet => format!(
            "genud has not started session {:016x} within {} s: its plates never paused for 0.5 s; frames go out with the subject before",
            a.session_id,
            TAKE_UP.as_secs()
        ),
    }
}
