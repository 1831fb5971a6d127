//! Progress reporting for long work, without tying the core to a terminal library: the CLI
//! implements [`Progress`] with indicatif, Python with a callback, tests with [`NoProgress`].

/// Receives progress of one phase. Implementations must be cheap and thread-safe: workers call
/// [`Progress::inc`] from many threads.
pub trait Progress: Sync {
    /// Starts a phase of `total` units of work, named `phase`.
    fn start(&self, phase: &str, total: u64);
    /// `n` more units done.
    fn inc(&self, n: u64);
    /// The phase is over.
    fn finish(&self) {}
}

/// Progress that goes nowhere.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _phase: &str, _total: u64) {}
    fn inc(&self, _n: u64) {}
}
