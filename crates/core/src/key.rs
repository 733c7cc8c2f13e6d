//! Canonical encoding of JSON values and the content keys built from it.
//!
//! # Canonical encoding (version 1)
//!
//! [`canonical_json`] writes a [`serde_json::Value`] as compact JSON with:
//!
//! * object members sorted by key (byte order of the UTF-8 key), no whitespace;
//! * strings escaped exactly as `serde_json` escapes them (`"`, `\`, control
//!   characters; everything else verbatim UTF-8);
//! * numbers normalised so that equal numbers encode equally:
//!   - an integer (`i64`/`u64`) is written in decimal (`1`, `-3`);
//!   - a float with an integral value and magnitude below 1e21 is written as
//!     that integer (`1.0` → `1`, `-0.0` → `0`, `2.5e3` → `2500`), so a YAML
//!     author writing `1` or `1.0` gets the same key;
//!   - any other float is written in Rust's shortest round-trip scientific
//!     form (`0.1` → `1e-1`, `1.5e-7` → `1.5e-7`, `1e300` → `1e300`);
//!   - NaN and ±infinity are rejected with a [`KeyError`] naming the
//!     component path (they cannot normally reach a `Value`, because
//!     `serde_json` turns them into `null`; use [`finite`] to catch that at
//!     the source).
//!
//! A node key is `blake3("demflow-key-v1\n" || canonical({"kind": kind,
//! "inputs": inputs, "resolved": resolved}))` in lower-case hex, see
//! [`node_key`]. An output hash is `blake3("demflow-output-v1\n" ||
//! canonical(value) || "\n" || for each file sorted by name: name || "\0" ||
//! blake3-hex(content) || "\n")`, see [`output_hash`].

use std::collections::BTreeMap;
use std::fmt;
use std::io;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// A content key: the lower-case hex blake3 hash (64 characters) of a node's
/// canonical key-determining inputs.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Key(String);

impl Key {
    /// Parses a 64-character lower-case hex string.
    pub fn parse(s: &str) -> Result<Key, KeyError> {
        if s.len() == 64
            && s.bytes()
                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
        {
            Ok(Key(s.to_owned()))
        } else {
            Err(KeyError::BadKey { text: s.to_owned() })
        }
    }

    /// The full hex string.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The first 12 hex digits, for tables and messages.
    pub fn short(&self) -> &str {
        &self.0[..12]
    }

    fn from_hash(h: blake3::Hash) -> Key {
        Key(h.to_hex().to_string())
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl TryFrom<String> for Key {
    type Error = KeyError;
    fn try_from(s: String) -> Result<Key, KeyError> {
        Key::parse(&s)
    }
}

impl From<Key> for String {
    fn from(k: Key) -> String {
        k.0
    }
}

/// Errors while building a canonical encoding or parsing a key.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum KeyError {
    /// A number that has no canonical encoding (NaN or infinite).
    #[error("component `{path}` holds a non-finite number ({value}); keys need finite numbers")]
    NonFinite {
        /// Dotted path of the offending value, starting with the component name.
        path: String,
        /// The value as Rust prints it.
        value: String,
    },
    /// A string that is not a 64-digit lower-case hex key.
    #[error("`{text}` is not a cache key (expected 64 lower-case hex digits)")]
    BadKey {
        /// The rejected text.
        text: String,
    },
}

/// Converts an `f64` to a JSON value, rejecting NaN and infinities (which
/// `serde_json` would otherwise silently turn into `null`). `name` is used in
/// the error.
pub fn finite(name: &str, x: f64) -> Result<Value, KeyError> {
    serde_json::Number::from_f64(x)
        .map(Value::Number)
        .ok_or_else(|| KeyError::NonFinite {
            path: name.to_owned(),
            value: x.to_string(),
        })
}

/// Writes `value` in the canonical encoding described in the module docs.
/// `path` names the value in errors (e.g. the component name).
pub fn canonical_json(value: &Value, path: &str) -> Result<String, KeyError> {
    let mut out = String::new();
    write_canonical(value, Loc::Root(path), &mut out)?;
    Ok(out)
}

/// Where a value lies in the encoded tree. Rendered into the dotted path
/// (`a.b[2]`) only for an error: building that string at every level was
/// most of the encoding's cost (it runs on every cache read, see
/// `crate::verify`).
#[derive(Clone, Copy)]
enum Loc<'a> {
    Root(&'a str),
    Key(&'a Loc<'a>, &'a str),
    Index(&'a Loc<'a>, usize),
}

impl Loc<'_> {
    fn render(&self) -> String {
        match self {
            Loc::Root(s) => (*s).to_owned(),
            Loc::Key(parent, k) => format!("{}.{k}", parent.render()),
            Loc::Index(parent, i) => format!("{}[{i}]", parent.render()),
        }
    }
}

fn write_canonical(value: &Value, loc: Loc<'_>, out: &mut String) -> Result<(), KeyError> {
    match value {
        Value::Null => out.push_str("null"),
        Value::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
        Value::Number(n) => write_number(n, loc, out)?,
        Value::String(s) => write_string(s, out),
        Value::Array(items) => {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_canonical(item, Loc::Index(&loc, i), out)?;
            }
            out.push(']');
        }
        Value::Object(map) => {
            // serde_json's map may preserve insertion order (feature
            // `preserve_order` anywhere in the build), so sort explicitly.
            let mut entries: Vec<(&String, &Value)> = map.iter().collect();
            entries.sort_by(|a, b| a.0.as_bytes().cmp(b.0.as_bytes()));
            out.push('{');
            for (i, (k, v)) in entries.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                write_string(k, out);
                out.push(':');
                write_canonical(v, Loc::Key(&loc, k), out)?;
            }
            out.push('}');
        }
    }
    Ok(())
}

