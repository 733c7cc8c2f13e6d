//! No import circle between the files of a crate.
//!
//! Parses every `src/` file of every crate of the workspace (and of the
//! `demflow` crate itself), finds the module paths it refers to (`use`
//! trees, and `crate::`/`super::`/`self::`/child-module paths in code),
//! resolves each to the file that defines the named item (following `pub
//! use` re-exports, which are facades and no dependency of their own), and
//! fails on any cycle of the resulting file graph, naming each file of the
//! cycle and the line that makes each edge. A file that declares a module
//! does not depend on it by declaring it; comments, strings and doc links
//! are not references.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A token of Rust source, comments and literals removed.
#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Punct(char),
    /// `::`
    Sep,
}

/// Tokens with their 1-based line numbers.
fn tokenize(src: &str) -> Vec<(Tok, usize)> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let (mut i, mut line) = (0, 1);
    while i < b.len() {
        let c = b[i];
        if c == b'\n' {
            line += 1;
            i += 1;
        } else if c.is_ascii_whitespace() {
            i += 1;
        } else if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    if b[i] == b'\n' {
                        line += 1;
                    }
                    i += 1;
                }
            }
        } else if c == b'r' && (b.get(i + 1) == Some(&b'"') || b.get(i + 1) == Some(&b'#')) && {
            let mut j = i + 1;
            while b.get(j) == Some(&b'#') {
                j += 1;
            }
            b.get(j) == Some(&b'"')
        } {
            // Raw string r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b[j] == b'#' {
                hashes += 1;
                j += 1;
            }
            j += 1;
            loop {
                if j >= b.len() {
                    break;
                }
                if b[j] == b'\n' {
                    line += 1;
                }
                if b[j] == b'"'
                    && b[j + 1..]
                        .iter()
                        .take(hashes)
                        .filter(|&&h| h == b'#')
                        .count()
                        == hashes
                {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            i = j;
        } else if c == b'"' || (c == b'b' && b.get(i + 1) == Some(&b'"')) {
            let mut j = if c == b'b' { i + 2 } else { i + 1 };
            while j < b.len() && b[j] != b'"' {
                if b[j] == b'\\' {
                    j += 1;
                }
                if j < b.len() && b[j] == b'\n' {
                    line += 1;
                }
                j += 1;
            }
            i = j + 1;
        } else if c == b'\'' {
            // A char literal ('a', '\n', '\u{..}') or a lifetime ('a).
            if b.get(i + 1) == Some(&b'\\') {
                // Skip the backslash and the escaped character ('\'').
                let mut j = i + 3;
                while j < b.len() && b[j] != b'\'' {
                    j += 1;
                }
                i = j + 1;
            } else {
                let ch_len = src[i + 1..].chars().next().map_or(1, char::len_utf8);
                if b.get(i + 1 + ch_len) == Some(&b'\'') {
                    i += 2 + ch_len;
                } else {
                    i += 1; // lifetime: the identifier follows
                }
            }
        } else if c == b'_' || c.is_ascii_alphabetic() || c >= 0x80 {
            let start = i;
            while i < b.len() && (b[i] == b'_' || b[i].is_ascii_alphanumeric() || b[i] >= 0x80) {
                i += 1;
            }
            out.push((Tok::Ident(src[start..i].to_string()), line));
        } else if c.is_ascii_digit() {
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_' || b[i] == b'.') {
                // `1..2` is a range, not a number.
                if b[i] == b'.' && b.get(i + 1) == Some(&b'.') {
                    break;
                }
                i += 1;
            }
        } else if b[i..].starts_with(b"::") {
            out.push((Tok::Sep, line));
            i += 2;
        } else {
            out.push((Tok::Punct(c as char), line));
            i += 1;
        }
    }
    out
}

/// One source file of a crate.
#[derive(Debug, Default)]
struct FileMod {
    /// File modules it declares (`mod x;`), by name.
    children: BTreeSet<String>,
    /// `pub use` re-exports: exported name → the path it names.
    reexports: BTreeMap<String, Vec<String>>,
    /// `pub use path::*` re-exports: the modules whose items this one
    /// exports.
    glob_reexports: Vec<Vec<String>>,
    /// Names of the items the file defines at its top level.
    defines: BTreeSet<String>,
    /// Referenced paths, absolute from the crate root, with their line.
    refs: Vec<(Vec<String>, usize)>,
}

