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

/// Why a claim failed.
#[derive(Debug)]
pub enum ClaimError {
    /// Another process holds it (its pid, if it wrote one).
    Taken { unit: String, role: String, pid: Option<u32> },
    /// The lock file could not be opened, locked or written.
    Io { path: PathBuf, source: std::io::Error },
}

impl std::fmt::Display for ClaimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Taken { unit, role, pid } => {
                let pid = pid.map_or_else(|| "unknown".to_owned(), |p| p.to_string());
                write!(f, "unit `{unit}` already has a {role} (pid {pid}): one station owns a unit; stop it first, or use another --unit")
            }
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for ClaimError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            Self::Taken { .. } => None,
        }
    }
}

/// Claims `role` ("station", "plant", "controller", "bridge") of `unit`, or says who holds it.
pub fn claim(unit: &str, role: &str) -> Result<Claim, ClaimError> {
    let path = dir().join(format!("apdl-{unit}-{role}.lock"));
    let io = |source| ClaimError::Io { path: path.clone(), source };
    let mut file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(io)?;
    match file.try_lock() {
        Ok(()) => {
            file.set_len(0).and_then(|_| file.rewind()).and_then(|_| write!(file, "{}", std::process::id())).map_err(io)?;
            Ok(Claim { _file: file, path: path.clone() })
        }
        Err(TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            Err(ClaimError::Taken { unit: unit.to_owned(), role: role.to_owned(), pid: pid.trim().parse().ok() })
        }
        Err(TryLockError::Error(e)) => Err(io(e)),
    }
}
