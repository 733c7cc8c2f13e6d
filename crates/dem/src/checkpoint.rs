//! Checked, atomic state files: what a checkpoint is written as.
//!
//! A file is a header line naming the format, a line with the blake3 hash
//! and the length of the payload, then the payload:
//!
//! ```text
//! demflow-checked-state 1
//! blake3 <64 hex digits> <payload length in bytes>
//! <payload>
//! ```
//!
//! [`write_checked`] writes it atomically (a temporary file in the same
//! directory, fsynced, renamed over the target, the directory fsynced), so
//! a process killed at any point leaves either the old file or the new one,
//! never a mixture. [`read_checked`] refuses a file whose header, length or
//! hash does not match (a truncated or damaged file), naming what is wrong:
//! a damaged checkpoint is never loaded.

use std::io::Write;
use std::path::Path;

use crate::error::DemError;

const HEADER: &str = "demflow-checked-state 1\n";

/// Writes `payload` to `path` atomically with its hash and length.
pub fn write_checked(path: &Path, payload: &[u8]) -> Result<(), DemError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(HEADER.as_bytes())?;
        writeln!(
            f,
            "blake3 {} {}",
            blake3::hash(payload).to_hex(),
            payload.len()
        )?;
        f.write_all(payload)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)?;
        // The rename is durable only once the directory is.
        std::fs::File::open(dir)?.sync_all()
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        DemError::io(path, e)
    })
}

/// Reads a file written by [`write_checked`] and returns its payload, or a
/// [`DemError::Format`] naming what does not match.
pub fn read_checked(path: &Path) -> Result<Vec<u8>, DemError> {
    let bytes = std::fs::read(path).map_err(|e| DemError::io(path, e))?;
    parse_checked(&bytes).map_err(|message| DemError::Format {
        path: path.to_path_buf(),
        message,
    })
}

/// The payload of the bytes of a checked file, or what is wrong with them.
pub fn parse_checked(bytes: &[u8]) -> Result<Vec<u8>, String> {
    let rest = bytes
        .strip_prefix(HEADER.as_bytes())
        .ok_or("not a demflow checked state file (first line is not `demflow-checked-state 1`)")?;
    let nl = rest
        .iter()
        .position(|&b| b == b'\n')
        .ok_or("the hash line is missing or unterminated")?;
    let line = std::str::from_utf8(&rest[..nl]).map_err(|_| "the hash line is not text")?;
    let payload = &rest[nl + 1..];
    let mut parts = line.split(' ');
    let (Some("blake3"), Some(hash), Some(len), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(format!(
            "the second line must read `blake3 HASH LENGTH`, found `{line}`"
        ));
    };
    let len: usize = len
        .parse()
        .map_err(|_| format!("the payload length `{len}` is not a number"))?;
    if payload.len() != len {
        return Err(format!(
            "the payload has {} bytes, the header says {len} (truncated or appended to)",
            payload.len()
        ));
    }
    let actual = blake3::hash(payload).to_hex();
    if actual.as_str() != hash {
        return Err(format!(
            "the payload's blake3 hash is {actual}, the header says {hash} (the file is damaged)"
        ));
    }
    Ok(payload.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_every_damage_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state.ckpt");
        let payload = b"{\"x\": [1, 2, 3]}".to_vec();
        write_checked(&p, &payload).unwrap();
        assert_eq!(read_checked(&p).unwrap(), payload);
        // No temporary file is left beside it.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let good = std::fs::read(&p).unwrap();
        // A flipped payload bit, a truncation, an appended byte and a
        // damaged header each fail with their own message.
        let mut flipped = good.clone();
        *flipped.last_mut().unwrap() ^= 1;
        let e = parse_checked(&flipped).unwrap_err();
        assert!(e.contains("damaged"), "{e}");
        let e = parse_checked(&good[..good.len() - 1]).unwrap_err();
        assert!(e.contains("truncated"), "{e}");
        let mut longer = good.clone();
        longer.push(b'\n');
        assert!(parse_checked(&longer).unwrap_err().contains("truncated"));
        let e = parse_checked(&good[3..]).unwrap_err();
        assert!(e.contains("not a demflow"), "{e}");
        // Rewriting replaces the file whole.
        write_checked(&p, b"second").unwrap();
        assert_eq!(read_checked(&p).unwrap(), b"second");
    }
}
