//! Helpers of the tests that stay outside the packages they test: the crash
//! safety test (its writer is this package's `crash_writer` binary) and the
//! architecture's invariants, checked on the sources. The tests that run
//! `swarm` processes live in the `launch` package, which owns the binary.

use std::path::{Path, PathBuf};

/// A fresh directory under the system's temporary directory. Removed when
/// dropped, except while panicking: a failed test keeps its logs (the path
/// is printed).
pub struct TempDir {
    path: PathBuf,
}

impl TempDir {
    pub fn new(name: &str) -> TempDir {
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        let path = std::env::temp_dir().join(format!("swarm-tests-{name}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&path).unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()));
        TempDir { path }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept the files of the failed test in {}", self.path.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}
