//! Verified reads: the only code that turns bytes under `objects/` and
//! `manifests/` into a [`CachedOutput`] or a [`Manifest`].
//!
//! Every read recomputes the hashes the writer recorded and compares them:
//!
//! * an entry's output hash (its value plus every listed file's name and
//!   content hash, [`key::output_hash`]) against the `output_hash` recorded in
//!   `output.json` and in `meta.json`;
//! * `meta.json`'s bytes against the `meta_hash` recorded in `output.json`
//!   (entry format 2; format-1 entries carry no meta hash, so for them only
//!   the key and output hash recorded in `meta.json` are checked);
//! * the key recorded in `meta.json` against the directory the entry lies in;
//! * a manifest's bytes against the `hash` stored in front of them
//!   (manifest format 2; format-1 manifests are read as [`ManifestRead::Legacy`]).
//!
//! A mismatch is a [`Corruption`], never a value: [`Lookup::Corrupt`] and
//! [`ManifestRead::Corrupt`] carry no data a caller could use by mistake.
//! Reads have no side effects; a lock holder moves the damaged object aside
//! with [`crate::Cache::quarantine`].

use std::fs;
use std::io;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::entry::{
    CacheError, CachedOutput, EntryMeta, META_JSON, Manifest, OUTPUT_JSON, check_file_name,
};
pub use crate::entry::{CorruptObject, Corruption};
use crate::key::{self, Key};

/// Version of the on-disk manifest wrapper (`{"format", "hash", "manifest"}`,
/// see `manifest_bytes`). Format 1 was the bare [`Manifest`] without a hash.
pub const MANIFEST_FORMAT: u32 = 2;

/// The result of a verified entry read.
#[derive(Clone, Debug)]
pub enum Lookup {
    /// A complete entry whose hashes all match.
    Hit(CachedOutput),
    /// No entry for this key.
    Absent,
    /// An entry exists but must not be used.
    Corrupt(Box<Corruption>),
}

/// The result of a verified manifest read.
#[derive(Clone, Debug)]
pub enum ManifestRead {
    /// A format-2 manifest whose hash matches.
    Found(Manifest),
    /// A format-1 manifest (written before manifests carried a hash): used
    /// for explanations only, and rewritten by the next `run` that records
    /// the node.
    Legacy(Manifest),
    /// No manifest for this node id.
    Absent,
    /// A manifest exists but must not be used.
    Corrupt(Box<Corruption>),
}

impl ManifestRead {
    /// The manifest for explanations (`Found` or `Legacy`).
    pub fn usable(&self) -> Option<&Manifest> {
        match self {
            ManifestRead::Found(m) | ManifestRead::Legacy(m) => Some(m),
            _ => None,
        }
    }
}

/// `output.json` of an entry.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct OutputRecord {
    pub value: Value,
    pub files: Vec<String>,
    pub output_hash: String,
    /// blake3 of `meta.json`'s bytes (entry format 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub meta_hash: Option<String>,
}

fn read_bytes(path: &Path) -> Result<Option<Vec<u8>>, CacheError> {
    match fs::read(path) {
        Ok(b) => Ok(Some(b)),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(CacheError::Io {
            path: path.to_path_buf(),
            source: e,
        }),
    }
}

