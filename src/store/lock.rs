//! The single-writer rule of a memory folder, across processes.
//!
//! A writer (`map build`, `map update`, `map rollback`, the daemon) holds an exclusive
//! `flock(2)` on the memory folder itself for its whole load-update-commit, so two updates
//! never both start from the same version and one of them silently lose the other's changes.
//! The lock is on the directory, not on a lock file: nothing is added to the folder (a failed
//! build can leave it exactly as it was) and there is no stale lock file to clean up after a
//! crash, because the kernel drops the lock with the process.
//!
//! Readers (`graph`, `locate`, `navigate`, ...) never take it: SQLite gives them a whole
//! version at any moment, and `scene_graph.json` is replaced by rename.

use super::StoreError;
use std::fs::{File, TryLockError};
use std::path::{Path, PathBuf};

/// An exclusive lock on a memory folder, released when dropped (or when the process dies).
#[derive(Debug)]
pub struct WriterLock {
    _dir: File,
    path: PathBuf,
}

impl WriterLock {
    /// Locks `dir` for writing, waiting while another writer holds it. `on_wait` runs once,
    /// before waiting, so the caller can say why nothing happens. The folder must exist.
    pub fn acquire(dir: &Path, on_wait: impl FnOnce()) -> Result<Self, StoreError> {
        let file = open_dir(dir)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                on_wait();
                file.lock().map_err(|source| lock_error(dir, source))?;
            }
            Err(TryLockError::Error(source)) => return Err(lock_error(dir, source)),
        }
        Ok(Self {
            _dir: file,
            path: dir.to_path_buf(),
        })
    }

    /// Locks `dir` only if no other writer holds it: `Ok(None)` when one does.
    pub fn try_acquire(dir: &Path) -> Result<Option<Self>, StoreError> {
        let file = open_dir(dir)?;
        match file.try_lock() {
            Ok(()) => Ok(Some(Self {
                _dir: file,
                path: dir.to_path_buf(),
            })),
            Err(TryLockError::WouldBlock) => Ok(None),
            Err(TryLockError::Error(source)) => Err(lock_error(dir, source)),
        }
    }

    /// The locked folder.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Opens the folder itself (the lock is on it, so there is no lock file to leave behind); a
/// missing path or a plain file is not a memory folder.
fn open_dir(dir: &Path) -> Result<File, StoreError> {
    let no_folder = || StoreError::NoFolder {
        path: dir.to_path_buf(),
    };
    let file = match File::open(dir) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(no_folder()),
        Err(source) => return Err(lock_error(dir, source)),
    };
    if !file.metadata().map_err(|e| lock_error(dir, e))?.is_dir() {
        return Err(no_folder());
    }
    Ok(file)
}

fn lock_error(dir: &Path, source: std::io::Error) -> StoreError {
    StoreError::Lock {
        path: dir.to_path_buf(),
        source,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_waits_for_the_first() {
        let dir = tempfile::tempdir().expect("tempdir");
        let first = WriterLock::acquire(dir.path(), || panic!("nobody holds it")).expect("lock");
        // flock locks belong to the open file description: a second open in this process
        // conflicts exactly as another process would.
        assert!(WriterLock::try_acquire(dir.path()).expect("try").is_none());
        drop(first);
        assert!(WriterLock::try_acquire(dir.path()).expect("try").is_some());
    }

    #[test]
    fn a_missing_folder_or_a_file_is_not_a_memory_folder() {
        let dir = tempfile::tempdir().expect("tempdir");
        let missing = dir.path().join("nope");
        assert!(matches!(
            WriterLock::acquire(&missing, || {}),
            Err(StoreError::NoFolder { .. })
        ));
        let file = dir.path().join("f");
        std::fs::write(&file, b"x").expect("write");
        assert!(matches!(
            WriterLock::acquire(&file, || {}),
            Err(StoreError::NoFolder { .. })
        ));
        assert!(matches!(
            WriterLock::try_acquire(&file),
            Err(StoreError::NoFolder { .. })
        ));
    }

    #[test]
    fn waiting_writers_run_one_after_the_other() {
        let dir = tempfile::tempdir().expect("tempdir");
        let first = WriterLock::acquire(dir.path(), || {}).expect("lock");
        let path = dir.path().to_path_buf();
        let (waiting_tx, waiting_rx) = std::sync::mpsc::channel();
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        let waiter = std::thread::spawn(move || {
            let lock =
                WriterLock::acquire(&path, || waiting_tx.send(()).expect("send")).expect("lock");
            done_tx.send(()).expect("send");
            drop(lock);
        });
        // The waiter found the folder locked and is blocked on it.
        waiting_rx.recv().expect("the waiter saw the lock taken");
        assert!(done_rx.try_recv().is_err());
        drop(first);
        done_rx
            .recv()
            .expect("the waiter got the lock once it was released");
        waiter.join().expect("join");
    }
}
