//! The bytes a lab test is processed from, read once.
//!
//! A caller that keys results by file content (the CLI's cache) hashes the
//! bytes of a [`LabInput`] and processes the same value, so the result it
//! stores always belongs to the content its key names: nothing re-reads a
//! file between hashing and parsing.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::{LabError, LabTest};

/// Largest input file read, in bytes (256 MiB). Lab CSVs are kilobytes; a
/// raw shear-force series logged at 100 Hz for an hour is about 10 MB. The
/// limit only turns a wrong path (a disk image, a log that never ends) into
/// a prompt error instead of a read that exhausts memory.
pub const MAX_INPUT_BYTES: u64 = 256 << 20;

/// Why [`read_input_file`] refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum InputFileError {
    /// Not found, unreadable, ...
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// A directory, device, FIFO or socket: reading it could block forever
    /// or never end.
    #[error("not a regular file ({0}); give the path of a data file")]
    NotRegular(&'static str),
    /// Larger than [`MAX_INPUT_BYTES`].
    #[error("larger than the {} MiB limit for input files", MAX_INPUT_BYTES >> 20)]
    TooLarge,
}

#[cfg(unix)]
fn file_type_name(t: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if t.is_dir() {
        "a directory"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a plain file"
    }
}

#[cfg(not(unix))]
fn file_type_name(t: std::fs::FileType) -> &'static str {
    if t.is_dir() {
        "a directory"
    } else {
        "not a plain file"
    }
}

/// Read a whole input file: regular files only (following symlinks), at
/// most [`MAX_INPUT_BYTES`]. The type is checked before opening (opening a
/// FIFO blocks until a writer appears) and again on the opened file.
pub fn read_input_file(path: &Path) -> Result<Vec<u8>, InputFileError> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(InputFileError::NotRegular(file_type_name(meta.file_type())));
    }
    let f = std::fs::File::open(path)?;
    let meta = f.metadata()?;
    if !meta.is_file() {
        return Err(InputFileError::NotRegular(file_type_name(meta.file_type())));
    }
    if meta.len() > MAX_INPUT_BYTES {
        return Err(InputFileError::TooLarge);
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // A file that grows while it is read stops at the limit too.
    f.take(MAX_INPUT_BYTES + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        return Err(InputFileError::TooLarge);
    }
    Ok(bytes)
}

/// Every file one lab test reads, by the path written in the campaign,
/// with its bytes as read once.
#[derive(Debug, Clone, PartialEq)]
pub struct LabInput {
    base_dir: PathBuf,
    files: BTreeMap<PathBuf, Arc<[u8]>>,
}

impl LabInput {
    /// Read every file of `test` ([`LabTest::files`], relative to
    /// `base_dir`, the campaign's directory).
    pub fn read(test: &LabTest, base_dir: &Path) -> Result<LabInput, LabError> {
        let mut files = BTreeMap::new();
        for rel in test.files() {
            let resolved = base_dir.join(rel);
            let bytes = read_input_file(&resolved).map_err(|e| match e {
                InputFileError::Io(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    LabError::MissingFile {
                        path: rel.to_path_buf(),
                        resolved: resolved.clone(),
                    }
                }
                InputFileError::Io(source) => LabError::Io {
                    path: resolved.clone(),
                    source,
                },
                other => LabError::Refused {
                    path: resolved.clone(),
                    reason: other.to_string(),
                },
            })?;
            files.insert(rel.to_path_buf(), Arc::from(bytes));
        }
        Ok(LabInput {
            base_dir: base_dir.to_path_buf(),
            files,
        })
    }

    /// An input from bytes already in memory (tests, fuzzing); `files`
    /// maps the paths as written in the test to their content.
    pub fn from_bytes(
        base_dir: &Path,
        files: impl IntoIterator<Item = (PathBuf, Vec<u8>)>,
    ) -> LabInput {
        LabInput {
            base_dir: base_dir.to_path_buf(),
            files: files.into_iter().map(|(p, b)| (p, Arc::from(b))).collect(),
        }
    }

    /// The files, by the path written in the campaign, with their bytes.
    pub fn files(&self) -> impl Iterator<Item = (&Path, &[u8])> {
        self.files.iter().map(|(p, b)| (p.as_path(), &**b))
    }

    /// The bytes of `rel` and its resolved path (for messages).
    pub(crate) fn get(&self, rel: &Path) -> Result<(PathBuf, &[u8]), LabError> {
        let resolved = self.base_dir.join(rel);
        match self.files.get(rel) {
            Some(b) => Ok((resolved, b)),
            None => Err(LabError::MissingFile {
                path: rel.to_path_buf(),
                resolved,
            }),
        }
    }
}
