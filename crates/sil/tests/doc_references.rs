//! The repository is self-contained: every relative link and every repository path named in
//! README.md, ARCHITECTURE.md and docs/*.md exists (anchors included), and no file of the
//! repository points outside it or names a tracker number. A reader who has only the clone can
//! follow every reference.
//!
//! Kept by hand rather than with a link-checker crate: the checks are repository paths in code
//! spans and prose, which link checkers do not look at, and the walk is a few lines.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// README.md, ARCHITECTURE.md and docs/*.md.
fn doc_files(root: &Path) -> Vec<PathBuf> {
    let mut files = vec![root.join("README.md"), root.join("ARCHITECTURE.md")];
    let mut docs: Vec<PathBuf> = fs::read_dir(root.join("docs"))
        .expect("docs/ is readable")
        .map(|e| e.expect("docs/ entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    files
}

/// GitHub's heading anchor: lower case, letters, digits, `-` and `_` kept, spaces → `-`,
/// everything else dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            '-' | '_' => Some(c),
            c if c.is_alphanumeric() => Some(c),
            _ => None,
        })
        .collect()
}

fn anchors(markdown: &str) -> BTreeSet<String> {
    let mut in_fence = false;
    let mut set = BTreeSet::new();
    for line in markdown.lines() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if !in_fence && line.starts_with('#') {
            set.insert(slug(line.trim_start_matches('#').replace('`', "").as_str()));
        }
    }
    set
}

/// The targets of inline links `[text](target)` outside code fences.
fn link_targets(markdown: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut in_fence = false;
    for (n, line) in markdown.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if in_fence {
            continue;
        }
        let mut rest = line;
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            let Some(end) = after.find(')') else { break };
            out.push((n + 1, after[..end].to_string()));
            rest = &after[end..];
        }
    }
    out
}

/// Top-level entries a repository path in prose or code spans starts with.
const PATH_ROOTS: [&str; 6] = [
    "crates/",
    "docs/",
    "scenarios/",
    "scripts/",
    "tests/",
    "fuzz/",
];

/// Words that look like repository paths (`crates/dobc/src/observer.rs`, `scenarios/paper.toml`,
/// `docs/math.md`) anywhere in the text, code spans and fences included.
fn named_paths(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let is_path_char = |c: char| c.is_ascii_alphanumeric() || "_./-".contains(c);
        let mut start = 0;
        for (i, c) in line.char_indices().chain([(line.len(), ' ')]) {
            if is_path_char(c) {
                continue;
            }
            let word = &line[start..i];
            start = i + c.len_utf8();
            // A path is a whole word: not the tail of `out/up/tests/x` or of a URL.
            let preceded_by_path = line[..i - word.len()]
                .chars()
                .next_back()
                .is_some_and(|p| p == '/' || p == ':' || p == '@');
            if preceded_by_path || !PATH_ROOTS.iter().any(|r| word.starts_with(r)) {
                continue;
            }
            let word = word.trim_end_matches(['.', ',', ':', ';']);
            // `crates/*/tests`, `docs/…` and the like are patterns, not paths; they stop the
            // word before the wildcard, which leaves a directory that exists.
            out.push((n + 1, word.to_string()));
        }
    }
    out
}

fn check_docs(root: &Path) -> Vec<String> {
    let mut problems = Vec::new();
    for file in doc_files(root) {
        let text = fs::read_to_string(&file).expect("doc readable");
        let name = file
            .strip_prefix(root)
            .unwrap_or(&file)
            .display()
            .to_string();
        let dir = file.parent().expect("doc has a directory");
        for (line, target) in link_targets(&text) {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let (path, anchor) = match target.split_once('#') {
                Some((p, a)) => (p, Some(a)),
                None => (target.as_str(), None),
            };
            let linked = if path.is_empty() {
                file.clone()
            } else {
                dir.join(path)
            };
            if !linked.exists() {
                problems.push(format!("{name}:{line}: link to `{target}`: no such file"));
                continue;
            }
            if let Some(anchor) = anchor
                && linked.extension().is_some_and(|e| e == "md")
            {
                let heads = anchors(&fs::read_to_string(&linked).expect("linked doc"));
                if !heads.contains(anchor) {
                    problems.push(format!(
                        "{name}:{line}: link to `{target}`: no such heading"
                    ));
                }
            }
        }
        let links = link_targets(&text);
        for (line, path) in named_paths(&text) {
            let is_link = links
                .iter()
                .any(|(l, t)| *l == line && t.starts_with(&path));
            if !is_link && !root.join(&path).exists() {
                problems.push(format!(
                    "{name}:{line}: names `{path}`, which does not exist"
                ));
            }
        }
    }
    problems
}