/// Expands the `use` tree starting at `toks[i]` (after `use`) into
/// `(path, name it binds, line)`; returns the index after the `;`.
fn use_tree(toks: &[(Tok, usize)], i: usize, out: &mut Vec<(Vec<String>, String, usize)>) -> usize {
    let mut i = use_tree_item(toks, i, Vec::new(), out);
    while i < toks.len() && toks[i].0 != Tok::Punct(';') {
        i += 1;
    }
    i + 1
}

/// One item of a `{...}` group: ends before `,` or `}`.
fn use_tree_item(
    toks: &[(Tok, usize)],
    mut i: usize,
    prefix: Vec<String>,
    out: &mut Vec<(Vec<String>, String, usize)>,
) -> usize {
    let mut path = prefix;
    loop {
        match toks.get(i).map(|t| &t.0) {
            Some(Tok::Ident(id)) if id == "as" => {
                if let Some((Tok::Ident(alias), line)) = toks.get(i + 1) {
                    let last = out.pop().map(|(p, _, _)| p).unwrap_or_default();
                    out.push((last, alias.clone(), *line));
                }
                i += 2;
            }
            Some(Tok::Ident(id)) => {
                path.push(id.clone());
                let line = toks[i].1;
                i += 1;
                if toks.get(i).map(|t| &t.0) != Some(&Tok::Sep) {
                    let name = path.last().cloned().unwrap_or_default();
                    out.push((path.clone(), name, line));
                }
            }
            Some(Tok::Sep) => i += 1,
            Some(Tok::Punct('*')) => {
                out.push((path.clone(), "*".into(), toks[i].1));
                i += 1;
            }
            Some(Tok::Punct('{')) => {
                i += 1;
                loop {
                    i = use_tree_item(toks, i, path.clone(), out);
                    match toks.get(i).map(|t| &t.0) {
                        Some(Tok::Punct(',')) => {
                            i += 1;
                            if toks.get(i).map(|t| &t.0) == Some(&Tok::Punct('}')) {
                                i += 1;
                                break;
                            }
                        }
                        Some(Tok::Punct('}')) => {
                            i += 1;
                            break;
                        }
                        _ => return i,
                    }
                }
                return i;
            }
            _ => return i,
        }
    }
}

/// Makes a path absolute: `crate::`, `super::`, `self::` and child-module
/// names are resolved against module `at`; anything else (std, other
/// crates, local names) gives `None`.
fn absolute(path: &[String], at: &[String], children: &BTreeSet<String>) -> Option<Vec<String>> {
    let first = path.first()?;
    let mut base: Vec<String>;
    let mut rest = &path[..];
    match first.as_str() {
        "crate" => {
            base = Vec::new();
            rest = &path[1..];
        }
        "self" => {
            base = at.to_vec();
            rest = &path[1..];
        }
        "super" => {
            base = at.to_vec();
            while rest.first().map(String::as_str) == Some("super") {
                base.pop()?;
                rest = &rest[1..];
            }
        }
        name if children.contains(name) => base = at.to_vec(),
        _ => return None,
    }
    for seg in rest {
        if seg != "self" {
            base.push(seg.clone());
        }
    }
    Some(base)
}

