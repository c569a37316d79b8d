//! The repository stands alone: no file points outside it (the shared data
//! folder beside a checkout is named by `.ci/run` only, which hands it to the
//! data tests through `GESTUS_DATA_DIR`), and every repository path that the
//! docs, comments and scripts name exists.

use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Folders that are not the project's own text.
const SKIP_DIRS: &[&str] = &["target", ".git", "node_modules"];
/// Libraries copied in as published (their comments name their own paths).
const VENDORED: &[&str] = &["web/vendor/three", "web/vendor/three-vrm"];
/// Top-level folders whose paths the check follows.
const TOP: &[&str] = &[
    "src/",
    "crates/",
    "deploy/",
    "fuzz/",
    "tests/",
    "benches/",
    "examples/",
    "tools/",
    "docs/",
    "proto/",
    "web/",
    "config/",
    "models/",
    ".ci/",
];

fn text_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if SKIP_DIRS.contains(&name.as_str()) {
            // (`.git` is a file in a worktree.)
            continue;
        }
        if path.is_dir() {
            let rel = path.strip_prefix(ROOT).unwrap().to_string_lossy();
            if !VENDORED.contains(&rel.as_ref()) {
                text_files(&path, out);
            }
        } else {
            out.push(path);
        }
    }
}

fn repository_files() -> Vec<(String, String)> {
    let mut files = Vec::new();
    text_files(Path::new(ROOT), &mut files);
    files
        .into_iter()
        .filter_map(|p| {
            // Every text file, SVG and scripts without an extension
            // included; binaries (models, audio, images) are not UTF-8.
            let text = std::fs::read_to_string(&p)
                .ok()
                .filter(|t| !t.contains('\0'))?;
            let rel = p.strip_prefix(ROOT).unwrap().to_string_lossy().into_owned();
            Some((rel, text))
        })
        .collect()
}

/// Paths outside the repository, as they would be written.
fn outside_references(rel: &str, text: &str) -> Vec<String> {
    // This file spells the patterns out.
    if rel == file!() {
        return Vec::new();
    }
    let mut found = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let shared = line.contains(concat!("..", "/shared")) && rel != ".ci/run";
        // A machine's own folders: where the work tree or a home was.
        let machine = [
            concat!("/work", "/"),
            concat!("/root", "/"),
            concat!("/home", "/"),
        ]
        .iter()
        .any(|p| line.contains(p));
        if shared || machine || line.contains(concat!("DESIGN", ".md")) {
            found.push(format!("{rel}:{}: {}", n + 1, line.trim()));
        }
    }
    found
}

/// Repository paths the text names (`src/x.rs`, `docs/y.md`, links) that do
/// not exist.
fn missing_paths(rel: &str, text: &str) -> Vec<String> {
    let here = Path::new(ROOT).join(rel);
    let dir = here.parent().unwrap();
    let mut found = Vec::new();
    for (n, line) in text.lines().enumerate() {
        // Markdown links, relative to the file.
        let mut links = Vec::new();
        if rel.ends_with(".md") {
            let mut rest = line;
            while let Some(p) = rest.find("](") {
                let tail = &rest[p + 2..];
                let end = tail.find(')').unwrap_or(tail.len());
                let target = tail[..end].split('#').next().unwrap_or("");
                let external = target.contains("://") || target.starts_with("mailto:");
                if !target.is_empty() && !external && !dir.join(target).exists() {
                    found.push(format!("{rel}:{}: link {target}", n + 1));
                }
                links.push(target);
                rest = &tail[end..];
            }
        }
        // Paths from the repository root.
        for token in line.split(|c: char| {
            c.is_whitespace() || matches!(c, '`' | '"' | '\'' | '(' | ')' | ',' | ';' | '[' | ']')
        }) {
            // `src/x.rs:108` names a line of src/x.rs.
            let token = token.split(':').next().unwrap_or("").trim_end_matches('.');
            // `docs/x.md#section` names docs/x.md.
            let token = token.split('#').next().unwrap_or("");
            let Some(top) = TOP.iter().find(|t| token.starts_with(**t)) else {
                continue;
            };
            // Placeholders, what `npm ci` installs, and links already checked.
            let placeholder = token.contains(['<', '*', '{', '…', '$', '|'])
                || token.contains("NAME")
                || token.contains("node_modules")
                || token.len() == top.len()
                || links.contains(&token);
            if !placeholder && !Path::new(ROOT).join(token).exists() {
                found.push(format!("{rel}:{}: {token}", n + 1));
            }
        }
    }
    found
}

#[test]
fn no_file_points_outside_the_repository() {
    let files = repository_files();
    assert!(files.len() > 100, "only {} files read", files.len());
    let found: Vec<String> = files
        .iter()
        .flat_map(|(rel, text)| outside_references(rel, text))
        .collect();
    assert!(
        found.is_empty(),
        "references outside the repository:\n  {}",
        found.join("\n  ")
    );
}

#[test]
fn every_repository_path_named_exists() {
    let found: Vec<String> = repository_files()
        .iter()
        // This file's own examples are not references; generated reports and
        // JSON data are not prose.
        .filter(|(rel, _)| {
            rel != file!() && !rel.starts_with("docs/eval/") && !rel.ends_with(".json")
        })
        .flat_map(|(rel, text)| missing_paths(rel, text))
        .collect();
    assert!(
        found.is_empty(),
        "paths that do not exist:\n  {}",
        found.join("\n  ")
    );
}

#[test]
fn the_checks_catch_what_they_look_for() {
    let outside = outside_references(
        "docs/x.md",
        concat!(
            "see ../",
            "shared/tools\nand /work",
            "/main\nDESIGN",
            ".md\n<text>/root",
            "/x.npz</text>\nfine\n"
        ),
    );
    assert_eq!(outside.len(), 4, "{outside:?}");
    assert!(
        outside_references(".ci/run", concat!("GESTUS_DATA_DIR=../", "shared/data")).is_empty()
    );
    let missing = missing_paths(
        "README.md",
        "[a](docs/nope.md) [b](https://x.org/y) `src/lib.rs` `src/gone.rs` `tests/<bin>/main.rs`",
    );
    assert_eq!(
        missing,
        vec!["README.md:1: link docs/nope.md", "README.md:1: src/gone.rs"],
    );
}
