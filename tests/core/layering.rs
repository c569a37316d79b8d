//! The workspace's layering, checked on every test run. The crates keep
//! most of it: the streaming core (`crates/gestus-core`) cannot name the
//! training side or the server, since it does not depend on them. What the
//! compiler does not keep is checked here:
//! - the core's dependency tree holds no async runtime, HTTP, WebSocket,
//!   NATS, metrics, plotting or progress-bar crate (`cargo tree`);
//! - the server (`src/server/`, `src/config.rs`) names nothing of the
//!   training side or the load harness, though the binary beside it does;
//! - no import cycle between files inside any crate.
//!
//! The graph has one node per `.rs` file and an edge A → B when A's non-test
//! code names a path that resolves into B: `use` trees (re-exports too),
//! inline `crate::…`/`super::…`/`self::…` paths, and paths that start with a
//! child module's name. `mod x;` declarations and `#[cfg(test)]` code are
//! not edges. The analysis is textual (comments and string literals are
//! blanked first), which is enough for this workspace's plain `use` style;
//! the tests at the bottom hold it to known answers on small trees.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Each crate's source folder, from the workspace root, with the fewest
/// files it can have (so that a moved folder cannot empty the check).
const CRATE_SOURCES: &[(&str, usize)] = &[
    ("src", 30),
    ("crates/gestus-core/src", 60),
    ("crates/gestus-train/src", 30),
    ("crates/gestus-bench/src", 4),
];

/// Crates the streaming core must not pull in, directly or through another.
const NOT_IN_THE_CORE: &[&str] = &[
    "tokio",
    "axum",
    "hyper",
    "hyper-util",
    "tungstenite",
    "tokio-tungstenite",
    "async-nats",
    "prometheus-client",
    "plotters",
    "indicatif",
];

/// The server's files, and the crates they must not name.
const SERVER_FILES: &[&str] = &["src/server", "src/config.rs", "src/lib.rs"];
const NOT_IN_THE_SERVER: &[&str] = &["gestus_train", "gestus_bench"];

/// A module path (`["hsmm", "gmm"]`), the crate root being `[]`.
type ModPath = Vec<String>;

struct Tree {
    /// Module path → file, for every non-test module file.
    files: BTreeMap<ModPath, PathBuf>,
    /// Module path → the modules it depends on.
    edges: BTreeMap<ModPath, BTreeSet<ModPath>>,
}

fn module_path(src: &Path, file: &Path) -> ModPath {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: ModPath = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The text with comments and string/char literals replaced by spaces
/// (line breaks kept), so that paths in docs or messages are not read.
fn blank_comments_and_strings(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    let blank = |c: u8| if c == b'\n' { b'\n' } else { b' ' };
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                out.push(b' ');
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(blank(b[i]));
                    i += 1;
                }
            }
        } else if b[i] == b'r'
            && (b[i + 1..].starts_with(b"\"") || b[i + 1..].starts_with(b"#"))
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        {
            // A raw string r"…" or r#"…"#.
            let mut j = i + 1;
            let mut hashes = 0;
            while j < b.len() && b[j] == b'#' {
                hashes += 1;
                j += 1;
            }
            if j < b.len() && b[j] == b'"' {
                let close: Vec<u8> = std::iter::once(b'"')
                    .chain(std::iter::repeat_n(b'#', hashes))
                    .collect();
                let end = b[j + 1..]
                    .windows(close.len())
                    .position(|w| w == close.as_slice())
                    .map_or(b.len(), |p| j + 1 + p + close.len());
                out.extend(b[i..end].iter().map(|&c| blank(c)));
                i = end;
            } else {
                out.push(b[i]);
                i += 1;
            }
        } else if b[i] == b'"' {
            out.push(b' ');
            i += 1;
            while i < b.len() && b[i] != b'"' {
                let n = if b[i] == b'\\' { 2 } else { 1 };
                for k in 0..n {
                    if i + k < b.len() {
                        out.push(blank(b[i + k]));
                    }
                }
                i += n;
            }
            out.push(b' ');
            i += 1;
        } else if b[i] == b'\'' {
            // A char literal ('a', '\n', '\'') — not a lifetime ('a).
            let end = if b[i + 1..].starts_with(b"\\") {
                // An escape is two characters at least: the quote after it.
                b.get(i + 3..)
                    .and_then(|t| t.iter().position(|&c| c == b'\''))
                    .map(|p| i + 3 + p)
            } else if i + 2 < b.len() && b[i + 2] == b'\'' {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(end) => {
                    out.extend(std::iter::repeat_n(b' ', end + 1 - i));
                    i = end + 1;
                }
                None => {
                    out.push(b[i]);
                    i += 1;
                }
            }
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).unwrap()
}

