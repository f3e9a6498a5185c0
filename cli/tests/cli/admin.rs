//! `admin …`: accounts from standard input.

use super::*;

#[test]
pub(crate) fn admin_accounts_come_from_standard_input() {
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}/db.sqlite", tmp.path().display());
    let create = |email: &str, password: &str, extra: &[&str]| {
        let mut args = vec![
            "admin",
            "create",
            "--email",
            email,
            "--password-stdin",
            "--database",
            &db,
        ];
        args.extend_from_slice(extra);
        diaphane_with_stdin(&args, password)
    };
    let o = create("Ada@Example.org", "a long enough passphrase\n", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("created administrator ada@example.org"));
    let o = create("ada@example.org", "another long passphrase\n", &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("exists already"), "{}", stderr(&o));
    let o = create("bob@example.org", "short\n", &["--experimenter"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("at least 12 characters"), "{}", stderr(&o));
    let o = create("not an address", "a long enough passphrase\n", &[]);
    assert!(
        !o.status.success() && stderr(&o).contains("not an e-mail address"),
        "{}",
        stderr(&o)
    );
    let o = create("bob@example.org", "", &["--experimenter"]);
    assert!(
        !o.status.success() && stderr(&o).contains("no password"),
        "{}",
        stderr(&o)
    );
    let o = create("bob@example.org", "bob's long passphrase\r\n", &["--experimenter"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The password never goes on the command line.
    let o = diaphane(&["admin", "create", "--email", "c@example.org", "--database", &db]);
    assert!(
        !o.status.success() && stderr(&o).contains("--password-stdin"),
        "{}",
        stderr(&o)
    );
    let o = diaphane(&["admin", "list", "--database", &db]);
    let listed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(
        listed,
        "ada@example.org\tadministrator\nbob@example.org\texperimenter\n"
    );
    let o = diaphane_with_stdin(
        &[
            "admin",
            "password",
            "--email",
            "bob@example.org",
            "--password-stdin",
            "--database",
            &db,
        ],
        "bob's new long passphrase\n",
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = diaphane_with_stdin(
        &[
            "admin",
            "password",
            "--email",
            "zed@example.org",
            "--password-stdin",
            "--database",
            &db,
        ],
        "zed's new long passphrase\n",
    );
    assert!(
        !o.status.success() && stderr(&o).contains("no account"),
        "{}",
        stderr(&o)
    );
}
