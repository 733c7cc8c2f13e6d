//! The cache's exclusive lock, and what it promises.
//!
//! # What is locked
//!
//! 1. **The cache root directory itself** (an OS advisory lock, `flock(2)`
//!    on Unix through `std::fs::File::lock`, on a descriptor of the
//!    directory). No file inside the cache can be deleted in a way that
//!    breaks it: a second process locks the same directory inode and waits.
//!    Only removing the whole cache directory escapes it, and then there is
//!    no shared state left to compute twice into.
//! 2. **The file `<root>/lock`**, as well, so that a process that can only
//!    lock regular files (see NFS below) and one that locks the directory
//!    still exclude each other. When (1) is held, a missing `lock` file is
//!    simply recreated: (1) already excludes everybody who locks the
//!    directory.
//!
//! The OS releases both when the holder dies (SIGKILL included), so a killed
//! run never leaves a stale lock. After acquiring the file lock the holder
//! checks that the locked file is still the one at `<root>/lock` (device and
//! inode): if it was replaced between open and lock, it tries again.
//!
//! # Where directories cannot be locked (NFS)
//!
//! Linux NFS clients emulate `flock` with byte-range locks on the server,
//! which need a descriptor open for writing; a directory cannot be opened
//! for writing, so (1) fails there (EBADF; ENOLCK where the server has no
//! lock manager). The lock is then the `lock` file alone, which the server
//! arbitrates across hosts (NFSv4, or NFSv3 with `lockd`; with the `nolock`
//! or `local_lock=` mount options locks are only local to each client, and
//! nothing here can detect that). Deleting the file would defeat a
//! file-only lock, so in that mode the lock file is never recreated once
//! the cache holds anything: a run that finds it missing refuses to start
//! and says why ([`CacheError::LockFileMissing`]).
//!
//! Tested: `tests/cache_lock.rs` (deleting `lock` mid-run does not let a
//! second run compute; the second run waits or, with `--no-wait`, fails),
//! and the unit tests below (the file-only mode refuses a deleted lock
//! file; a replaced lock file is detected). Not testable here: NFS itself.

use std::fs::{self, File, OpenOptions};
use std::io;
use std::path::{Path, PathBuf};

use crate::cache::CacheError;

/// An exclusive hold on a cache (released on drop, or by the OS when the
/// process dies).
#[derive(Debug)]
pub struct CacheLock {
    // Both are unlocked by closing them on drop.
    _dir: Option<File>,
    _file: File,
    path: PathBuf,
}