fn write_string(s: &str, out: &mut String) {
    // serde_json escapes exactly `"`, `\` and control characters; a string
    // without them is written verbatim between quotes (the common case,
    // without an allocation). Otherwise reuse serde_json's escaping.
    if s.bytes().all(|b| b >= 0x20 && b != b'"' && b != b'\\') {
        out.push('"');
        out.push_str(s);
        out.push('"');
    } else {
        out.push_str(&serde_json::to_string(s).expect("serialising a str cannot fail"));
    }
}

fn write_number(n: &serde_json::Number, loc: Loc<'_>, out: &mut String) -> Result<(), KeyError> {
    use std::fmt::Write as _;
    if let Some(i) = n.as_i64() {
        let _ = write!(out, "{i}");
        return Ok(());
    }
    if let Some(u) = n.as_u64() {
        let _ = write!(out, "{u}");
        return Ok(());
    }
    let x = n.as_f64().unwrap_or(f64::NAN);
    out.push_str(&canonical_f64(x).ok_or_else(|| KeyError::NonFinite {
        path: loc.render(),
        value: n.to_string(),
    })?);
    Ok(())
}

/// Canonical text of a finite float; `None` for NaN/inf.
fn canonical_f64(x: f64) -> Option<String> {
    if !x.is_finite() {
        return None;
    }
    if x == 0.0 {
        return Some("0".to_owned());
    }
    // Below 1e21 every integral f64 has an exact decimal expansion of at most
    // 21 digits, and every i64/u64 value lies in this range, so integers and
    // integral floats that are equal print equally.
    if x.fract() == 0.0 && x.abs() < 1e21 {
        return Some(format!("{x:.0}"));
    }
    Some(format!("{x:e}"))
}

/// The content key of a node: see the module docs for the encoding.
///
/// Errors name the first component holding a non-finite number.
pub fn node_key(
    kind: &str,
    inputs: &BTreeMap<String, Value>,
    resolved: &BTreeMap<String, Value>,
) -> Result<Key, KeyError> {
    let mut text = String::from("demflow-key-v1\n{\"inputs\":");
    write_components(inputs, &mut text)?;
    text.push_str(",\"kind\":");
    write_string(kind, &mut text);
    text.push_str(",\"resolved\":");
    write_components(resolved, &mut text)?;
    text.push('}');
    Ok(Key::from_hash(blake3::hash(text.as_bytes())))
}

