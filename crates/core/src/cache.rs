//! The on-disk, content-addressed cache: entries, manifests, lock and gc.
//!
//! See the crate docs for the directory layout and the atomicity argument.

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;
use serde_json::Value;

pub use crate::entry::{
    CacheError, CachedOutput, ENTRY_FORMAT, EntryMeta, Manifest, Output, RunCost,
};
use crate::entry::{CorruptObject, Corruption, META_JSON, OUTPUT_JSON, check_file_name};
use crate::graph::NodeId;
use crate::key::{self, Key};
pub use crate::lock::CacheLock;
use crate::verify::{self, Lookup, ManifestRead, OutputRecord};

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> CacheError + '_ {
    move |source| CacheError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What `put` records about the producing node.
#[derive(Clone, Copy, Debug)]
pub struct NewEntry<'a> {
    /// Node id.
    pub node_id: &'a str,
    /// Node kind.
    pub kind: &'a str,
    /// Static inputs.
    pub inputs: &'a BTreeMap<String, Value>,
    /// Resolved inputs.
    pub resolved: &'a BTreeMap<String, Value>,
    /// Evaluation wall time.
    pub wall_seconds: f64,
    /// CPU time, threads and the evaluator's counts.
    pub cost: Option<&'a RunCost>,
}

/// A fresh directory under the cache's `tmp/` in which an entry is built.
/// Deleted on drop unless committed by [`Cache::put`].
///
/// While it exists its holder keeps an OS lock on the directory, so
/// [`Cache::clean_tmp`] (run when a `run` takes the cache lock) leaves it
/// alone: a batch worker building an entry while a restarted driver takes
/// the lock keeps its directory. The OS drops the lock when the holder dies,
/// which is what makes a killed run's directory removable.
#[derive(Debug)]
pub struct WorkDir {
    path: PathBuf,
    // Declared after `path`; dropped after `Drop::drop` removed the directory.
    _lock: Option<File>,
}

impl WorkDir {
    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for WorkDir {
    fn drop(&mut self) {
        if self.path.as_os_str().is_empty() {
            return;
        }
        let _ = fs::remove_dir_all(&self.path);
    }
}

/// One entry gc removed (or would remove, in a dry run).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GcEntry {
    /// The entry's key.
    pub key: Key,
    /// Node id from `meta.json`, if readable.
    pub node_id: Option<NodeId>,
    /// Node kind from `meta.json`, if readable.
    pub kind: Option<String>,
    /// Total size of the entry's files in bytes.
    pub bytes: u64,
}

/// Result of [`Cache::gc`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GcReport {
    /// Whether this was a dry run (nothing removed).
    pub dry_run: bool,
    /// Entries not in the live set, sorted by key.
    pub removed: Vec<GcEntry>,
    /// Work areas (`work/<key>/`: the checkpoints of an evaluation that
    /// never committed) whose key is not in the live set, sorted by key;
    /// `node_id` and `kind` are unknown for them. The work area of a live
    /// key is kept: the next run resumes from it.
    pub work_areas: Vec<GcEntry>,
    /// Number of live entries kept.
    pub kept: usize,
    /// Sum of `removed[].bytes` and `work_areas[].bytes`.
    pub bytes: u64,
}

/// A cache directory. Cheap to clone; holds no open files.
#[derive(Clone, Debug)]
pub struct Cache {
    root: PathBuf,
}

static UNIQUE: AtomicU64 = AtomicU64::new(0);

fn unique_name() -> String {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!(
        "{}-{}-{}",
        std::process::id(),
        nanos,
        UNIQUE.fetch_add(1, Ordering::Relaxed)
    )
}

pub(crate) fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