impl CacheLock {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the cache directory itself is locked (false: the lock file
    /// alone, e.g. on NFS).
    pub fn holds_directory(&self) -> bool {
        self._dir.is_some()
    }
}

impl Drop for CacheLock {
    fn drop(&mut self) {
        // Closing would release the locks too, unless a child process
        // still shares the descriptions; unlock explicitly.
        let _ = self._file.unlock();
        if let Some(d) = &self._dir {
            let _ = d.unlock();
        }
    }
}

/// Whether a lock error means "this filesystem cannot lock a directory"
/// rather than a real failure. Linux errno values: EBADF 9 (NFS flock
/// emulation needs a writable descriptor), ENOLCK 37 (no lock manager),
/// EOPNOTSUPP 95, EINVAL 22.
pub(crate) fn lock_unsupported(e: &io::Error) -> bool {
    e.kind() == io::ErrorKind::Unsupported || matches!(e.raw_os_error(), Some(9 | 22 | 37 | 95))
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> CacheError + '_ {
    move |source| CacheError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Takes `file`'s lock, waiting (after calling `on_wait`) if `wait`.
/// Returns false if it is held elsewhere and `wait` is false.
fn take(file: &File, wait: bool, on_wait: &dyn Fn()) -> Result<bool, io::Error> {
    match file.try_lock() {
        Ok(()) => Ok(true),
        Err(fs::TryLockError::WouldBlock) => {
            if !wait {
                return Ok(false);
            }
            on_wait();
            file.lock()?;
            Ok(true)
        }
        Err(fs::TryLockError::Error(e)) => Err(e),
    }
}

#[cfg(unix)]
fn same_file(f: &File, path: &Path) -> io::Result<bool> {
    use std::os::unix::fs::MetadataExt;
    let a = f.metadata()?;
    match fs::metadata(path) {
        Ok(b) => Ok(a.dev() == b.dev() && a.ino() == b.ino()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(e),
    }
}

#[cfg(not(unix))]
fn same_file(_f: &File, path: &Path) -> io::Result<bool> {
    Ok(path.exists())
}

/// Whether the cache at `root` holds anything (an entry shard or a
/// manifest namespace): then, in file-only mode, a missing lock file means
/// someone deleted it.
fn cache_in_use(root: &Path) -> bool {
    ["objects", "manifests"].iter().any(|d| {
        fs::read_dir(root.join(d))
            .map(|mut rd| rd.next().is_some())
            .unwrap_or(false)
    })
}

/// Locks the cache at `root` (see the module docs). `force_file_only`
/// skips the directory lock (tests of the NFS mode).
pub(crate) fn lock_cache(
    root: &Path,
    wait: bool,
    on_wait: &dyn Fn(&str),
    force_file_only: bool,
) -> Result<CacheLock, CacheError> {
    let path = root.join("lock");
    let message = || {
        format!(
            "another demflow run holds the cache {} (lock file {}); waiting for it to finish",
            root.display(),
            path.display()
        )
    };
    let locked = || CacheError::Locked { path: path.clone() };
    let dir = if force_file_only {
        None
    } else {
        let d = File::open(root).map_err(io_err(root))?;
        match take(&d, wait, &|| on_wait(&message())) {
            Ok(true) => Some(d),
            Ok(false) => return Err(locked()),
            Err(e) if lock_unsupported(&e) => None,
            Err(e) => return Err(io_err(root)(e)),
        }
    };
    // The directory lock, when held, already excludes every process that
    // takes it; the file lock must not make us wait a second time then
    // (nor print the message twice), except for a holder that only locks
    // the file (NFS mode on another host).
    for _ in 0..5 {
        let may_create = dir.is_some() || !cache_in_use(root);
        let file = match OpenOptions::new()
            .create(may_create)
            .truncate(false)
            .read(true)
            .write(true)
            .open(&path)
        {
            Ok(f) => f,
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return Err(CacheError::LockFileMissing { path });
            }
            Err(e) => return Err(io_err(&path)(e)),
        };
        match take(&file, wait, &|| on_wait(&message())) {
            Ok(true) => {}
            Ok(false) => return Err(locked()),
            Err(e) => return Err(io_err(&path)(e)),
        }
        // Replaced or deleted between our open and our lock: the lock we
        // hold is on a file nobody else will open. Try again.
        if same_file(&file, &path).map_err(io_err(&path))? {
            return Ok(CacheLock {
                _dir: dir,
                _file: file,
                path,
            });
        }
    }
    Err(CacheError::Io {
        path: path.clone(),
        source: io::Error::other("the lock file keeps being replaced while we lock it"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directory_lock_excludes_even_after_the_lock_file_is_deleted() {
        let dir = tempfile::tempdir().unwrap();
        let first = lock_cache(dir.path(), false, &|_| {}, false).unwrap();
        assert!(first.holds_directory());
        fs::remove_file(dir.path().join("lock")).unwrap();
        let second = lock_cache(dir.path(), false, &|_| {}, false);
        assert!(
            matches!(second, Err(CacheError::Locked { .. })),
            "{second:?}"
        );
        drop(first);
        // Free again: the missing file is recreated under the directory lock.
        let third = lock_cache(dir.path(), false, &|_| {}, false).unwrap();
        assert!(dir.path().join("lock").is_file());
        drop(third);
    }

    #[test]
    fn file_only_mode_refuses_a_deleted_lock_file_in_a_used_cache() {
        let dir = tempfile::tempdir().unwrap();
        fs::create_dir_all(dir.path().join("objects/ab")).unwrap();
        // The first locker of a used cache whose lock file exists.
        fs::write(dir.path().join("lock"), b"").unwrap();
        let first = lock_cache(dir.path(), false, &|_| {}, true).unwrap();
        assert!(!first.holds_directory());
        let busy = lock_cache(dir.path(), false, &|_| {}, true);
        assert!(matches!(busy, Err(CacheError::Locked { .. })), "{busy:?}");
        fs::remove_file(dir.path().join("lock")).unwrap();
        // Recreating the file would let this second locker in beside the
        // first, which still holds the deleted inode.
        let second = lock_cache(dir.path(), false, &|_| {}, true);
        match second {
            Err(e @ CacheError::LockFileMissing { .. }) => {
                assert!(e.to_string().contains("missing"), "{e}")
            }
            other => panic!("expected LockFileMissing, got {other:?}"),
        }
        drop(first);
    }

    #[test]
    fn file_only_mode_creates_the_lock_file_of_an_empty_cache() {
        let dir = tempfile::tempdir().unwrap();
        let l = lock_cache(dir.path(), false, &|_| {}, true).unwrap();
        assert!(dir.path().join("lock").is_file());
        drop(l);
    }

    #[cfg(unix)]
    #[test]
    fn a_replaced_lock_file_is_not_the_locked_one() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("lock");
        fs::write(&p, b"").unwrap();
        let f = File::open(&p).unwrap();
        assert!(same_file(&f, &p).unwrap());
        fs::remove_file(&p).unwrap();
        assert!(!same_file(&f, &p).unwrap());
        fs::write(&p, b"").unwrap();
        assert!(!same_file(&f, &p).unwrap());
    }
}
