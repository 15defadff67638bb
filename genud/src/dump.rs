//! `--dump-failing DIR`: each leg's solve that fell back (cold, Clarabel) or failed (held,
//! failed), written as a `genu-failing-frame/1` JSON file that `genu bench qp --replay` solves
//! again.
//!
//! The hot thread only copies: the problem and the load go by value into a fixed queue made at
//! start (`try_push`, a ~14 kB copy per failing leg, nothing when the queue is full), and the
//! housekeeping thread serialises and writes them. At most `limit` files are written in a run,
//! and once that many have been queued the hot thread stops copying, so a bad session cannot
//! fill the disk or keep costing the frame loop. Without the flag there is no queue and the hot
//! loop's check is one `Option` test per frame.

use std::path::PathBuf;

use ringbuf::HeapRb;
use ringbuf::traits::{Consumer, Producer, Split};

use genu_daemon::pipeline::Pipeline;
use genu_daemon::static_opt::FailingFrame;
use genu_schemas::{KneeLoadFrame, Leg};

/// Failing legs the queue holds between two housekeeping polls (100 ms); more are dropped.
const QUEUE_CAPACITY: usize = 8;

/// The hot thread's end: copies failing solves into the queue.
pub struct DumpSender {
    queue: <HeapRb<FailingFrame> as Split>::Prod,
    /// Solves still to queue before the limit.
    left: u32,
}

/// The housekeeping thread's end: writes queued solves to files.
pub struct DumpWriter {
    queue: <HeapRb<FailingFrame> as Split>::Cons,
    dir: PathBuf,
    written: u32,
}

/// The two ends for `dir`, at most `limit` files.
pub fn dump_queue(dir: PathBuf, limit: u32) -> (DumpSender, DumpWriter) {
    let (queue_in, queue_out) = HeapRb::<FailingFrame>::new(QUEUE_CAPACITY).split();
    (
        DumpSender {
            queue: queue_in,
            left: limit,
        },
        DumpWriter {
            queue: queue_out,
            dir,
            written: 0,
        },
    )
}

impl DumpSender {
    /// Queues each leg of `frame` whose solve did not end warm, while the limit allows.
    #[inline]
    pub fn offer(&mut self, pipeline: &Pipeline, frame: &KneeLoadFrame) {
        for leg in Leg::BOTH {
            if self.left == 0 {
                return;
            }
            if let Some(failing) = pipeline.failing_solve(frame, leg)
                && self.queue.try_push(failing).is_ok()
            {
                self.left -= 1;
            }
        }
    }
}

impl DumpWriter {
    /// Writes every queued solve as `failing-<seq>-<leg>.json` in the directory (created on
    /// the first). A write that fails is logged and the solve dropped.
    pub fn write_pending(&mut self) {
        while let Some(failing) = self.queue.try_pop() {
            let leg = match failing.leg {
                Leg::Right => "right",
                Leg::Left => "left",
            };
            let path = self
                .dir
                .join(format!("failing-{:012}-{leg}.json", failing.seq));
            let written = std::fs::create_dir_all(&self.dir)
                .and_then(|()| std::fs::write(&path, failing.to_json()));
            match written {
                Ok(()) => {
                    self.written += 1;
                    tracing::info!(file = %path.display(), path = ?failing.path, "failing solve dumped");
                }
                Err(e) => {
                    tracing::warn!(file = %path.display(), error = %e, "cannot dump a failing solve")
                }
            }
        }
    }

    /// Files written so far.
    pub fn written(&self) -> u32 {
        self.written
    }
}
