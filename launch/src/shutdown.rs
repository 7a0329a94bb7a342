//! Asking a run to stop cleanly: a flag the owner passes in to whatever runs
//! (the in-process engine, the distributed launcher), as mini-redis passes
//! its shutdown signal, instead of a flag hidden in the progress display.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A request to stop, shared by whoever may ask and whoever must obey.
#[derive(Clone, Debug, Default)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    /// A shutdown nobody asks for (until [`request`](Self::request)).
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks for a clean stop.
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether a stop was asked for.
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// A shutdown that the first Ctrl-C requests (a second one aborts).
    pub fn on_ctrl_c() -> Self {
        let shutdown = Self::new();
        let flag = shutdown.0.clone();
        let _ = ctrlc::set_handler(move || {
            if flag.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("\nstopping cleanly (Ctrl-C again to abort)");
        });
        shutdown
    }
}