/// The index one past the brace block that opens at or after `from`.
fn block_end(text: &[u8], from: usize) -> usize {
    let Some(open) = text[from..].iter().position(|&c| c == b'{') else {
        return text.len();
    };
    let mut depth = 0;
    for (k, &c) in text[from + open..].iter().enumerate() {
        match c {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return from + open + k + 1;
                }
            }
            _ => {}
        }
    }
    text.len()
}

/// The code without its `#[cfg(test)]` items, and the names of the child
/// modules that are declared test-only (`#[cfg(test)] mod tests;`).
fn strip_test_code(code: &str) -> (String, Vec<String>) {
    let mut out = code.as_bytes().to_vec();
    let mut test_children = Vec::new();
    let mut from = 0;
    while let Some(p) = code[from..].find("#[cfg(test)]") {
        let start = from + p;
        let after = start + "#[cfg(test)]".len();
        let rest = code[after..].trim_start();
        let item_start = code.len() - rest.len();
        let end = if let Some(decl) = rest.strip_prefix("mod ") {
            let name: String = decl
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            let after_name = decl[name.len()..].trim_start();
            if after_name.starts_with(';') {
                test_children.push(name);
                item_start + rest.find(';').unwrap() + 1
            } else {
                block_end(code.as_bytes(), item_start)
            }
        } else {
            // Another test-only item: up to its `;` or the end of its block.
            let semi = rest.find(';').map(|s| item_start + s + 1);
            let brace = rest.find('{').map(|b| item_start + b);
            match (semi, brace) {
                (Some(s), Some(b)) if s < b => s,
                (_, Some(b)) => block_end(code.as_bytes(), b),
                (Some(s), None) => s,
                (None, None) => code.len(),
            }
        };
        for c in &mut out[start..end] {
            if *c != b'\n' {
                *c = b' ';
            }
        }
        from = end;
    }
    (String::from_utf8(out).unwrap(), test_children)
}

/// Every path the code names that starts at `crate`, `super` or `self`, or
/// with one of `children`: its segments, `use` trees expanded.
fn named_paths(code: &str, children: &BTreeSet<String>) -> Vec<Vec<String>> {
    let mut paths = Vec::new();
    // `use` trees: `use a::{b, c::{d, e}};` → a::b, a::c::d, a::c::e.
    let mut rest = code;
    while let Some(p) = find_keyword(rest, "use") {
        let tail = &rest[p + 3..];
        let end = tail.find(';').unwrap_or(tail.len());
        expand_use_tree(&tail[..end], Vec::new(), &mut paths);
        rest = &tail[end..];
    }
    // Inline paths: identifiers joined by `::`.
    let b = code.as_bytes();
    let mut i = 0;
    while i < b.len() {
        let ident_start =
            (b[i].is_ascii_alphabetic() || b[i] == b'_') && (i == 0 || !is_path_char(b[i - 1]));
        if !ident_start {
            i += 1;
            continue;
        }
        let mut segs = Vec::new();
        let mut j = i;
        loop {
            let s = j;
            while j < b.len() && (b[j].is_ascii_alphanumeric() || b[j] == b'_') {
                j += 1;
            }
            segs.push(code[s..j].to_string());
            if b[j..].starts_with(b"::")
                && j + 2 < b.len()
                && (b[j + 2].is_ascii_alphabetic() || b[j + 2] == b'_')
            {
                j += 2;
            } else {
                break;
            }
        }
        let first = segs[0].as_str();
        if segs.len() > 1
            && (matches!(first, "crate" | "super" | "self") || children.contains(first))
        {
            paths.push(segs);
        }
        i = j;
    }
    paths
        .into_iter()
        .filter(|p: &Vec<String>| {
            let first = p[0].as_str();
            matches!(first, "crate" | "super" | "self") || children.contains(first)
        })
        .collect()
}