fn fsync_dir(path: &Path) -> Result<(), CacheError> {
    // Directory fsync makes the rename durable; on platforms where a
    // directory cannot be opened as a file this is best effort.
    match File::open(path) {
        Ok(f) => {
            let _ = f.sync_all();
            Ok(())
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => Err(io_err(path)(e)),
        Err(_) => Ok(()),
    }
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), CacheError> {
    let mut f = File::create(path).map_err(io_err(path))?;
    f.write_all(bytes).map_err(io_err(path))?;
    f.sync_all().map_err(io_err(path))
}

fn dir_size(path: &Path) -> u64 {
    let mut total = 0;
    let mut stack = vec![path.to_path_buf()];
    while let Some(p) = stack.pop() {
        let Ok(rd) = fs::read_dir(&p) else { continue };
        for e in rd.flatten() {
            match e.file_type() {
                Ok(t) if t.is_dir() => stack.push(e.path()),
                Ok(_) => total += e.metadata().map(|m| m.len()).unwrap_or(0),
                Err(_) => {}
            }
        }
    }
    total
}

/// Removes everything under `dir` that is not in `keep` (relative names)
/// and returns nothing; empty directories left behind are removed too.
fn prune_unlisted(dir: &Path, rel: &str, keep: &BTreeSet<String>) -> Result<bool, CacheError> {
    // Returns whether `dir` still holds something worth keeping.
    let mut kept_any = false;
    for e in fs::read_dir(dir).map_err(io_err(dir))? {
        let e = e.map_err(io_err(dir))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let relname = if rel.is_empty() {
            name
        } else {
            format!("{rel}/{name}")
        };
        let path = e.path();
        let ty = e.file_type().map_err(io_err(&path))?;
        if ty.is_dir() {
            if prune_unlisted(&path, &relname, keep)? {
                kept_any = true;
            } else {
                fs::remove_dir(&path).map_err(io_err(&path))?;
            }
        } else if keep.contains(&relname) {
            kept_any = true;
        } else {
            fs::remove_file(&path).map_err(io_err(&path))?;
        }
    }
    Ok(kept_any)
}

impl Cache {
    /// Opens (creating if needed) a cache rooted at `root`, for a writer
    /// (`run`, a batch worker).
    pub fn open(root: impl AsRef<Path>) -> Result<Cache, CacheError> {
        let root = root.as_ref().to_path_buf();
        for sub in ["objects", "tmp", "manifests", "jobs"] {
            let p = root.join(sub);
            fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        Ok(Cache { root })
    }

    /// A cache rooted at `root` for reading only (`plan`, `params`,
    /// `report`, `status`): creates nothing. A directory that does not exist
    /// reads as an empty cache.
    pub fn at(root: impl AsRef<Path>) -> Cache {
        Cache {
            root: root.as_ref().to_path_buf(),
        }
    }

    /// The cache root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Directory reserved for executors (e.g. batch-job bookkeeping).
    pub fn jobs_dir(&self) -> PathBuf {
        self.root.join("jobs")
    }

    /// Where [`Cache::quarantine`] moves damaged objects.
    pub fn quarantine_dir(&self) -> PathBuf {
        self.root.join("quarantine")
    }

    /// The persistent work area of the evaluation of `key`: `work/<key>/`,
    /// for state an evaluation keeps across attempts (a long simulation's
    /// checkpoints). Unlike a [`WorkDir`] in `tmp/` it survives a killed run
    /// and the next run's lock; it is not created here (the evaluator
    /// creates it when it first writes) and is removed once the entry for
    /// `key` is committed ([`Cache::remove_work_area`]).
    pub fn work_area(&self, key: &Key) -> PathBuf {
        self.root.join("work").join(key.as_str())
    }

    /// Removes the work area of `key` (after its entry is committed).
    pub fn remove_work_area(&self, key: &Key) -> Result<(), CacheError> {
        let p = self.work_area(key);
        match fs::remove_dir_all(&p) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(CacheError::Io { path: p, source: e })
            }
            _ => Ok(()),
        }
    }

    /// The entry directory a key maps to (whether or not it exists).
    pub fn entry_dir(&self, key: &Key) -> PathBuf {
        self.root
            .join("objects")
            .join(&key.as_str()[..2])
            .join(key.as_str())
    }

    /// Whether a complete entry whose hashes verify exists for `key`.
    pub fn contains(&self, key: &Key) -> bool {
        matches!(self.lookup(key), Ok(Lookup::Hit(_)))
    }

    /// Loads and verifies the entry for `key`: `None` if there is none, a
    /// [`CacheError::Damaged`] error if it does not match its recorded
    /// hashes (see [`crate::verify`]).
    pub fn get(&self, key: &Key) -> Result<Option<CachedOutput>, CacheError> {
        match self.lookup(key)? {
            Lookup::Hit(o) => Ok(Some(o)),
            Lookup::Absent => Ok(None),
            Lookup::Corrupt(c) => Err(CacheError::Damaged(c)),
        }
    }

    /// Loads and verifies the entry for `key`. A damaged entry is reported
    /// as [`Lookup::Corrupt`] (never as data); this read changes nothing on
    /// disk.
    pub fn lookup(&self, key: &Key) -> Result<Lookup, CacheError> {
        verify::read_entry(&self.entry_dir(key), key, None)
    }

    /// [`Cache::lookup`] for a known node, so that a [`Corruption`] names it.
    pub fn lookup_node(&self, key: &Key, node_id: &str) -> Result<Lookup, CacheError> {
        verify::read_entry(&self.entry_dir(key), key, Some(node_id))
    }

    /// Moves a damaged entry or manifest out of the way, into
    /// `quarantine/<unique>/` next to a `record.json` naming the object, its
    /// node and both hashes. Requires the lock, like every other change to
    /// what readers see. Returns the quarantine directory, or `None` if the
    /// object was gone already.
    pub fn quarantine(
        &self,
        _lock: &CacheLock,
        c: &Corruption,
    ) -> Result<Option<PathBuf>, CacheError> {
        self.quarantine_unlocked(c)
    }

    fn quarantine_unlocked(&self, c: &Corruption) -> Result<Option<PathBuf>, CacheError> {
        if fs::symlink_metadata(&c.path).is_err() {
            return Ok(None);
        }
        let q = self.quarantine_dir();
        fs::create_dir_all(&q).map_err(io_err(&q))?;
        let dest = q.join(unique_name());
        fs::create_dir(&dest).map_err(io_err(&dest))?;
        let record = serde_json::json!({
            "object": c.object,
            "node_id": c.node_id,
            "original_path": c.path,
            "problem": c.problem,
            "recorded_hash": c.recorded,
            "actual_hash": c.actual,
            "quarantined_unix": now_unix(),
        });
        write_synced(
            &dest.join("record.json"),
            &serde_json::to_vec_pretty(&record).expect("record serialises"),
        )?;
        let name = match c.object {
            CorruptObject::Entry { .. } => "entry",
            CorruptObject::Manifest { .. } => "manifest.json",
            CorruptObject::Stray => "stray",
        };
        match fs::rename(&c.path, dest.join(name)) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_err(&c.path)(e)),
        }
        if let Some(parent) = c.path.parent() {
            fsync_dir(parent)?;
        }
        fsync_dir(&dest)?;
        Ok(Some(dest))
    }

    /// A fresh, empty directory under `tmp/` to evaluate a node into.
    pub fn new_work_dir(&self) -> Result<WorkDir, CacheError> {
        for _ in 0..5 {
            let path = self.root.join("tmp").join(unique_name());
            fs::create_dir_all(&path).map_err(io_err(&path))?;
            let Ok(dir) = File::open(&path) else {
                // A platform that cannot open directories: no protection
                // from cleaning, which then relies on the cache lock alone.
                return Ok(WorkDir { path, _lock: None });
            };
            match dir.lock() {
                Ok(()) => {}
                // A filesystem that cannot lock directories (NFS): no
                // protection either; `clean_tmp` then keeps every
                // directory it cannot lock (see there).
                Err(e) if crate::lock::lock_unsupported(&e) => {
                    return Ok(WorkDir { path, _lock: None });
                }
                Err(e) => return Err(io_err(&path)(e)),
            }
            // A cleaner may have removed the directory between its creation
            // and our lock (it holds the lock while removing, so once we
            // have it, the directory either still exists or is gone for
            // good). Retry with a new name in that case.
            if path.is_dir() {
                return Ok(WorkDir {
                    path,
                    _lock: Some(dir),
                });
            }
        }
        Err(CacheError::Io {
            path: self.root.join("tmp"),
            source: io::Error::other(
                "work directories keep disappearing (another process cleaning tmp/?)",
            ),
        })
    }

    /// Commits `output` (whose files lie in `work`) as the entry for `key`.
    ///
    /// Atomic: the entry is completed and fsynced in `tmp/`, then the
    /// directory is renamed into `objects/`. If another writer committed the
    /// same key first, its entry is kept, ours deleted, and theirs returned.
    /// A damaged entry in the way is quarantined and replaced.
    pub fn put(
        &self,
        key: &Key,
        work: WorkDir,
        output: &Output,
        entry: NewEntry<'_>,
    ) -> Result<CachedOutput, CacheError> {
        let (files, output_hash) = seal_dir(work.path(), output)?;
        let meta = EntryMeta {
            format: ENTRY_FORMAT,
            key: key.clone(),
            node_id: entry.node_id.to_owned(),
            kind: entry.kind.to_owned(),
            inputs: entry.inputs.clone(),
            resolved: entry.resolved.clone(),
            created_unix: now_unix(),
            wall_seconds: entry.wall_seconds,
            output_hash: output_hash.clone(),
            cost: entry.cost.cloned(),
        };
        let meta_bytes = serde_json::to_vec_pretty(&meta).expect("meta serialises");
        let record = OutputRecord {
            value: output.value.clone(),
            files: files.clone(),
            output_hash: output_hash.clone(),
            meta_hash: Some(key::bytes_hash(&meta_bytes)),
        };
        let wp = work.path().to_path_buf();
        write_synced(&wp.join(META_JSON), &meta_bytes)?;
        // output.json is written last: its presence marks a complete entry
        // even on filesystems where the directory rename were not atomic.
        write_synced(
            &wp.join(OUTPUT_JSON),
            &serde_json::to_vec_pretty(&record).expect("output serialises"),
        )?;
        fsync_dir(&wp)?;

        let target = self.entry_dir(key);
        let shard = target.parent().expect("entry dir has a shard parent");
        if !shard.is_dir() {
            fs::create_dir_all(shard).map_err(io_err(shard))?;
            fsync_dir(&self.root.join("objects"))?;
        }
        let mut work = work;
        for attempt in 0..2 {
            let err = match fs::rename(&wp, &target) {
                Ok(()) => {
                    // Disarm the drop guard: the directory now is the entry.
                    work.path = PathBuf::new();
                    fsync_dir(shard)?;
                    return Ok(CachedOutput {
                        key: key.clone(),
                        value: output.value.clone(),
                        files,
                        dir: target,
                        output_hash,
                        meta,
                    });
                }
                Err(e) => e,
            };
            // Renaming a directory onto a non-empty one fails (ENOTEMPTY /
            // EEXIST): normally someone else committed this key first, and
            // we keep theirs (equal keys mean equivalent results).
            match self.lookup_node(key, entry.node_id)? {
                Lookup::Hit(theirs) => return Ok(theirs),
                // A damaged entry (only possible through outside
                // interference, e.g. a disk error or a hand edit) would block
                // this key forever: move it aside and retry once.
                Lookup::Corrupt(c) if attempt == 0 => {
                    self.quarantine_unlocked(&c)?;
                }
                Lookup::Corrupt(c) => return Err(CacheError::Damaged(c)),
                Lookup::Absent => return Err(io_err(&target)(err)),
            }
        }
        Err(CacheError::Corrupt {
            path: target,
            message: "entry could not be replaced".into(),
        })
    }

    /// Takes the cache's exclusive lock (see [`crate::lock`] for what it
    /// promises). If another process holds it: with `wait`, calls `on_wait`
    /// with a message saying so and blocks until it is free; without, fails
    /// with [`CacheError::Locked`]. Once held, stale `tmp/` directories from
    /// killed runs are removed.
    pub fn lock_exclusive(
        &self,
        wait: bool,
        on_wait: impl Fn(&str),
    ) -> Result<CacheLock, CacheError> {
        let lock = crate::lock::lock_cache(&self.root, wait, &on_wait, false)?;
        self.clean_tmp(&lock)?;
        Ok(lock)
    }

    /// Removes what killed processes left in `tmp/`; directories still
    /// locked by a live [`WorkDir`] (e.g. a batch worker's) are kept, and so
    /// is every directory on a filesystem that cannot lock directories
    /// (NFS), where a live one cannot be told from a dead one (`demflow
    /// cache verify` lists them). Returns the number of entries removed.
    /// Requires the exclusive lock, since manifests being written by the
    /// lock holder also pass through `tmp/`.
    pub fn clean_tmp(&self, _lock: &CacheLock) -> Result<usize, CacheError> {
        let tmp = self.root.join("tmp");
        let mut n = 0;
        let rd = match fs::read_dir(&tmp) {
            Ok(rd) => rd,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(0),
            Err(e) => return Err(io_err(&tmp)(e)),
        };
        for e in rd {
            let e = e.map_err(io_err(&tmp))?;
            let p = e.path();
            let r = if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                match File::open(&p) {
                    Ok(dir) => match dir.try_lock() {
                        // Hold the lock while removing, see `new_work_dir`.
                        Ok(()) => fs::remove_dir_all(&p),
                        Err(fs::TryLockError::WouldBlock) => continue,
                        Err(fs::TryLockError::Error(e)) if crate::lock::lock_unsupported(&e) => {
                            continue;
                        }
                        Err(fs::TryLockError::Error(e)) => Err(e),
                    },
                    Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
                    Err(_) => fs::remove_dir_all(&p),
                }
            } else {
                fs::remove_file(&p)
            };
            match r {
                Ok(()) => n += 1,
                // Gone meanwhile (its owner committed or dropped it).
                Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                Err(e) => return Err(io_err(&p)(e)),
            }
        }
        Ok(n)
    }

    pub(crate) fn manifest_path(&self, namespace: &str, id: &str) -> PathBuf {
        self.root
            .join("manifests")
            .join(namespace_dir(namespace))
            .join(manifest_file_name(id))
    }

    /// The manifest recorded for node `id` in `namespace`, verified (see
    /// [`crate::verify`]). Changes nothing on disk.
    pub fn read_manifest(&self, namespace: &str, id: &str) -> Result<ManifestRead, CacheError> {
        verify::read_manifest_file(&self.manifest_path(namespace, id), namespace, Some(id))
    }

    /// Atomically replaces the manifest of `m.node_id` in `namespace`. Call
    /// it while holding the exclusive lock (as `run` does): the temp file
    /// lives in `tmp/`, which the next locker cleans.
    pub fn write_manifest(&self, namespace: &str, m: &Manifest) -> Result<(), CacheError> {
        let path = self.manifest_path(namespace, &m.node_id);
        let dir = path.parent().expect("manifest has a parent");
        fs::create_dir_all(dir).map_err(io_err(dir))?;
        let tmp = self
            .root
            .join("tmp")
            .join(format!("manifest-{}", unique_name()));
        write_synced(&tmp, &verify::manifest_bytes(m)?)?;
        fs::rename(&tmp, &path).map_err(io_err(&path))?;
        fsync_dir(dir)
    }

    /// Keys of every entry directory under `objects/` (complete or not),
    /// sorted.
    pub fn keys(&self) -> Result<Vec<Key>, CacheError> {
        let objects = self.root.join("objects");
        let mut keys = Vec::new();
        // Every entry of a shard named by a key counts, whatever it is: a
        // damaged entry (a file where a directory belongs) must reach
        // `cache verify`, not vanish from the listing.
        for shard in entries(&objects, true)? {
            keys.extend(key_entries(&shard, false)?);
        }
        keys.sort();
        Ok(keys)
    }

    /// Removes entries whose keys are not in `live`, taking the exclusive
    /// lock without waiting (fails with [`CacheError::Locked`] while a run
    /// holds it). A dry run only lists and needs no lock.
    pub fn gc(&self, live: &HashSet<Key>, dry_run: bool) -> Result<GcReport, CacheError> {
        if dry_run {
            return self.gc_inner(live, None);
        }
        let lock = self.lock_exclusive(false, |_| {})?;
        self.gc_inner(live, Some(&lock))
    }

    /// [`Cache::gc`] for a caller that already holds the lock.
    pub fn gc_locked(
        &self,
        lock: &CacheLock,
        live: &HashSet<Key>,
        dry_run: bool,
    ) -> Result<GcReport, CacheError> {
        self.gc_inner(live, if dry_run { None } else { Some(lock) })
    }

    fn gc_inner(
        &self,
        live: &HashSet<Key>,
        lock: Option<&CacheLock>,
    ) -> Result<GcReport, CacheError> {
        let mut report = GcReport {
            dry_run: lock.is_none(),
            removed: Vec::new(),
            work_areas: Vec::new(),
            kept: 0,
            bytes: 0,
        };
        for key in self.keys()? {
            if live.contains(&key) {
                report.kept += 1;
                continue;
            }
            let dir = self.entry_dir(&key);
            // Provenance for the listing only; an unreadable meta.json just
            // leaves the id unknown (the entry is removed either way).
            let meta: Option<EntryMeta> = fs::read(dir.join(META_JSON))
                .ok()
                .and_then(|b| serde_json::from_slice(&b).ok());
            let bytes = dir_size(&dir);
            if lock.is_some() {
                // Rename out of objects/ first so the entry disappears
                // atomically; a gc killed mid-delete leaves only tmp debris.
                let grave = self.root.join("tmp").join(format!("gc-{}", unique_name()));
                fs::rename(&dir, &grave).map_err(io_err(&dir))?;
                fs::remove_dir_all(&grave).map_err(io_err(&grave))?;
            }
            report.bytes += bytes;
            report.removed.push(GcEntry {
                key,
                node_id: meta.as_ref().map(|m| m.node_id.clone()),
                kind: meta.map(|m| m.kind),
                bytes,
            });
        }
        for key in self.work_area_keys()? {
            if live.contains(&key) {
                continue;
            }
            let dir = self.work_area(&key);
            let bytes = dir_size(&dir);
            if lock.is_some() {
                let grave = self.root.join("tmp").join(format!("gc-{}", unique_name()));
                fs::rename(&dir, &grave).map_err(io_err(&dir))?;
                fs::remove_dir_all(&grave).map_err(io_err(&grave))?;
            }
            report.bytes += bytes;
            report.work_areas.push(GcEntry {
                key,
                node_id: None,
                kind: None,
                bytes,
            });
        }
        Ok(report)
    }

    /// Keys of the work areas in `work/`, sorted.
    fn work_area_keys(&self) -> Result<Vec<Key>, CacheError> {
        let mut keys = key_entries(&self.root.join("work"), true)?;
        keys.sort();
        Ok(keys)
    }
}

