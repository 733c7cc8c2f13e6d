//! `demflow cache verify`: walks the whole cache and reports every object
//! that a reader would refuse, plus what belongs to nothing.
//!
//! * **corrupt**: an entry or manifest that fails verification (see
//!   [`crate::verify`]), or a manifest stored under another node's name;
//! * **partial**: an entry directory in `objects/` without `output.json`,
//!   and what killed runs left in `tmp/` (unlocked work directories, temp
//!   manifests; only examined while no run holds the cache);
//! * **orphaned**: anything under `objects/` or `manifests/` that is not an
//!   entry or a manifest (stray files, misplaced or misnamed directories,
//!   files in an entry that its `output.json` does not list).
//!
//! [`Cache::verify`] only reads. [`Cache::repair`] (with the lock) moves
//! every finding into `quarantine/` (the stale `tmp/` debris was already
//! removed when the lock was taken, as every `run` does).

use std::collections::BTreeSet;
use std::fs::{self, File};
use std::io;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::cache::{Cache, CacheError, CacheLock, manifest_file_name};
use crate::entry::{CorruptObject, Corruption, META_JSON, OUTPUT_JSON};
use crate::graph::NodeId;
use crate::key::Key;
use crate::verify::{self, Lookup, ManifestRead};

/// The class of a [`Finding`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FindingKind {
    /// Fails verification.
    Corrupt,
    /// An incomplete entry or build.
    Partial,
    /// Belongs to no entry or manifest.
    Orphaned,
}

impl FindingKind {
    /// "corrupt", "partial", "orphaned".
    pub fn word(self) -> &'static str {
        match self {
            FindingKind::Corrupt => "corrupt",
            FindingKind::Partial => "partial",
            FindingKind::Orphaned => "orphaned",
        }
    }
}

/// One problem [`Cache::verify`] found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Finding {
    /// Its class.
    pub kind: FindingKind,
    /// What is wrong and where (the object, node and hashes where known).
    pub corruption: Corruption,
}

/// What [`Cache::verify`] found.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct VerifyReport {
    /// Entries whose hashes all match.
    pub entries_ok: usize,
    /// Manifests whose hashes match.
    pub manifests_ok: usize,
    /// Format-1 manifests (no hash to check; the next `run` rewrites them).
    pub legacy_manifests: usize,
    /// `tmp/` items left alone because a live process owns them.
    pub in_progress: usize,
    /// Whether a run held the cache lock, so `tmp/`'s loose files were not
    /// judged.
    pub run_active: bool,
    /// Objects quarantined earlier (by runs or repairs), for information.
    pub quarantined: usize,
    /// Every problem, in walk order.
    pub findings: Vec<Finding>,
}

impl VerifyReport {
    /// Whether nothing is wrong.
    pub fn is_clean(&self) -> bool {
        self.findings.is_empty()
    }
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> CacheError + '_ {
    move |source| CacheError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn read_dir_sorted(dir: &Path) -> Result<Vec<fs::DirEntry>, CacheError> {
    let rd = match fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_err(dir)(e)),
    };
    let mut v: Vec<fs::DirEntry> = rd.collect::<Result<_, _>>().map_err(io_err(dir))?;
    v.sort_by_key(|e| e.file_name());
    Ok(v)
}

fn stray(path: PathBuf, problem: &str, key: Option<Key>, node_id: Option<NodeId>) -> Finding {
    Finding {
        kind: FindingKind::Orphaned,
        corruption: Corruption {
            object: match key {
                Some(key) => CorruptObject::Entry { key },
                None => CorruptObject::Stray,
            },
            node_id,
            path,
            problem: problem.to_owned(),
            recorded: None,
            actual: None,
        },
    }
}

/// Relative names of every regular file (or other non-directory) under
/// `dir`, `/`-separated.
fn all_files(dir: &Path, rel: &str, out: &mut Vec<String>) -> Result<(), CacheError> {
    for e in read_dir_sorted(dir)? {
        let name = e.file_name().to_string_lossy().into_owned();
        let relname = if rel.is_empty() {
            name
        } else {
            format!("{rel}/{name}")
        };
        if e.file_type().map_err(io_err(&e.path()))?.is_dir() {
            all_files(&e.path(), &relname, out)?;
        } else {
            out.push(relname);
        }
    }
    Ok(())
}