fn is_path_char(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_' || c == b':'
}

fn find_keyword(text: &str, word: &str) -> Option<usize> {
    let b = text.as_bytes();
    let mut from = 0;
    while let Some(p) = text[from..].find(word) {
        let at = from + p;
        let before_ok = at == 0 || !(b[at - 1].is_ascii_alphanumeric() || b[at - 1] == b'_');
        let after = at + word.len();
        let after_ok = after < b.len() && b[after].is_ascii_whitespace();
        if before_ok && after_ok {
            return Some(at);
        }
        from = after;
    }
    None
}

fn expand_use_tree(tree: &str, prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
    let tree = tree.trim().trim_start_matches("::");
    if tree.is_empty() {
        return;
    }
    if let Some(open) = tree.find('{') {
        let mut base = prefix;
        base.extend(split_path(&tree[..open]));
        let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
        for part in split_top_level(inner) {
            expand_use_tree(part, base.clone(), out);
        }
    } else {
        let path = tree.split(" as ").next().unwrap_or(tree);
        let mut full = prefix;
        full.extend(split_path(path));
        if full.last().is_some_and(|s| s == "self") {
            full.pop();
        }
        if !full.is_empty() {
            out.push(full);
        }
    }
}

fn split_path(path: &str) -> Vec<String> {
    path.split("::")
        .map(str::trim)
        .filter(|s| !s.is_empty() && *s != "*")
        .map(String::from)
        .collect()
}

fn split_top_level(text: &str) -> Vec<&str> {
    let mut parts = Vec::new();
    let (mut depth, mut start) = (0, 0);
    for (i, c) in text.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&text[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&text[start..]);
    parts
}

/// The path's absolute module path, from the module `at` that names it:
/// `crate::` from the root, `self::` and a child's name from `at`, and each
/// `super::` one level up from `at` (a leaf file a/b.rs is module a::b, so
/// its `super` is a; a/mod.rs is module a, so its `super` is the root).
fn absolute(at: &ModPath, path: &[String]) -> ModPath {
    let (mut full, mut rest) = match path[0].as_str() {
        "crate" => (Vec::new(), &path[1..]),
        "self" => (at.clone(), &path[1..]),
        _ => (at.clone(), path),
    };
    while rest.first().is_some_and(|s| s == "super") {
        full.pop();
        rest = &rest[1..];
    }
    full.extend(rest.iter().cloned());
    full
}