fn write_components(map: &BTreeMap<String, Value>, out: &mut String) -> Result<(), KeyError> {
    // BTreeMap<String, _> iterates in byte order of the keys, the same order
    // write_canonical uses for objects.
    out.push('{');
    for (i, (k, v)) in map.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        write_string(k, out);
        out.push(':');
        write_canonical(v, Loc::Root(k), out)?;
    }
    out.push('}');
    Ok(())
}

/// The hash of a node output: its JSON value plus each file's name and
/// content hash (see the module docs). `files` are `(name, blake3 hex)`.
pub fn output_hash(value: &Value, files: &[(String, String)]) -> Result<String, KeyError> {
    let mut text = String::from("demflow-output-v1\n");
    write_canonical(value, Loc::Root("value"), &mut text)?;
    text.push('\n');
    let mut files: Vec<&(String, String)> = files.iter().collect();
    files.sort();
    for (name, hash) in files {
        text.push_str(name);
        text.push('\0');
        text.push_str(hash);
        text.push('\n');
    }
    Ok(blake3::hash(text.as_bytes()).to_hex().to_string())
}

/// blake3 hex of a file's content, streamed.
pub fn file_hash(path: &Path) -> io::Result<String> {
    let mut hasher = blake3::Hasher::new();
    let mut f = std::fs::File::open(path)?;
    io::copy(&mut f, &mut hasher)?;
    Ok(hasher.finalize().to_hex().to_string())
}

/// blake3 hex of a byte string (e.g. a lab file already read into memory;
/// equal to [`file_hash`] of a file with these bytes).
pub fn bytes_hash(bytes: &[u8]) -> String {
    blake3::hash(bytes).to_hex().to_string()
}

