//! What a cache entry is, without any I/O: the value an evaluator computed
//! ([`Output`]), a committed entry as read back ([`CachedOutput`], its
//! [`EntryMeta`] and [`RunCost`]), a node's [`Manifest`], the names an entry
//! reserves, and the errors and [`Corruption`]s that reading one can give.
//! `cache` writes these, `verify` reads and checks them and `eval` hands
//! them to evaluators; none of those depends on another for its types.

use std::collections::BTreeMap;
use std::fmt;
use std::io;
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::graph::NodeId;
use crate::key::{Key, KeyError};

pub(crate) const OUTPUT_JSON: &str = "output.json";
pub(crate) const META_JSON: &str = "meta.json";

/// What an evaluator computed for one node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Output {
    /// The node's JSON result (what downstream nodes read).
    pub value: Value,
    /// Files the evaluator wrote into [`crate::eval::EvalContext::work_dir`], as paths
    /// relative to it (`/`-separated, no `..`, not `output.json` or
    /// `meta.json`). Anything else left in the work dir is discarded.
    pub files: Vec<String>,
}

impl Output {
    /// An output with a value and no files.
    pub fn value(value: Value) -> Output {
        Output {
            value,
            files: Vec::new(),
        }
    }
}

/// Version of the entry format written into `meta.json`. Format 2 records
/// the hash of `meta.json` in `output.json` (`meta_hash`), so that every
/// byte of an entry is covered by a recorded hash; format-1 entries are
/// still read (their `meta.json` is checked for its key and output hash
/// only).
pub const ENTRY_FORMAT: u32 = 2;

/// Errors from cache I/O and locking.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    /// A filesystem operation failed.
    #[error("cache I/O error at {}: {source}", path.display())]
    Io {
        /// The file or directory involved.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// A cache file exists but cannot be parsed.
    #[error("corrupt cache file {}: {message}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A cache object does not match its recorded hash (see
    /// [`crate::verify`]); its data was not used.
    #[error("{0}")]
    Damaged(Box<Corruption>),
    /// Another process holds the cache lock and we were asked not to wait.
    #[error("another demflow run holds the cache lock {} (wait for it to finish, or use another cache directory)", path.display())]
    Locked {
        /// The lock file.
        path: PathBuf,
    },
    /// The lock file of a cache in use is gone and the directory itself
    /// cannot be locked (NFS): see [`crate::lock`].
    #[error("the cache lock file {} is missing, and this filesystem cannot lock the cache directory itself: a demflow run that is still active may hold a lock on the deleted file, so starting now could compute alongside it. If no demflow run uses this cache, create the file again (`touch {}`) and retry", path.display(), path.display())]
    LockFileMissing {
        /// The lock file.
        path: PathBuf,
    },
    /// An evaluator listed an output file that is unusable.
    #[error("output file `{name}`: {message}")]
    BadOutputFile {
        /// The name as listed in [`Output::files`].
        name: String,
        /// Why it was rejected.
        message: String,
    },
    /// An output value could not be hashed.
    #[error(transparent)]
    Key(#[from] KeyError),
}

/// `meta.json` of an entry: provenance, not used for lookups.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EntryMeta {
    /// Entry format version ([`ENTRY_FORMAT`]).
    pub format: u32,
    /// The entry's key.
    pub key: Key,
    /// Id of the node that produced it (informational: equal keys from
    /// different ids share one entry).
    pub node_id: NodeId,
    /// Node kind.
    pub kind: String,
    /// Static inputs.
    pub inputs: BTreeMap<String, Value>,
    /// Resolved inputs.
    pub resolved: BTreeMap<String, Value>,
    /// Creation time, seconds since the Unix epoch.
    pub created_unix: u64,
    /// Wall-clock seconds the evaluation took.
    pub wall_seconds: f64,
    /// The output hash (also in `output.json`).
    pub output_hash: String,
    /// What the evaluation cost besides its wall time (entries written
    /// before cost records existed have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cost: Option<RunCost>,
}

/// What evaluating a node cost: provenance for cost models, never part of
/// a key or an output hash.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunCost {
    /// CPU seconds (user + system) of the evaluation: its share of this
    /// process's CPU time while it ran (split between the evaluations
    /// running at the same time by their threads) plus the CPU time of the
    /// child processes it waited for.
    pub cpu_seconds: f64,
    /// Worker threads the evaluation was allowed to use.
    pub threads: usize,
    /// Evaluator-defined counts (for a simulation: steps, spheres, engine).
    pub metrics: BTreeMap<String, Value>,
}

