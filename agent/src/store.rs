//! The agent's files: atomic writes, and the checkpoint an agent leaves
//! after each iteration so that a restarted agent resumes where it stopped.
//!
//! This is shell code (it touches the file system), kept out of the sans-IO
//! session: the session only turns its state into bytes
//! ([`AgentSession::checkpoint`]) and back ([`AgentSession::resume`]).

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use protocol::RobotId;

/// Writes `bytes` to `path` atomically: to a temporary file in the same
/// directory, fsync, rename over the target, fsync of the directory. A crash
/// at any point leaves either the old file or the new one, never a torn one
/// (the temporary file may stay behind; it never has the target's name).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| io::Error::other(format!("'{}' has no file name", path.display())))?;
    let tmp = dir.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    fs::rename(&tmp, path)?;
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Where robot `robot`'s agent keeps its checkpoint in `dir`.
pub fn checkpoint_path(dir: &Path, robot: RobotId) -> PathBuf {
    dir.join(format!("robot-{robot}.ckpt"))
}

/// Where robot `robot`'s agent leaves its resume point in `dir` (when it
/// gives up on the arena between rounds; see `crate::session`'s `resume`).
pub fn resume_path(dir: &Path, robot: RobotId) -> PathBuf {
    dir.join(format!("robot-{robot}.resume"))
}

/// The bytes of a checkpoint file, `None` when there is none.
pub fn read_checkpoint(path: &Path) -> io::Result<Option<Vec<u8>>> {
    match fs::read(path) {
        Ok(bytes) => Ok(Some(bytes)),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}
