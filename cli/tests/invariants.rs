//! The invariants ARCHITECTURE.md states about the source itself, checked on the tree
//! (each is named there beside its claim): a claim that no test checks drifts.

use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The library and binary sources of every crate (`*/src/**/*.rs`), with their path
/// from the repository's root.
fn sources() -> Vec<(String, String)> {
    fn walk(dir: &Path, root: &Path, out: &mut Vec<(String, String)>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, root, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let name = p.strip_prefix(root).unwrap().to_string_lossy().replace('\\', "/");
                out.push((name, std::fs::read_to_string(&p).unwrap()));
            }
        }
    }
    let root = repo().canonicalize().unwrap();
    let mut out = Vec::new();
    for krate in [
        "renderer",
        "generator",
        "study",
        "server",
        "bench",
        "cli",
        "testkit",
        "i18n",
    ] {
        walk(&root.join(krate).join("src"), &root, &mut out);
    }
    assert!(out.len() > 100, "the walk found only {} source files", out.len());
    out.sort();
    out
}

/// A file's text before its inline test module.
fn before_tests(text: &str) -> &str {
    text.find("#[cfg(test)]\nmod ").map_or(text, |i| &text[..i])
}

/// A source file does one job: none is over 800 lines before its inline tests (the
/// participant page's scripts, `web/static/`, too). When this check was written, 11
/// Rust files were over; issue "Code health" split them by job.
#[test]
fn no_source_file_grows_past_800_lines() {
    const MAX_LINES: usize = 800;
    let mut problems = Vec::new();
    for (name, text) in sources() {
        let lines = before_tests(&text).lines().count();
        if lines > MAX_LINES {
            problems.push(format!("{name}: {lines} lines (at most {MAX_LINES})"));
        }
    }
    let web = repo().join("web/static");
    let mut scripts = 0;
    for entry in std::fs::read_dir(&web).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|x| x == "js") {
            scripts += 1;
            let lines = std::fs::read_to_string(&path).unwrap().lines().count();
            if lines > MAX_LINES {
                problems.push(format!("{}: {lines} lines (at most {MAX_LINES})", path.display()));
            }
        }
    }
    assert!(scripts > 5, "found only {scripts} scripts in {}", web.display());
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// A panic while a mutex is held must not make every later request panic too: outside
/// tests, a lock recovers from poisoning (`unwrap_or_else(PoisonError::into_inner)`:
/// what these mutexes guard — maps, caches, queues — is consistent between statements)
/// and never `.expect`s or `.unwrap`s it.
#[test]
fn no_lock_panics_on_a_poisoned_mutex() {
    let lock = regex::Regex::new(r"\.(lock\(\)|wait\([^()]*\))\s*\.(expect|unwrap)\(").unwrap();
    let mut found = Vec::new();
    for (name, text) in sources() {
        if name.starts_with("testkit/") {
            continue;
        }
        let code = before_tests(&text);
        for m in lock.find_iter(code) {
            let line = code[..m.start()].lines().count();
            found.push(format!("{name}:{line}: {}", m.as_str().trim()));
        }
    }
    assert!(found.is_empty(), "locks that panic on poison:\n{}", found.join("\n"));
}

/// The README shows before it explains: its pictures come before the Quick start, each
/// one a PNG in the repository, and the Quick start is exactly the two commands.
#[test]
fn the_readme_shows_what_it_makes_before_its_two_commands() {
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let quick = readme.find("## Quick start").expect("a Quick start section");
    let image = regex::Regex::new(r"!\[[^\]]+\]\(([^)]+)\)").unwrap();
    let pictures: Vec<&str> = image
        .captures_iter(&readme[..quick])
        .map(|c| c.get(1).unwrap().as_str())
        .collect();
    assert!(
        pictures.len() >= 3,
        "the methods, the participant's page and the results: {pictures:?}"
    );
    for p in &pictures {
        let bytes = std::fs::read(repo().join(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000,
            "{p} is no picture"
        );
    }
    let intro = readme[..quick].split("![").next().unwrap();
    let sentences = intro
        .lines()
        .skip(1)
        .collect::<Vec<_>>()
        .join(" ")
        .matches(". ")
        .count()
        + 1;
    assert!(
        sentences <= 2,
        "the first paragraph says what Diaphane is in two sentences: {intro}"
    );
    let block = &readme[quick..];
    let start = block.find("```sh\n").unwrap() + 6;
    let commands: Vec<&str> = block[start..block[start..].find("```").unwrap() + start]
        .lines()
        .collect();
    assert_eq!(commands, ["make run", "make test"]);
}
