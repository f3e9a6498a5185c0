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

/// The exported files' columns are named once, in `study/src/columns.rs`: the code that
/// writes the CSVs (with the store's SELECT) and the code that reads them back finds
/// each by its constant there, never by a string of its own, so that a renamed or added
/// column cannot leave one of them behind. When this check was written, those files
/// named columns by hand 127 times, besides the 66 of the table itself.
#[test]
fn export_and_readers_name_columns_only_by_the_table() {
    use diaphane_study::columns::{PARTICIPANT_COLUMNS, TRIAL_COLUMNS};
    const WRITERS_AND_READERS: [&str; 5] = [
        "server/src/export.rs",
        "server/src/store/export.rs",
        "study/src/analysis/reading.rs",
        "study/src/quality/from_csv.rs",
        "study/src/part.rs",
    ];
    let names: std::collections::BTreeSet<&str> = TRIAL_COLUMNS
        .iter()
        .chain(PARTICIPANT_COLUMNS)
        .map(|c| c.name)
        .collect();
    assert!(names.len() > 50, "the tables hold only {} names", names.len());
    let literal = regex::Regex::new(r#""([a-z_]+)""#).unwrap();
    let sources = sources();
    let mut found = Vec::new();
    for file in WRITERS_AND_READERS {
        let (_, text) = sources
            .iter()
            .find(|(n, _)| n == file)
            .unwrap_or_else(|| panic!("no {file}"));
        let code = before_tests(text);
        for c in literal.captures_iter(code) {
            if names.contains(&c[1]) {
                let line = code[..c.get(0).unwrap().start()].lines().count();
                found.push(format!("{file}:{line}: {}", &c[0]));
            }
        }
    }
    assert!(found.is_empty(), "column names written by hand:\n{}", found.join("\n"));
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