/// Reads and verifies the entry in `dir`, which should hold `key`.
/// `node_id` names the node in a [`Corruption`] (else `meta.json`'s id).
pub(crate) fn read_entry(
    dir: &Path,
    key: &Key,
    node_id: Option<&str>,
) -> Result<Lookup, CacheError> {
    let corrupt = |node: Option<String>, problem: String, hashes: Option<(String, String)>| {
        let (recorded, actual) = hashes.unzip();
        Ok(Lookup::Corrupt(Box::new(Corruption {
            object: CorruptObject::Entry { key: key.clone() },
            node_id: node_id.map(str::to_owned).or(node),
            path: dir.to_path_buf(),
            problem,
            recorded,
            actual,
        })))
    };
    let Some(out_bytes) = read_bytes(&dir.join(OUTPUT_JSON))? else {
        return if dir.exists() {
            corrupt(None, "partial entry: output.json missing".into(), None)
        } else {
            Ok(Lookup::Absent)
        };
    };
    let meta_bytes = read_bytes(&dir.join(META_JSON))?;
    // Parse meta first (if possible) so later problems can name the node.
    let meta: Option<Result<EntryMeta, String>> = meta_bytes
        .as_ref()
        .map(|b| serde_json::from_slice(b).map_err(|e| e.to_string()));
    let meta_node = meta
        .as_ref()
        .and_then(|m| m.as_ref().ok())
        .map(|m| m.node_id.clone());
    let record: OutputRecord = match serde_json::from_slice(&out_bytes) {
        Ok(r) => r,
        Err(e) => return corrupt(meta_node, format!("output.json unreadable: {e}"), None),
    };
    let Some(meta_bytes) = meta_bytes else {
        return corrupt(meta_node, "meta.json missing".into(), None);
    };
    if let Some(recorded) = &record.meta_hash {
        let actual = key::bytes_hash(&meta_bytes);
        if &actual != recorded {
            return corrupt(
                meta_node,
                "meta.json hash mismatch".into(),
                Some((recorded.clone(), actual)),
            );
        }
    }
    let meta = match meta.expect("meta bytes were read") {
        Ok(m) => m,
        Err(e) => return corrupt(None, format!("meta.json unreadable: {e}"), None),
    };
    if &meta.key != key {
        return corrupt(
            meta_node,
            format!(
                "meta.json records key {} but the entry lies under {}",
                meta.key.short(),
                key.short()
            ),
            None,
        );
    }
    if meta.output_hash != record.output_hash {
        return corrupt(
            meta_node,
            "output hash in meta.json differs from output.json".into(),
            Some((meta.output_hash.clone(), record.output_hash.clone())),
        );
    }
    let mut hashed = Vec::with_capacity(record.files.len());
    for name in &record.files {
        if let Err(e) = check_file_name(name) {
            return corrupt(
                meta_node,
                format!("bad file name in output.json: {e}"),
                None,
            );
        }
        let p = dir.join(name);
        match key::file_hash(&p) {
            Ok(h) => hashed.push((name.clone(), h)),
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return corrupt(meta_node, format!("file {name} missing"), None);
            }
            Err(e) => return Err(CacheError::Io { path: p, source: e }),
        }
    }
    let actual = match key::output_hash(&record.value, &hashed) {
        Ok(h) => h,
        Err(e) => return corrupt(meta_node, format!("output value unhashable: {e}"), None),
    };
    if actual != record.output_hash {
        return corrupt(
            meta_node,
            "output hash mismatch".into(),
            Some((record.output_hash.clone(), actual)),
        );
    }
    Ok(Lookup::Hit(CachedOutput {
        key: key.clone(),
        value: record.value,
        files: record.files,
        dir: dir.to_path_buf(),
        output_hash: record.output_hash,
        meta,
    }))
}

const MANIFEST_HEAD: &str = "{\"format\":2,\"hash\":\"";
const MANIFEST_MID: &str = "\",\"manifest\":";

/// The bytes of a format-2 manifest file for `m`:
/// `{"format":2,"hash":"<blake3 of M>","manifest":M}` with `M` the manifest's
/// pretty JSON. The hash covers `M`'s exact bytes, so that a reader checks
/// it without re-encoding anything and every changed byte is caught.
pub(crate) fn manifest_bytes(m: &Manifest) -> Result<Vec<u8>, CacheError> {
    let body = serde_json::to_vec_pretty(m).expect("manifest serialises");
    let mut out = Vec::with_capacity(body.len() + 100);
    out.extend_from_slice(MANIFEST_HEAD.as_bytes());
    out.extend_from_slice(key::bytes_hash(&body).as_bytes());
    out.extend_from_slice(MANIFEST_MID.as_bytes());
    out.extend_from_slice(&body);
    out.extend_from_slice(b"}\n");
    Ok(out)
}

/// Splits a format-2 manifest file into (recorded hash, body), or `None`
/// if it does not have that layout.
fn split_manifest(bytes: &[u8]) -> Option<(&str, &[u8])> {
    let rest = bytes.strip_prefix(MANIFEST_HEAD.as_bytes())?;
    let (hash, rest) = (rest.get(..64)?, rest.get(64..)?);
    let hash = std::str::from_utf8(hash).ok()?;
    let body = rest
        .strip_prefix(MANIFEST_MID.as_bytes())?
        .strip_suffix(b"}\n")?;
    Some((hash, body))
}