fn is_shard_name(s: &str) -> bool {
    s.len() == 2
        && s.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

/// Whether the cache directory's lock is held by someone (a run).
fn run_active(root: &Path) -> bool {
    let Ok(d) = File::open(root) else {
        return false;
    };
    matches!(d.try_lock(), Err(fs::TryLockError::WouldBlock))
}

impl Cache {
    /// Walks the whole cache and verifies every entry and manifest (see the
    /// module docs). Reads only.
    pub fn verify(&self) -> Result<VerifyReport, CacheError> {
        let mut r = VerifyReport::default();
        self.verify_objects(&mut r)?;
        self.verify_manifests(&mut r)?;
        self.verify_tmp(&mut r)?;
        r.quarantined = read_dir_sorted(&self.quarantine_dir())?.len();
        Ok(r)
    }

    fn verify_objects(&self, r: &mut VerifyReport) -> Result<(), CacheError> {
        for shard in read_dir_sorted(&self.root().join("objects"))? {
            let sp = shard.path();
            let sname = shard.file_name().to_string_lossy().into_owned();
            if !shard.file_type().map_err(io_err(&sp))?.is_dir() || !is_shard_name(&sname) {
                r.findings
                    .push(stray(sp, "not an entry shard directory", None, None));
                continue;
            }
            for e in read_dir_sorted(&sp)? {
                let p = e.path();
                let name = e.file_name().to_string_lossy().into_owned();
                let key = match Key::parse(&name) {
                    Ok(k) if k.as_str().starts_with(&sname) => k,
                    Ok(_) => {
                        r.findings
                            .push(stray(p, "entry in the wrong shard directory", None, None));
                        continue;
                    }
                    Err(_) => {
                        r.findings
                            .push(stray(p, "name is not an entry key", None, None));
                        continue;
                    }
                };
                if !e.file_type().map_err(io_err(&p))?.is_dir() {
                    r.findings
                        .push(stray(p, "an entry key that is not a directory", None, None));
                    continue;
                }
                match verify::read_entry(&p, &key, None)? {
                    Lookup::Hit(o) => {
                        r.entries_ok += 1;
                        let listed: BTreeSet<&str> = o
                            .files
                            .iter()
                            .map(String::as_str)
                            .chain([OUTPUT_JSON, META_JSON])
                            .collect();
                        let mut files = Vec::new();
                        all_files(&p, "", &mut files)?;
                        for f in files.iter().filter(|f| !listed.contains(f.as_str())) {
                            r.findings.push(stray(
                                p.join(f),
                                "file not listed in the entry's output.json",
                                Some(key.clone()),
                                Some(o.meta.node_id.clone()),
                            ));
                        }
                    }
                    Lookup::Corrupt(c) => r.findings.push(Finding {
                        kind: if c.is_partial() {
                            FindingKind::Partial
                        } else {
                            FindingKind::Corrupt
                        },
                        corruption: *c,
                    }),
                    // Removed while we walked.
                    Lookup::Absent => {}
                }
            }
        }
        Ok(())
    }

    fn verify_manifests(&self, r: &mut VerifyReport) -> Result<(), CacheError> {
        for ns in read_dir_sorted(&self.root().join("manifests"))? {
            let np = ns.path();
            let nsname = ns.file_name().to_string_lossy().into_owned();
            if !ns.file_type().map_err(io_err(&np))?.is_dir() {
                r.findings
                    .push(stray(np, "not a manifest namespace directory", None, None));
                continue;
            }
            for e in read_dir_sorted(&np)? {
                let p = e.path();
                let name = e.file_name().to_string_lossy().into_owned();
                if !name.ends_with(".json") || !e.file_type().map_err(io_err(&p))?.is_file() {
                    r.findings.push(stray(p, "not a manifest file", None, None));
                    continue;
                }
                match verify::read_manifest_file(&p, &nsname, None)? {
                    ManifestRead::Found(m) | ManifestRead::Legacy(m)
                        if manifest_file_name(&m.node_id) != name =>
                    {
                        r.findings.push(Finding {
                            kind: FindingKind::Corrupt,
                            corruption: Corruption {
                                object: CorruptObject::Manifest {
                                    namespace: nsname.clone(),
                                },
                                node_id: Some(m.node_id.clone()),
                                path: p,
                                problem: format!(
                                    "stored under another node's name (expected {})",
                                    manifest_file_name(&m.node_id)
                                ),
                                recorded: None,
                                actual: None,
                            },
                        });
                    }
                    ManifestRead::Found(_) => r.manifests_ok += 1,
                    ManifestRead::Legacy(_) => r.legacy_manifests += 1,
                    ManifestRead::Corrupt(c) => r.findings.push(Finding {
                        kind: FindingKind::Corrupt,
                        corruption: *c,
                    }),
                    ManifestRead::Absent => {}
                }
            }
        }
        Ok(())
    }

    fn verify_tmp(&self, r: &mut VerifyReport) -> Result<(), CacheError> {
        r.run_active = run_active(self.root());
        for e in read_dir_sorted(&self.root().join("tmp"))? {
            let p = e.path();
            let partial = |problem: &str| Finding {
                kind: FindingKind::Partial,
                corruption: Corruption {
                    object: CorruptObject::Stray,
                    node_id: None,
                    path: p.clone(),
                    problem: problem.to_owned(),
                    recorded: None,
                    actual: None,
                },
            };
            if e.file_type().map_err(io_err(&p))?.is_dir() {
                // A live work directory is locked by its owner (see
                // `Cache::new_work_dir`).
                let live = File::open(&p)
                    .map(|d| matches!(d.try_lock(), Err(fs::TryLockError::WouldBlock)))
                    .unwrap_or(false);
                if live {
                    r.in_progress += 1;
                } else {
                    r.findings
                        .push(partial("unfinished build left by a killed process"));
                }
            } else if r.run_active {
                // A manifest the running holder is writing right now.
                r.in_progress += 1;
            } else {
                r.findings
                    .push(partial("temp file left by a killed process"));
            }
        }
        Ok(())
    }

    /// With the lock held: verifies the cache again and moves every finding
    /// outside `tmp/` into `quarantine/` (`tmp/` debris was removed when the
    /// lock was taken). Returns the report of that verification and, per
    /// finding, where it went.
    pub fn repair(
        &self,
        lock: &CacheLock,
    ) -> Result<(VerifyReport, Vec<Option<PathBuf>>), CacheError> {
        self.clean_tmp(lock)?;
        let report = self.verify()?;
        let mut moved = Vec::with_capacity(report.findings.len());
        for f in &report.findings {
            moved.push(self.quarantine(lock, &f.corruption)?);
        }
        Ok((report, moved))
    }
}