/// A complete cache entry (or, during `plan`, an uncommitted evaluation of
/// a cheap node whose `dir` is a scratch directory).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CachedOutput {
    /// The entry's key.
    pub key: Key,
    /// The node's JSON result.
    pub value: Value,
    /// Files in `dir`, relative names.
    pub files: Vec<String>,
    /// The entry directory.
    pub dir: PathBuf,
    /// Hash of `value` plus file names and contents.
    pub output_hash: String,
    /// Provenance.
    pub meta: EntryMeta,
}

impl CachedOutput {
    /// Absolute path of one of the entry's files.
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

/// The last key and inputs recorded for a node id in one namespace; `plan`
/// diffs against it to explain why a node will run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Node id.
    pub node_id: NodeId,
    /// Key of the last committed or reused result.
    pub key: Key,
    /// Node kind.
    pub kind: String,
    /// Static inputs.
    pub inputs: BTreeMap<String, Value>,
    /// Resolved inputs.
    pub resolved: BTreeMap<String, Value>,
    /// Output hash of each dependency at that time.
    pub upstream: BTreeMap<NodeId, String>,
    /// The node's own output hash.
    pub output_hash: String,
    /// When this manifest was written, seconds since the Unix epoch.
    pub updated_unix: u64,
}

/// Checks an output file name: relative, `/`-separated normal components,
/// not one of the entry's own files.
pub(crate) fn check_file_name(name: &str) -> Result<(), CacheError> {
    let bad = |message: &str| CacheError::BadOutputFile {
        name: name.to_owned(),
        message: message.to_owned(),
    };
    if name.is_empty() {
        return Err(bad("empty name"));
    }
    if name == OUTPUT_JSON || name == META_JSON {
        return Err(bad("reserved name (the cache writes this file itself)"));
    }
    if name.contains('\\') || name.contains('\0') {
        return Err(bad("use `/` as separator, no backslashes or NUL"));
    }
    for c in Path::new(name).components() {
        if !matches!(c, Component::Normal(_)) {
            return Err(bad("must be a relative path without `.`, `..` or a root"));
        }
    }
    Ok(())
}

/// What a damaged object is.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum CorruptObject {
    /// A cache entry under `objects/`.
    Entry {
        /// The entry's key (its directory name).
        key: Key,
    },
    /// A manifest under `manifests/`.
    Manifest {
        /// Its namespace directory.
        namespace: String,
    },
    /// Something in the cache that is neither (found by `cache verify`).
    Stray,
}

/// A cache object whose content does not match what its writer recorded
/// (or that cannot be read as what it claims to be).
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Corruption {
    /// Entry or manifest.
    pub object: CorruptObject,
    /// The node it belongs to: given by the reader (who knows which node it
    /// looked up) or read from the object's own metadata; `None` if neither.
    pub node_id: Option<NodeId>,
    /// The entry directory or manifest file.
    pub path: PathBuf,
    /// What is wrong, e.g. "output hash mismatch", "meta.json missing".
    pub problem: String,
    /// The hash recorded by the writer, where the problem is a mismatch.
    pub recorded: Option<String>,
    /// The hash of what is on disk now, where the problem is a mismatch.
    pub actual: Option<String>,
}

impl Corruption {
    /// Whether this is an entry directory without `output.json` (a partial
    /// entry; `put` never leaves one, so something outside removed it).
    pub fn is_partial(&self) -> bool {
        self.problem.starts_with("partial entry")
    }
}

impl fmt::Display for Corruption {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.object {
            CorruptObject::Entry { key } => write!(f, "cache entry {}", key.short())?,
            CorruptObject::Manifest { .. } => f.write_str("manifest")?,
            CorruptObject::Stray => f.write_str("stray cache file")?,
        }
        if let Some(id) = &self.node_id {
            write!(f, " of node {id}")?;
        }
        if self.object == CorruptObject::Stray {
            write!(f, ": {}", self.problem)?;
        } else {
            write!(f, " is corrupt: {}", self.problem)?;
        }
        if let (Some(r), Some(a)) = (&self.recorded, &self.actual) {
            write!(f, " (recorded {}, actual {})", short(r), short(a))?;
        }
        write!(f, " [{}]", self.path.display())
    }
}

fn short(h: &str) -> &str {
    &h[..h.len().min(16)]
}