/// Parses one file: its declared modules, re-exports and references.
/// `inline` tracks `mod x { .. }` blocks, whose `super` is this file.
fn parse_file(src: &str, path: Vec<String>) -> FileMod {
    let toks = tokenize(src);
    let mut m = FileMod::default();
    // First pass: file modules declared and items defined at the top level.
    let mut depth = 0usize;
    for w in toks.windows(3) {
        match &w[0].0 {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => depth = depth.saturating_sub(1),
            Tok::Ident(k) if k == "mod" && depth == 0 => {
                if let (Tok::Ident(name), Tok::Punct(';')) = (&w[1].0, &w[2].0) {
                    m.children.insert(name.clone());
                }
            }
            Tok::Ident(k)
                if depth == 0
                    && matches!(
                        k.as_str(),
                        "fn" | "struct" | "enum" | "const" | "static" | "type" | "trait" | "union"
                    ) =>
            {
                if let Tok::Ident(name) = &w[1].0 {
                    m.defines.insert(name.clone());
                }
            }
            _ => {}
        }
    }
    // Second pass: references, with the module path of any inline module.
    let mut at = path.clone();
    let mut inline_stack: Vec<usize> = Vec::new(); // brace depth at which each inline mod opened
    let mut depth = 0usize;
    let mut i = 0;
    while i < toks.len() {
        let tok = &toks[i].0;
        match tok {
            Tok::Punct('{') => {
                depth += 1;
                i += 1;
            }
            Tok::Punct('}') => {
                if inline_stack.last() == Some(&depth) {
                    inline_stack.pop();
                    at.pop();
                }
                depth = depth.saturating_sub(1);
                i += 1;
            }
            Tok::Ident(k) if k == "mod" => {
                if let (Some((Tok::Ident(name), _)), Some((Tok::Punct('{'), _))) =
                    (toks.get(i + 1), toks.get(i + 2))
                {
                    at.push(name.clone());
                    depth += 1;
                    inline_stack.push(depth);
                    i += 3;
                } else {
                    i += 2;
                }
            }
            Tok::Ident(k) if k == "use" => {
                // `pub use` (any visibility) re-exports; a plain `use` imports.
                let is_pub = (1..=4).any(|back| {
                    i >= back
                        && matches!(&toks[i - back].0, Tok::Ident(p) if p == "pub")
                        && toks[i - back + 1..i].iter().all(|t| {
                            !matches!(t.0, Tok::Punct(';') | Tok::Punct('}') | Tok::Punct('{'))
                        })
                });
                let mut items = Vec::new();
                let end = use_tree(&toks, i + 1, &mut items);
                let children = if at == path {
                    m.children.clone()
                } else {
                    BTreeSet::new()
                };
                for (p, alias, line) in items {
                    let Some(abs) = absolute(&p, &at, &children) else {
                        continue;
                    };
                    if is_pub && at == path && alias == "*" {
                        m.glob_reexports.push(abs);
                    } else if is_pub && at == path {
                        m.reexports.insert(alias, abs);
                    } else {
                        m.refs.push((abs, line));
                    }
                }
                i = end.max(i + 1);
            }
            Tok::Ident(first) => {
                // A path in code: `crate::a::b`, `super::x`, `child::f`.
                let prev_is_sep = i > 0 && toks[i - 1].0 == Tok::Sep;
                if !prev_is_sep && toks.get(i + 1).map(|t| &t.0) == Some(&Tok::Sep) {
                    let mut p = vec![first.clone()];
                    let line = toks[i].1;
                    let mut j = i + 1;
                    while toks.get(j).map(|t| &t.0) == Some(&Tok::Sep) {
                        match toks.get(j + 1) {
                            Some((Tok::Ident(s), _)) => {
                                p.push(s.clone());
                                j += 2;
                            }
                            _ => break,
                        }
                    }
                    let children = if at == path {
                        m.children.clone()
                    } else {
                        BTreeSet::new()
                    };
                    if let Some(abs) = absolute(&p, &at, &children) {
                        m.refs.push((abs, line));
                    }
                    i = j;
                } else {
                    i += 1;
                }
            }
            _ => i += 1,
        }
    }
    m
}

/// The files of one crate, by module path.
struct Crate {
    name: String,
    files: BTreeMap<Vec<String>, (PathBuf, FileMod)>,
}

fn load_crate(name: &str, root_file: &Path) -> Crate {
    let mut files = BTreeMap::new();
    let mut todo = vec![(root_file.to_path_buf(), Vec::<String>::new())];
    while let Some((file, path)) = todo.pop() {
        let src =
            std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let m = parse_file(&src, path.clone());
        // Children of `x.rs` live in `x/`; of `lib.rs`, `main.rs`, `mod.rs` beside it.
        let dir = match file.file_name().and_then(|f| f.to_str()) {
            Some("lib.rs" | "main.rs" | "mod.rs") => file.parent().unwrap().to_path_buf(),
            _ => file.with_extension(""),
        };
        for child in &m.children {
            let flat = dir.join(format!("{child}.rs"));
            let nested = dir.join(child).join("mod.rs");
            let found = if flat.is_file() { flat } else { nested };
            if found.is_file() {
                let mut p = path.clone();
                p.push(child.clone());
                todo.push((found, p));
            }
        }
        files.insert(path, (file, m));
    }
    Crate {
        name: name.to_string(),
        files,
    }
}