fn load(src: &Path) -> Tree {
    let mut all = Vec::new();
    rust_files(src, &mut all);
    // First pass: the code of each file, and which files are test-only.
    let mut code = BTreeMap::new();
    let mut test_only = BTreeSet::new();
    for file in &all {
        let m = module_path(src, file);
        let text = std::fs::read_to_string(file).unwrap();
        let (stripped, test_children) = strip_test_code(&blank_comments_and_strings(&text));
        for child in test_children {
            let mut c = m.clone();
            c.push(child);
            test_only.insert(c);
        }
        code.insert(m, (file.clone(), stripped));
    }
    let files: BTreeMap<ModPath, PathBuf> = code
        .iter()
        .filter(|(m, _)| !test_only.iter().any(|t| m.starts_with(t)) && !m.is_empty())
        .map(|(m, (f, _))| (m.clone(), f.clone()))
        .collect();
    let mut edges = BTreeMap::new();
    for (m, file) in &files {
        let text = &code[m].1;
        let is_dir_module = file.ends_with("mod.rs");
        // From a mod.rs, a path may start with a child's name; from a leaf
        // file, with nothing but crate/super/self.
        let children: BTreeSet<String> = if is_dir_module {
            files
                .keys()
                .filter(|k| k.len() == m.len() + 1 && k.starts_with(m))
                .map(|k| k.last().unwrap().clone())
                .collect()
        } else {
            BTreeSet::new()
        };
        let mut targets = BTreeSet::new();
        for path in named_paths(text, &children) {
            let at = absolute(m, &path);
            let target = (1..=at.len())
                .rev()
                .map(|k| at[..k].to_vec())
                .find(|prefix| files.contains_key(prefix));
            if let Some(t) = target {
                if &t != m {
                    targets.insert(t);
                }
            }
        }
        edges.insert(m.clone(), targets);
    }
    Tree { files, edges }
}

fn name(m: &ModPath) -> String {
    m.join("::")
}

/// Where a non-test file under `paths` names one of `crates` (`crate::…`
/// paths, `use` trees and inline paths alike), as "file → crate".
fn named_crates(root: &Path, paths: &[&str], crates: &[&str]) -> Vec<String> {
    let mut files = Vec::new();
    for p in paths {
        let p = root.join(p);
        if p.is_dir() {
            rust_files(&p, &mut files);
        } else {
            files.push(p);
        }
    }
    let mut found = Vec::new();
    for file in files {
        let text = std::fs::read_to_string(&file).unwrap();
        let (code, _) = strip_test_code(&blank_comments_and_strings(&text));
        for krate in crates {
            let is_ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
            let named = code.match_indices(krate).any(|(i, _)| {
                let before = code[..i].bytes().next_back();
                let after = code.as_bytes().get(i + krate.len()).copied();
                !before.is_some_and(is_path_char) && !after.is_some_and(is_ident)
            });
            if named {
                let rel = file.strip_prefix(root).unwrap_or(&file);
                found.push(format!("{} → {krate}", rel.display()));
            }
        }
    }
    found
}

/// The strongly connected components with more than one file (Tarjan).
fn cycles(tree: &Tree) -> Vec<Vec<String>> {
    struct State<'a> {
        edges: &'a BTreeMap<ModPath, BTreeSet<ModPath>>,
        index: BTreeMap<&'a ModPath, usize>,
        low: BTreeMap<&'a ModPath, usize>,
        stack: Vec<&'a ModPath>,
        on_stack: BTreeSet<&'a ModPath>,
        found: Vec<Vec<String>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a ModPath) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        s.on_stack.insert(v);
        for w in &s.edges[v] {
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if s.on_stack.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut component = Vec::new();
            loop {
                let w = s.stack.pop().unwrap();
                s.on_stack.remove(w);
                component.push(name(w));
                if w == v {
                    break;
                }
            }
            if component.len() > 1 {
                component.sort();
                s.found.push(component);
            }
        }
    }
    let mut s = State {
        edges: &tree.edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        found: Vec::new(),
    };
    for v in tree.edges.keys() {
        if !s.index.contains_key(v) {
            visit(&mut s, v);
        }
    }
    s.found
}

fn workspace() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_core_depends_on_no_runtime_network_metrics_plotting_or_progress_crate() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "tree",
            "-p",
            "gestus-core",
            "-e",
            "normal",
            "--prefix",
            "none",
        ])
        .args(["--locked", "--offline", "--all-features"])
        .current_dir(workspace())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo tree: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let names: BTreeSet<&str> = text
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    // The tree is read, not empty: the core's own crates are in it.
    for present in ["gestus-core", "nalgebra", "serde"] {
        assert!(names.contains(present), "{present} not in:\n{text}");
    }
    let found: Vec<&&str> = NOT_IN_THE_CORE
        .iter()
        .filter(|c| names.contains(**c))
        .collect();
    assert!(found.is_empty(), "the core depends on {found:?}:\n{text}");
}

