//! One owner per unit and role: an exclusive lock on a file that the kernel releases
//! when the process ends, however it ends (SIGKILL included).

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::PathBuf;

/// Held for the life of the process that claimed it.
#[derive(Debug)]
pub struct Claim {
    _file: File,
    pub path: PathBuf,
}

fn dir() -> PathBuf {
    let shm = PathBuf::from("/dev/shm");
    if shm.is_dir() { shm } else { std::env::temp_dir() }
}

/// Claims `role` ("station", "plant", "controller", "bridge") of `unit`, or says who holds it.
pub fn claim(unit: &str, role: &str) -> Result<Claim, String> {
    let path = dir().join(format!("apdl-{unit}-{role}.lock"));
    let mut file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    match file.try_lock() {
        Ok(()) => {
            file.set_len(0).and_then(|_| file.rewind()).and_then(|_| write!(file, "{}", std::process::id())).map_err(|e| format!("{}: {e}", path.display()))?;
            Ok(Claim { _file: file, path })
        }
        Err(TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            Err(format!(
                "unit `{unit}` already has a {role} (pid {}): one station owns a unit; stop it first, or use another --unit",
                if pid.trim().is_empty() { "unknown" } else { pid.trim() }
            ))
        }
        Err(TryLockError::Error(e)) => Err(format!("{}: {e}", path.display())),
    }
}