impl Crate {
    /// The file that defines what `path` names: the deepest file module on
    /// the path, then through its re-exports (at most a few hops).
    fn resolve(&self, path: &[String]) -> Vec<String> {
        let mut path = path.to_vec();
        for _ in 0..8 {
            let mut module = Vec::new();
            let mut k = 0;
            while k < path.len() {
                let mut next = module.clone();
                next.push(path[k].clone());
                if self.files.contains_key(&next) {
                    module = next;
                    k += 1;
                } else {
                    break;
                }
            }
            let Some(item) = path.get(k) else {
                return module;
            };
            let file = self.files.get(&module).map(|(_, m)| m);
            // A glob re-export (`pub use data::*`) exports what its source defines.
            let via_glob = file
                .filter(|m| !m.defines.contains(item) && !m.reexports.contains_key(item))
                .and_then(|m| {
                    m.glob_reexports.iter().find(|g| {
                        self.files
                            .get(*g)
                            .is_some_and(|(_, s)| s.defines.contains(item))
                    })
                })
                .map(|g| {
                    let mut t = g.clone();
                    t.push(item.clone());
                    t
                });
            match file
                .and_then(|m| m.reexports.get(item))
                .cloned()
                .or(via_glob)
            {
                Some(target) => {
                    let mut t = target;
                    t.extend_from_slice(&path[k + 1..]);
                    if t == path {
                        return module;
                    }
                    path = t;
                }
                None => return module,
            }
        }
        path
    }

    /// Edges file → file (by module path), each with one line that makes it.
    fn edges(&self) -> BTreeMap<Vec<String>, BTreeMap<Vec<String>, usize>> {
        let mut g: BTreeMap<Vec<String>, BTreeMap<Vec<String>, usize>> = BTreeMap::new();
        for (from, (_, m)) in &self.files {
            let entry = g.entry(from.clone()).or_default();
            for (p, line) in &m.refs {
                let to = self.resolve(p);
                if &to != from && self.files.contains_key(&to) {
                    entry.entry(to).or_insert(*line);
                }
            }
        }
        g
    }

    fn display(&self, module: &[String]) -> String {
        let ws = Path::new(env!("CARGO_MANIFEST_DIR"));
        let f = &self.files[module].0;
        f.strip_prefix(ws).unwrap_or(f).display().to_string()
    }

    /// Every strongly connected component of more than one file, as a
    /// readable cycle.
    fn cycles(&self) -> Vec<(Vec<String>, String)> {
        let g = self.edges();
        let nodes: Vec<&Vec<String>> = g.keys().collect();
        let index: BTreeMap<&Vec<String>, usize> =
            nodes.iter().enumerate().map(|(i, n)| (*n, i)).collect();
        // Tarjan's algorithm, iteratively simple enough for a few hundred files.
        struct T<'a> {
            g: &'a BTreeMap<Vec<String>, BTreeMap<Vec<String>, usize>>,
            nodes: &'a [&'a Vec<String>],
            index: &'a BTreeMap<&'a Vec<String>, usize>,
            idx: Vec<Option<usize>>,
            low: Vec<usize>,
            on: Vec<bool>,
            stack: Vec<usize>,
            next: usize,
            sccs: Vec<Vec<usize>>,
        }
        fn visit(t: &mut T, v: usize) {
            t.idx[v] = Some(t.next);
            t.low[v] = t.next;
            t.next += 1;
            t.stack.push(v);
            t.on[v] = true;
            let succ: Vec<usize> = t.g[t.nodes[v]]
                .keys()
                .filter_map(|w| t.index.get(w).copied())
                .collect();
            for w in succ {
                match t.idx[w] {
                    None => {
                        visit(t, w);
                        t.low[v] = t.low[v].min(t.low[w]);
                    }
                    Some(iw) if t.on[w] => t.low[v] = t.low[v].min(iw),
                    _ => {}
                }
            }
            if Some(t.low[v]) == t.idx[v] {
                let mut scc = Vec::new();
                while let Some(w) = t.stack.pop() {
                    t.on[w] = false;
                    scc.push(w);
                    if w == v {
                        break;
                    }
                }
                if scc.len() > 1 {
                    t.sccs.push(scc);
                }
            }
        }
        let n = nodes.len();
        let mut t = T {
            g: &g,
            nodes: &nodes,
            index: &index,
            idx: vec![None; n],
            low: vec![0; n],
            on: vec![false; n],
            stack: Vec::new(),
            next: 0,
            sccs: Vec::new(),
        };
        for v in 0..n {
            if t.idx[v].is_none() {
                visit(&mut t, v);
            }
        }
        t.sccs
            .iter()
            .map(|scc| {
                let members: BTreeSet<usize> = scc.iter().copied().collect();
                let mut lines = vec![format!("{}: files that import each other:", self.name)];
                for &v in scc {
                    for (w, line) in &g[nodes[v]] {
                        if index.get(w).is_some_and(|i| members.contains(i)) {
                            lines.push(format!(
                                "  {}:{line} → {}",
                                self.display(nodes[v]),
                                self.display(w)
                            ));
                        }
                    }
                }
                let mut files: Vec<String> = scc.iter().map(|&v| self.display(nodes[v])).collect();
                files.sort();
                (files, lines.join("\n"))
            })
            .collect()
    }
}