#[test]
fn the_server_names_nothing_of_the_training_side_or_the_load_harness() {
    let found = named_crates(workspace(), SERVER_FILES, NOT_IN_THE_SERVER);
    assert!(
        found.is_empty(),
        "the server names:\n  {}",
        found.join("\n  ")
    );
    // The check reads the binary's commands too, which do name them.
    assert!(!named_crates(workspace(), &["src/commands"], NOT_IN_THE_SERVER).is_empty());
}

#[test]
fn no_import_cycle_between_files_of_any_crate() {
    for (src, at_least) in CRATE_SOURCES {
        let tree = load(&workspace().join(src));
        assert!(
            tree.files.len() >= *at_least,
            "{src}: only {} files read",
            tree.files.len()
        );
        let found = cycles(&tree);
        assert!(
            found.is_empty(),
            "{src}: import cycles:\n  {}",
            found
                .iter()
                .map(|c| c.join(" ↔ "))
                .collect::<Vec<_>>()
                .join("\n  ")
        );
    }
}

/// A small tree on disk: (relative path, contents).
fn tree_of(files: &[(&str, &str)]) -> (tempfile::TempDir, Tree) {
    let dir = tempfile::tempdir().unwrap();
    for (path, text) in files {
        let p = dir.path().join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    let tree = load(dir.path());
    (dir, tree)
}

#[test]
fn the_crate_check_finds_a_named_crate_and_ignores_tests_comments_and_strings() {
    let dir = tempfile::tempdir().unwrap();
    let files = [
        (
            "server/mod.rs",
            "pub mod a;\n// gestus_train::X in a comment\n\
             const S: &str = \"gestus_train::Y\";\n\
             #[cfg(test)]\nmod tests {\n    use gestus_train::Z;\n}\n",
        ),
        ("server/a.rs", "pub fn f() { my_gestus_train::g(); }\n"),
        (
            "server/b.rs",
            "use gestus_core::{clock, x};\nuse gestus_train::{corpus};\n",
        ),
    ];
    for (path, text) in files {
        let p = dir.path().join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    assert_eq!(
        named_crates(dir.path(), &["server"], &["gestus_train"]),
        vec!["server/b.rs → gestus_train"]
    );
}

#[test]
fn the_checker_finds_a_cycle_through_a_parent_module() {
    let (_dir, tree) = tree_of(&[
        ("lib.rs", "pub mod prosody;\n"),
        (
            "prosody/mod.rs",
            "mod pitch;\n#[cfg(test)]\nmod tests;\npub struct Config;\npub use pitch::Pitch;\n",
        ),
        (
            "prosody/pitch.rs",
            "use super::Config;\npub struct Pitch;\n",
        ),
        ("prosody/tests.rs", "use super::pitch::Pitch;\n"),
        ("prosody/frame.rs", "pub struct Frame;\n"),
    ]);
    assert_eq!(
        cycles(&tree),
        vec![vec!["prosody".to_string(), "prosody::pitch".to_string()]]
    );
    assert!(
        !tree
            .files
            .contains_key(&vec!["prosody".to_string(), "tests".to_string()]),
        "a test-only child is not a node"
    );
    // Import the sibling instead, and the cycle is gone.
    let (_dir, tree) = tree_of(&[
        ("lib.rs", "pub mod prosody;\n"),
        (
            "prosody/mod.rs",
            "mod config;\nmod pitch;\npub use config::Config;\npub use pitch::Pitch;\n",
        ),
        ("prosody/config.rs", "pub struct Config;\n"),
        (
            "prosody/pitch.rs",
            "use super::config::Config;\npub struct Pitch;\n",
        ),
    ]);
    assert!(cycles(&tree).is_empty(), "{:?}", tree.edges);
}
