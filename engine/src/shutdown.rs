//! Asking a run to stop cleanly: a flag the owner passes in to whatever runs
//! (the in-process engine, the distributed launcher), as mini-redis passes
//! its shutdown signal, instead of a flag hidden in the progress display.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A request to stop, shared by whoever may ask and whoever must obey.
#[derive(Clone, Debug, Default)]
pub struct Shutdown {
    flag: Arc<AtomicBool>,
    /// A child is also requested when its parent is (a study's runs stop on
    /// Ctrl-C and when one of them fails).
    parent: Option<Box<Shutdown>>,
}

impl Shutdown {
    /// A shutdown nobody asks for (until [`request`](Self::request)).
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks for a clean stop.
    pub fn request(&self) {
        self.flag.store(true, Ordering::SeqCst);
    }

    /// Whether a stop was asked for, of this one or of a parent.
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::Relaxed) || self.parent.as_ref().is_some_and(|p| p.requested())
    }

    /// A shutdown requested by its own [`request`](Self::request) or by this
    /// one's (which the child's request does not touch).
    pub fn child(&self) -> Self {
        Self { flag: Arc::default(), parent: Some(Box::new(self.clone())) }
    }

    /// A shutdown that the first Ctrl-C requests (a second one aborts).
    pub fn on_ctrl_c() -> Self {
        let shutdown = Self::new();
        let flag = shutdown.flag.clone();
        let _ = ctrlc::set_handler(move || {
            if flag.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("\nstopping cleanly (Ctrl-C again to abort)");
        });
        shutdown
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_stops_with_its_parent_but_not_the_other_way() {
        let parent = Shutdown::new();
        let child = parent.child();
        child.request();
        assert!(child.requested() && !parent.requested());
        let other = parent.child();
        assert!(!other.requested());
        parent.request();
        assert!(other.requested());
    }
}
