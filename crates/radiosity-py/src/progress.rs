//! Long calls: the core works on a scoped worker thread while the calling thread waits without
//! the GIL (other Python threads run), waking every [`POLL`] to check for Ctrl-C and to report
//! progress to the optional callback `progress(phase, done, total)`, always on the calling
//! thread. Every phase's end is reported with its final counts, however short the phase.
//!
//! On Ctrl-C (or an exception raised by the callback) the [`Tracker`] reports itself cancelled;
//! the core stops between batches (a form-factor row, a solver step, a batch of image rows)
//! with `Error::Cancelled`, and the pending exception (`KeyboardInterrupt`) is raised. A panic
//! on the worker is caught and raised as `radiosity.Error`.

use crate::errors;
use pyo3::prelude::*;
use radiosity::progress::Progress;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::Duration;

/// How often the waiting thread wakes.
const POLL: Duration = Duration::from_millis(50);

/// Progress shared between the worker (writes) and the calling thread (reads).
#[derive(Default)]
pub struct Tracker {
    phase: Mutex<String>,
    /// Counts phases started, so a report is made when the phase changes.
    phases: AtomicU64,
    total: AtomicU64,
    done: AtomicU64,
    cancel: AtomicBool,
    /// Phases that finished since the last report, with their final counts: polling alone
    /// would miss the end of a phase that finishes between two wake-ups.
    finished: Mutex<Vec<(String, u64, u64)>>,
}

impl Progress for Tracker {
    fn start(&self, phase: &str, total: u64) {
        if let Ok(mut p) = self.phase.lock() {
            phase.clone_into(&mut p);
        }
        self.total.store(total, Ordering::Relaxed);
        self.done.store(0, Ordering::Relaxed);
        self.phases.fetch_add(1, Ordering::Release);
    }

    fn inc(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }

    fn finish(&self) {
        let phase = self.phase.lock().map(|p| p.clone()).unwrap_or_default();
        let (done, total) = (
            self.done.load(Ordering::Relaxed),
            self.total.load(Ordering::Relaxed),
        );
        if let Ok(mut f) = self.finished.lock() {
            f.push((phase, done, total));
        }
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

impl Tracker {
    fn state(&self) -> (u64, String, u64, u64) {
        let phase = self.phase.lock().map(|p| p.clone()).unwrap_or_default();
        (
            self.phases.load(Ordering::Acquire),
            phase,
            self.done.load(Ordering::Relaxed),
            self.total.load(Ordering::Relaxed),
        )
    }
}

/// Runs `work` on a worker thread (see the module docs). `callback`: `None` or a callable.
pub fn run<T, F>(py: Python<'_>, callback: Option<&Bound<'_, PyAny>>, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce(&Tracker) -> radiosity::Result<T> + Send,
{
    let tracker = Tracker::default();
    let callback = callback.filter(|c| !c.is_none());
    let mut pending: Option<PyErr> = None;
    let mut last = (0u64, u64::MAX);
    let report = |pending: &mut Option<PyErr>, last: &mut (u64, u64)| {
        let Some(cb) = callback else { return };
        let ended = tracker
            .finished
            .lock()
            .map(|mut f| std::mem::take(&mut *f))
            .unwrap_or_default();
        for (phase, done, total) in ended {
            if pending.is_some() {
                return;
            }
            if let Err(e) = cb.call1((phase, done, total)) {
                tracker.cancel.store(true, Ordering::Relaxed);
                *pending = Some(e);
            }
        }
        let (seq, phase, done, total) = tracker.state();
        if seq == 0 || (seq, done) == *last || pending.is_some() {
            return;
        }
        *last = (seq, done);
        if let Err(e) = cb.call1((phase, done, total)) {
            tracker.cancel.store(true, Ordering::Relaxed);
            *pending = Some(e);
        }
    };
    let outcome = std::thread::scope(|s| {
        let (tx, rx) = mpsc::channel();
        let rx = Mutex::new(rx); // `&Mutex<Receiver>` may cross into the GIL-free closure
        let tracker = &tracker;
        s.spawn(move || {
            let r = catch_unwind(AssertUnwindSafe(|| work(tracker)));
            let _ = tx.send(r);
        });
        loop {
            let got = py.detach(|| {
                let rx = rx.lock().unwrap_or_else(|p| p.into_inner());
                match rx.recv_timeout(POLL) {
                    Ok(r) => Some(r),
                    Err(mpsc::RecvTimeoutError::Timeout) => None,
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        let gone: Box<dyn std::any::Any + Send> =
                            Box::new("worker thread vanished");
                        Some(Err(gone))
                    }
                }
            });
            if let Some(r) = got {
                return r;
            }
            if pending.is_none() {
                if let Err(e) = py.check_signals() {
                    tracker.cancel.store(true, Ordering::Relaxed);
                    pending = Some(e);
                }
            }
            report(&mut pending, &mut last);
        }
    });
    report(&mut pending, &mut last);
    if let Some(e) = pending {
        return Err(e);
    }
    match outcome {
        Ok(r) => r.map_err(|e| errors::to_py(py, e)),
        Err(payload) => Err(errors::panic(py, payload)),
    }
}