/// Reads and verifies the manifest file at `path`. `expect_id` is the node
/// id the caller looked up (a manifest naming another id is corrupt), or
/// `None` to accept any id (fsck, which checks the file name instead).
pub(crate) fn read_manifest_file(
    path: &Path,
    namespace: &str,
    expect_id: Option<&str>,
) -> Result<ManifestRead, CacheError> {
    let Some(bytes) = read_bytes(path)? else {
        return Ok(ManifestRead::Absent);
    };
    let corrupt = |node: Option<String>, problem: String, hashes: Option<(String, String)>| {
        let (recorded, actual) = hashes.unzip();
        Ok(ManifestRead::Corrupt(Box::new(Corruption {
            object: CorruptObject::Manifest {
                namespace: namespace.to_owned(),
            },
            node_id: expect_id.map(str::to_owned).or(node),
            path: path.to_path_buf(),
            problem,
            recorded,
            actual,
        })))
    };
    // Format 1 was the bare manifest: a JSON object without `format`.
    let (body, hashes) = match split_manifest(&bytes) {
        Some((recorded, body)) => (body, Some((recorded.to_owned(), key::bytes_hash(body)))),
        None => {
            let legacy = serde_json::from_slice::<Value>(&bytes)
                .is_ok_and(|v| v.is_object() && v.get("format").is_none());
            if !legacy {
                return corrupt(None, "not a manifest (damaged header)".into(), None);
            }
            (&bytes[..], None)
        }
    };
    let legacy = hashes.is_none();
    let m: Manifest = match serde_json::from_slice(body) {
        Ok(m) => m,
        Err(e) => return corrupt(None, format!("unreadable: {e}"), None),
    };
    if let Some((recorded, actual)) = hashes
        && recorded != actual
    {
        return corrupt(
            Some(m.node_id.clone()),
            "manifest hash mismatch".into(),
            Some((recorded, actual)),
        );
    }
    if let Some(id) = expect_id
        && m.node_id != id
    {
        return corrupt(
            Some(m.node_id.clone()),
            format!("records node id {} instead of {id}", m.node_id),
            None,
        );
    }
    Ok(if legacy {
        ManifestRead::Legacy(m)
    } else {
        ManifestRead::Found(m)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn manifest() -> Manifest {
        Manifest {
            node_id: "sim/x".into(),
            key: Key::parse(&"ab".repeat(32)).unwrap(),
            kind: "sim".into(),
            inputs: BTreeMap::new(),
            resolved: BTreeMap::from([("param:x".to_string(), serde_json::json!(0.5))]),
            upstream: BTreeMap::new(),
            output_hash: "cd".repeat(32),
            updated_unix: 1,
        }
    }

    #[test]
    fn manifests_verify_every_byte_and_read_format_1() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.json");
        let good = manifest_bytes(&manifest()).unwrap();
        // Still one JSON document.
        let v: Value = serde_json::from_slice(&good).unwrap();
        assert_eq!(v["manifest"]["node_id"], "sim/x");
        fs::write(&p, &good).unwrap();
        assert!(matches!(
            read_manifest_file(&p, "ns", Some("sim/x")).unwrap(),
            ManifestRead::Found(m) if m == manifest()
        ));
        // Another node's manifest under this name.
        assert!(matches!(
            read_manifest_file(&p, "ns", Some("sim/y")).unwrap(),
            ManifestRead::Corrupt(_)
        ));
        // Every single-byte change is caught, in the header and the body,
        // including whitespace that would leave the JSON equivalent.
        for at in [0, 5, 30, 100, good.len() / 2, good.len() - 2] {
            let mut bad = good.clone();
            bad[at] = if bad[at] == b' ' { b'\t' } else { b' ' };
            fs::write(&p, &bad).unwrap();
            match read_manifest_file(&p, "ns", Some("sim/x")).unwrap() {
                ManifestRead::Corrupt(c) => assert_eq!(c.node_id.as_deref(), Some("sim/x")),
                other => panic!("byte {at}: {other:?}"),
            }
        }
        // Format 1: the bare manifest, readable but unverified.
        fs::write(&p, serde_json::to_vec_pretty(&manifest()).unwrap()).unwrap();
        assert!(matches!(
            read_manifest_file(&p, "ns", Some("sim/x")).unwrap(),
            ManifestRead::Legacy(_)
        ));
    }
}
