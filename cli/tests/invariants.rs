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

/// A source file does one job: none is over 800 lines before its inline tests. The
/// files listed were over when this check was written; they may shrink, never grow,
/// and leave the list once under (issue "Code health").
#[test]
fn no_source_file_grows_past_800_lines() {
    const MAX_LINES: usize = 800;
    const OVER_ALREADY: &[(&str, usize)] = &[
        ("generator/src/lib.rs", 1851),
        ("server/src/http/admin/studies.rs", 1457),
        ("renderer/src/gpu/mod.rs", 1318),
        ("study/src/analysis/mod.rs", 1207),
        ("study/src/plot.rs", 1112),
        ("server/src/worker/mod.rs", 1065),
        ("cli/src/study.rs", 980),
        ("server/src/http/participant.rs", 961),
        ("renderer/src/spec.rs", 949),
        ("server/src/store/participants.rs", 884),
        ("study/src/quality.rs", 829),
    ];
    let mut problems = Vec::new();
    for (name, text) in sources() {
        let lines = before_tests(&text).lines().count();
        match OVER_ALREADY.iter().find(|(n, _)| *n == name) {
            Some((_, ceiling)) if lines > *ceiling => {
                problems.push(format!("{name}: {lines} lines, more than the {ceiling} it had"))
            }
            Some(_) if lines <= MAX_LINES => problems.push(format!(
                "{name}: {lines} lines, now under {MAX_LINES}: take it off the list"
            )),
            Some(_) => {}
            None if lines > MAX_LINES => problems.push(format!("{name}: {lines} lines (at most {MAX_LINES})")),
            None => {}
        }
    }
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