/// Every crate root of the workspace: `src/lib.rs` (and `src/main.rs`, a
/// crate of its own) of the root package and of each member.
fn crate_roots() -> Vec<(String, PathBuf)> {
    let ws = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut dirs = vec![ws.to_path_buf()];
    let mut members: Vec<PathBuf> = std::fs::read_dir(ws.join("crates"))
        .expect("crates/")
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("Cargo.toml").is_file())
        .collect();
    members.sort();
    dirs.extend(members);
    let mut roots = Vec::new();
    for d in dirs {
        for f in ["lib.rs", "main.rs"] {
            let p = d.join("src").join(f);
            if p.is_file() {
                let name = d.strip_prefix(ws).unwrap_or(&d).display().to_string();
                roots.push((format!("{name}/src/{f}"), p));
            }
        }
    }
    roots
}

/// Circles that remain, each with the work that removes it. The test
/// fails on any other circle, and on a listed one that is gone (delete
/// its entry then), so this list stays exact. None remains (session 9
/// removed the last three: `upstream.rs`, `report_data/inputs.rs`,
/// `world/config.rs`); an entry here is a debt with its plan, never a
/// way to silence the test.
const KNOWN: &[(&str, &[&str])] = &[];

#[test]
fn no_file_imports_a_file_that_imports_it_back() {
    let roots = crate_roots();
    assert!(roots.len() >= 11, "found only {} crates", roots.len());
    let mut new = Vec::new();
    let mut seen = BTreeSet::new();
    for (name, root) in &roots {
        let c = load_crate(name, root);
        for (files, text) in c.cycles() {
            let known = KNOWN.iter().position(|(krate, k)| {
                krate == name && k.iter().copied().eq(files.iter().map(String::as_str))
            });
            match known {
                Some(i) => {
                    seen.insert(i);
                }
                None => new.push(text),
            }
        }
    }
    assert!(new.is_empty(), "import circles:\n{}", new.join("\n"));
    let gone: Vec<_> = (0..KNOWN.len())
        .filter(|i| !seen.contains(i))
        .map(|i| KNOWN[i].0)
        .collect();
    assert!(
        gone.is_empty(),
        "a known circle is gone, delete it from KNOWN: {gone:?}"
    );
}

/// The checker itself: a cycle through `super::`, a re-export that is no
/// dependency, and comments and strings that are no references.
#[test]
fn the_checker_finds_what_it_should() {
    let dir = tempfile::tempdir().unwrap();
    let w = |p: &str, s: &str| {
        let path = dir.path().join(p);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, s).unwrap();
    };
    w(
        "lib.rs",
        "mod a;\nmod b;\nmod c;\npub use a::A;\n// use crate::b::B;\nconst S: &str = \"crate::c::C\";\n",
    );
    w("a.rs", "pub struct A;\nuse super::b::{self, B};\n");
    w("b.rs", "pub struct B;\nfn f() { let _ = crate::A; }\n");
    w(
        "c.rs",
        "pub struct C;\n#[cfg(test)]\nmod tests { use super::C; use crate::a::A; }\n",
    );
    let c = load_crate("t", &dir.path().join("lib.rs"));
    let cycles = c.cycles();
    assert_eq!(cycles.len(), 1, "{cycles:?}");
    assert!(
        cycles[0].1.contains("a.rs:2") && cycles[0].1.contains("b.rs:2"),
        "{}",
        cycles[0].1
    );
    // c.rs → a.rs only; nothing comes back.
    let g = c.edges();
    assert_eq!(
        g[&vec!["c".to_string()]].keys().collect::<Vec<_>>(),
        [&vec!["a".to_string()]]
    );
    assert!(
        g[&Vec::<String>::new()].is_empty(),
        "{:?}",
        g[&Vec::<String>::new()]
    );
}