/// Directories the walk over the repository skips: build output, run output, VCS, caches.
const SKIP_DIRS: [&str; 7] = [
    "target",
    "out",
    ".git",
    ".venv",
    "__pycache__",
    "corpus",
    "artifacts",
];

fn text_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).expect("directory readable") {
        let path = entry.expect("entry").path();
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        if path.is_dir() {
            if !SKIP_DIRS.contains(&name.as_ref()) {
                text_files(&path, out);
            }
        } else if ["md", "rs", "toml", "py", "txt", "sh", "yml", "yaml"]
            .iter()
            .any(|e| name.ends_with(&format!(".{e}")))
            || path.parent().is_some_and(|p| p.ends_with("scripts"))
        {
            out.push(path);
        }
    }
}

/// What no file may contain: a path outside the repository or a tracker number. Built from
/// pieces so that this file does not match itself.
fn forbidden() -> Vec<String> {
    vec![
        ["shared", "/"].concat(),
        ["NOTES", ".md"].concat(),
        ["ecosystem", ".md"].concat(),
    ]
}

/// The word "issue" followed by a number (a space or a hyphen between them allowed): a
/// tracker number the clone cannot resolve.
fn names_issue_number(line: &str) -> bool {
    let lower = line.to_lowercase();
    lower.match_indices("issue").any(|(i, m)| {
        let rest = &lower[i + m.len()..];
        let rest = rest
            .strip_prefix(' ')
            .or_else(|| rest.strip_prefix('-'))
            .unwrap_or(rest);
        rest.starts_with(|c: char| c.is_ascii_digit())
    })
}

fn check_repository(root: &Path) -> Vec<String> {
    let mut files = Vec::new();
    text_files(root, &mut files);
    files.sort();
    let forbidden = forbidden();
    let mut problems = Vec::new();
    for file in files {
        let Ok(text) = fs::read_to_string(&file) else {
            continue;
        };
        let name = file
            .strip_prefix(root)
            .unwrap_or(&file)
            .display()
            .to_string();
        for (n, line) in text.lines().enumerate() {
            for f in &forbidden {
                if line.contains(f.as_str()) {
                    problems.push(format!("{name}:{}: names `{f}`", n + 1));
                }
            }
            if names_issue_number(line) {
                problems.push(format!("{name}:{}: names an issue number", n + 1));
            }
        }
    }
    problems
}

#[test]
fn every_link_and_path_in_the_docs_exists() {
    let problems = check_docs(&repo_root());
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn nothing_in_the_repository_points_outside_it() {
    let problems = check_repository(&repo_root());
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The checker itself: a broken link, a broken anchor, a missing path and a reference outside
/// the repository are each found (in a scratch copy of the doc layout).
#[test]
fn the_checks_find_what_they_look_for() {
    let dir = tempfile::tempdir().expect("tempdir");
    let root = dir.path();
    fs::create_dir_all(root.join("docs")).unwrap();
    fs::create_dir_all(root.join("crates/x/src")).unwrap();
    fs::write(root.join("crates/x/src/lib.rs"), "// fine\n").unwrap();
    fs::write(
        root.join("ARCHITECTURE.md"),
        "# A\n`crates/x/src/lib.rs` holds it.\n",
    )
    .unwrap();
    fs::write(
        root.join("docs/a.md"),
        "# Top\n## 2. Second part\n[ok](#2-second-part) [ok](../ARCHITECTURE.md#a)\n",
    )
    .unwrap();
    fs::write(root.join("README.md"), "[a](docs/a.md)\n").unwrap();
    assert_eq!(check_docs(root), Vec::<String>::new());
    assert_eq!(check_repository(root), Vec::<String>::new());

    fs::write(
        root.join("README.md"),
        "[a](docs/b.md) [c](docs/a.md#nope)\nsee `crates/x/src/gone.rs` and scenarios/none.toml.\n",
    )
    .unwrap();
    let problems = check_docs(root);
    assert_eq!(problems.len(), 4, "{problems:#?}");
    assert!(problems[0].contains("docs/b.md") && problems[0].contains("no such file"));
    assert!(problems[1].contains("no such heading"));
    assert!(problems[2].contains("crates/x/src/gone.rs"));
    assert!(problems[3].contains("scenarios/none.toml"));

    let outside = format!(
        "// see ../{}spec/x.md, {}\n",
        forbidden()[0],
        ["Issue", "-7"].concat()
    );
    fs::write(root.join("crates/x/src/lib.rs"), outside).unwrap();
    let problems = check_repository(root);
    assert_eq!(problems.len(), 2, "{problems:#?}");
}