/// blake3 hex of the canonical encoding of `value`, for callers that want a
/// short component standing for a large value.
pub fn value_hash(value: &Value, path: &str) -> Result<String, KeyError> {
    Ok(blake3::hash(canonical_json(value, path)?.as_bytes())
        .to_hex()
        .to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn comps(v: Value) -> BTreeMap<String, Value> {
        serde_json::from_value(v).unwrap()
    }

    #[test]
    fn numbers_normalise() {
        assert_eq!(canonical_json(&json!(1.0), "x").unwrap(), "1");
        assert_eq!(canonical_json(&json!(1), "x").unwrap(), "1");
        assert_eq!(canonical_json(&json!(-0.0), "x").unwrap(), "0");
        assert_eq!(canonical_json(&json!(2.5e3), "x").unwrap(), "2500");
        assert_eq!(canonical_json(&json!(0.1), "x").unwrap(), "1e-1");
        assert_eq!(canonical_json(&json!(1e300), "x").unwrap(), "1e300");
        assert_eq!(
            canonical_json(&json!(u64::MAX), "x").unwrap(),
            u64::MAX.to_string()
        );
        assert_eq!(canonical_json(&json!(-5i64), "x").unwrap(), "-5");
        // 2^60 as float and as integer are the same number.
        assert_eq!(
            canonical_json(&json!(1152921504606846976.0f64), "x").unwrap(),
            canonical_json(&json!(1152921504606846976u64), "x").unwrap()
        );
    }

    #[test]
    fn float_encoding_is_injective() {
        // Shortest round-trip formatting: parsing the canonical text gives
        // back the identical f64, so distinct floats never share a key.
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..20_000 {
            // xorshift64: arbitrary bit patterns cover subnormals, huge and
            // tiny exponents and both signs.
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let x = f64::from_bits(state);
            if !x.is_finite() {
                continue;
            }
            let text = canonical_json(&json!(x), "x").unwrap();
            let back: f64 = text.parse().unwrap();
            assert!(back == x, "{x:e} -> {text} -> {back:e}");
        }
    }

    #[test]
    fn objects_sorted_and_compact() {
        let a: Value =
            serde_json::from_str(r#"{ "b": [1, 2.0, {"z":1,"a":null}], "a": "x\"y" }"#).unwrap();
        assert_eq!(
            canonical_json(&a, "c").unwrap(),
            r#"{"a":"x\"y","b":[1,2,{"a":null,"z":1}]}"#
        );
    }

    #[test]
    fn key_ignores_order_and_int_float() {
        let k1 = node_key(
            "sim",
            &comps(json!({"a": 1, "b": {"x": 2.0, "y": [1.0, 0.5]}})),
            &comps(json!({"p": 3})),
        )
        .unwrap();
        let k2 = node_key(
            "sim",
            &comps(json!({"b": {"y": [1, 0.5], "x": 2}, "a": 1.0})),
            &comps(json!({"p": 3.0})),
        )
        .unwrap();
        assert_eq!(k1, k2);
    }

    #[test]
    fn key_changes_with_any_value() {
        let base_inputs = json!({"a": 1, "b": {"x": 2.0, "y": [1.0, 0.5]}, "s": "text"});
        let base = node_key("sim", &comps(base_inputs.clone()), &comps(json!({"p": 3}))).unwrap();
        let variants = [
            json!({"a": 2, "b": {"x": 2.0, "y": [1.0, 0.5]}, "s": "text"}),
            json!({"a": 1, "b": {"x": 2.0000000001, "y": [1.0, 0.5]}, "s": "text"}),
            json!({"a": 1, "b": {"x": 2.0, "y": [0.5, 1.0]}, "s": "text"}),
            json!({"a": 1, "b": {"x": 2.0, "y": [1.0, 0.5]}, "s": "text "}),
            json!({"a": 1, "b": {"x": 2.0, "y": [1.0, 0.5]}, "s": "text", "t": null}),
            json!({"a": "1", "b": {"x": 2.0, "y": [1.0, 0.5]}, "s": "text"}),
        ];
        for v in variants {
            let k = node_key("sim", &comps(v.clone()), &comps(json!({"p": 3}))).unwrap();
            assert_ne!(k, base, "{v}");
        }
        assert_ne!(
            node_key("fit", &comps(base_inputs.clone()), &comps(json!({"p": 3}))).unwrap(),
            base
        );
        assert_ne!(
            node_key("sim", &comps(base_inputs.clone()), &comps(json!({"p": 4}))).unwrap(),
            base
        );
        // The same component moved from inputs to resolved is a different key.
        assert_ne!(
            node_key("sim", &comps(json!({"p": 3})), &BTreeMap::new()).unwrap(),
            node_key("sim", &BTreeMap::new(), &comps(json!({"p": 3}))).unwrap()
        );
    }

    #[test]
    fn finite_rejects_nan_and_names_component() {
        let err = finite("param:ed_c", f64::NAN).unwrap_err();
        assert!(err.to_string().contains("param:ed_c"), "{err}");
        assert!(finite("x", f64::INFINITY).is_err());
        assert_eq!(finite("x", 1.5).unwrap(), json!(1.5));
    }

    #[test]
    fn strings_are_escaped_exactly_as_serde_json_does() {
        for t in [
            "plain",
            "",
            "ünïcödé ✓",
            "quote \" in",
            "back\\slash",
            "tab\tnewline\n",
            "\u{1}\u{1f}",
            "del \u{7f}",
            "/slash/",
        ] {
            let mut out = String::new();
            write_string(t, &mut out);
            assert_eq!(out, serde_json::to_string(t).unwrap(), "{t:?}");
        }
    }

    #[test]
    fn key_parse_round_trip() {
        let k = node_key("k", &BTreeMap::new(), &BTreeMap::new()).unwrap();
        assert_eq!(Key::parse(k.as_str()).unwrap(), k);
        assert!(Key::parse("abc").is_err());
        assert!(Key::parse(&k.as_str().to_uppercase()).is_err());
        let s = serde_json::to_string(&k).unwrap();
        assert_eq!(serde_json::from_str::<Key>(&s).unwrap(), k);
    }

    #[test]
    fn output_hash_depends_on_files() {
        let v = json!({"a": 1});
        let h0 = output_hash(&v, &[]).unwrap();
        let h1 = output_hash(&v, &[("f.csv".into(), bytes_hash(b"1"))]).unwrap();
        let h2 = output_hash(&v, &[("f.csv".into(), bytes_hash(b"2"))]).unwrap();
        let h3 = output_hash(&v, &[("g.csv".into(), bytes_hash(b"1"))]).unwrap();
        assert!(h0 != h1 && h1 != h2 && h1 != h3);
        assert_eq!(output_hash(&json!({"a": 1.0}), &[]).unwrap(), h0);
    }
}
