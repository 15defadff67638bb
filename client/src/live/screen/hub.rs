//! Hands each view from the IPC thread to every browser's connection thread, one bounded
//! crossbeam channel per browser.
//!
//! The IPC thread must never wait for a browser: a full channel (a slow or stalled browser)
//! loses its oldest view, never blocks [`Hub::publish`]. Views are whole pictures, so a
//! browser that lost some draws the right one from the next. A browser that has gone is
//! forgotten at the next publish.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TrySendError};

/// Views queued per browser. Two would do for whole pictures; a few more absorb a browser's
/// hiccup without losing a step's view.
pub const VIEWS_PER_BROWSER: usize = 8;

/// One view, serialised once for every browser.
pub type Update = Arc<str>;

struct Browser {
    to_browser: Sender<Update>,
    /// The same channel's receiving end, to take the oldest view out when it is full.
    oldest: Receiver<Update>,
    gone: Arc<AtomicBool>,
}

/// Every connected browser's channel.
#[derive(Default)]
pub struct Hub {
    browsers: Mutex<Vec<Browser>>,
    latest: Mutex<Option<Update>>,
    dropped: AtomicU64,
}

/// A browser's end: the views for it, oldest first.
pub struct Subscription {
    views: Receiver<Update>,
    gone: Arc<AtomicBool>,
}

impl Subscription {
    /// The next view, or `None` after `timeout` without one (or if the hub is gone).
    pub fn next(&self, timeout: Duration) -> Option<Update> {
        self.views.recv_timeout(timeout).ok()
    }
}

impl Drop for Subscription {
    fn drop(&mut self) {
        self.gone.store(true, Ordering::Release);
    }
}

impl Hub {
    /// A new browser's subscription, starting with the latest view so it draws at once.
    pub fn subscribe(&self) -> Subscription {
        let (to_browser, views) = crossbeam_channel::bounded(VIEWS_PER_BROWSER);
        let latest = self
            .latest
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone();
        if let Some(view) = latest {
            // The channel is new and empty: this cannot be full.
            let _ = to_browser.try_send(view);
        }
        let gone = Arc::new(AtomicBool::new(false));
        self.browsers
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(Browser {
                to_browser,
                oldest: views.clone(),
                gone: Arc::clone(&gone),
            });
        Subscription { views, gone }
    }

    /// Sends a view to every browser without waiting for any.
    pub fn publish(&self, view: Update) {
        *self.latest.lock().unwrap_or_else(PoisonError::into_inner) = Some(Arc::clone(&view));
        let mut browsers = self.browsers.lock().unwrap_or_else(PoisonError::into_inner);
        browsers.retain(|b| !b.gone.load(Ordering::Acquire));
        for b in browsers.iter() {
            let mut view = Arc::clone(&view);
            // At most one retry: after taking one view out there is room, unless the
            // browser's thread took one meanwhile, which also makes room.
            for _ in 0..2 {
                match b.to_browser.try_send(view) {
                    Ok(()) => break,
                    Err(TrySendError::Full(v)) => {
                        if b.oldest.try_recv().is_ok() {
                            self.dropped.fetch_add(1, Ordering::Relaxed);
                        }
                        view = v;
                    }
                    // Unreachable while `oldest` lives; nothing to do if it were.
                    Err(TrySendError::Disconnected(_)) => break,
                }
            }
        }
    }

    /// The latest view published, if any.
    pub fn latest(&self) -> Option<Update> {
        self.latest
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Browsers connected now (as of the last publish).
    pub fn browsers(&self) -> usize {
        self.browsers
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .filter(|b| !b.gone.load(Ordering::Acquire))
            .count()
    }

    /// Views taken out of full channels so far, over all browsers.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn view(n: u32) -> Update {
        Arc::from(n.to_string())
    }

    const NOW: Duration = Duration::ZERO;

    #[test]
    fn a_new_browser_starts_from_the_latest_view() {
        let hub = Hub::default();
        hub.publish(view(1));
        hub.publish(view(2));
        let s = hub.subscribe();
        assert_eq!(s.next(NOW).as_deref(), Some("2"));
        assert!(s.next(NOW).is_none());
        hub.publish(view(3));
        assert_eq!(s.next(NOW).as_deref(), Some("3"));
    }

    #[test]
    fn a_stalled_browser_keeps_the_newest_views_and_never_blocks_the_others() {
        let hub = Hub::default();
        let stalled = hub.subscribe();
        let reading = hub.subscribe();
        for n in 0..1000 {
            hub.publish(view(n));
            assert_eq!(reading.next(NOW).as_deref(), Some(n.to_string().as_str()));
        }
        let kept: Vec<String> = std::iter::from_fn(|| stalled.next(NOW))
            .map(|u| u.to_string())
            .collect();
        let expected: Vec<String> = (1000 - VIEWS_PER_BROWSER as u32..1000)
            .map(|n| n.to_string())
            .collect();
        assert_eq!(kept, expected, "the oldest views were dropped, in order");
        assert_eq!(hub.dropped(), 1000 - VIEWS_PER_BROWSER as u64);
    }

    #[test]
    fn a_browser_that_left_is_forgotten() {
        let hub = Hub::default();
        let a = hub.subscribe();
        let _b = hub.subscribe();
        assert_eq!(hub.browsers(), 2);
        drop(a);
        hub.publish(view(1));
        assert_eq!(hub.browsers(), 1);
        assert_eq!(hub.browsers.lock().unwrap().len(), 1);
    }

    #[test]
    fn publishing_from_one_thread_while_browsers_read_on_others_delivers_in_order() {
        let hub = Arc::new(Hub::default());
        let readers: Vec<_> = (0..4)
            .map(|_| {
                let s = hub.subscribe();
                std::thread::spawn(move || {
                    let mut last = None;
                    while let Some(u) = s.next(Duration::from_millis(500)) {
                        let n: u32 = u.parse().unwrap();
                        assert!(last.is_none_or(|l| n > l), "{n} after {last:?}");
                        last = Some(n);
                        if n == 9999 {
                            break;
                        }
                    }
                    last
                })
            })
            .collect();
        for n in 0..10_000 {
            hub.publish(view(n));
        }
        for r in readers {
            assert_eq!(
                r.join().unwrap(),
                Some(9999),
                "every reader sees the last view"
            );
        }
    }
}