/// The file name of node `id`'s manifest: `<blake3(id)>.json`.
pub(crate) fn manifest_file_name(id: &str) -> String {
    format!("{}.json", blake3::hash(id.as_bytes()).to_hex())
}

/// The directory name of a manifest namespace: the namespace itself when it
/// is a safe name (letters, digits, `.`, `_`, `-`, not starting with `.`),
/// otherwise `ns-` plus the first 32 hex digits of its blake3 hash, so any
/// string (a campaign title with spaces, a path) is usable.
pub fn namespace_dir(namespace: &str) -> String {
    let safe = !namespace.is_empty()
        && !namespace.starts_with('.')
        && namespace.len() <= 100
        && namespace
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'.' || b == b'_' || b == b'-');
    if safe {
        namespace.to_owned()
    } else {
        format!("ns-{}", &blake3::hash(namespace.as_bytes()).to_hex()[..32])
    }
}

/// Validates and fsyncs the listed files in `dir`, removes everything else,
/// and returns the sorted file list and the output hash.
pub(crate) fn seal_dir(dir: &Path, output: &Output) -> Result<(Vec<String>, String), CacheError> {
    let mut names = BTreeSet::new();
    for name in &output.files {
        check_file_name(name)?;
        names.insert(name.clone());
    }
    let mut hashed = Vec::with_capacity(names.len());
    for name in &names {
        let p = dir.join(name);
        let md = fs::symlink_metadata(&p).map_err(|e| CacheError::BadOutputFile {
            name: name.clone(),
            message: format!("not found in the work directory {} ({e})", dir.display()),
        })?;
        if !md.is_file() {
            return Err(CacheError::BadOutputFile {
                name: name.clone(),
                message: "not a regular file".into(),
            });
        }
        File::open(&p)
            .and_then(|f| f.sync_all())
            .map_err(io_err(&p))?;
        hashed.push((name.clone(), key::file_hash(&p).map_err(io_err(&p))?));
    }
    prune_unlisted(dir, "", &names)?;
    let h = key::output_hash(&output.value, &hashed)?;
    Ok((names.into_iter().collect(), h))
}

/// The entries of `dir` (none if it does not exist), only its
/// subdirectories with `dirs_only`.
fn entries(dir: &Path, dirs_only: bool) -> Result<Vec<PathBuf>, CacheError> {
    let rd = match fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_err(dir)(e)),
    };
    let mut out = Vec::new();
    for e in rd {
        let e = e.map_err(io_err(dir))?;
        if !dirs_only || e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            out.push(e.path());
        }
    }
    Ok(out)
}

/// The keys that entries of `dir` are named by (see [`entries`]); names
/// that are not keys are not the cache's and are left out.
fn key_entries(dir: &Path, dirs_only: bool) -> Result<Vec<Key>, CacheError> {
    Ok(entries(dir, dirs_only)?
        .iter()
        .filter_map(|p| Key::parse(&p.file_name()?.to_string_lossy()).ok())
        .collect())
}
