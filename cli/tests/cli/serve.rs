//! `serve`: health checks, SIGTERM, the demo opened once; and the compose file's
//! deployment, checked against the binary.

use super::*;
use diaphane_testkit::Process;
use std::time::Duration;

/// `GET /healthz` on `addr`, answered (`None`: no answer yet).
fn health(addr: std::net::SocketAddr) -> Option<String> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).ok()?;
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .ok()?;
    let mut r = String::new();
    s.read_to_string(&mut r).ok()?;
    Some(r)
}

/// `diaphane serve` with `args` on a port the kernel chooses, until `/healthz` answers
/// 200 (within `within`); killed when the returned process is dropped.
fn serve_until_healthy(args: &[&str], log: std::path::PathBuf, within: Duration) -> (Process, std::net::SocketAddr) {
    let mut all = vec!["serve", "--addr", "127.0.0.1:0"];
    all.extend_from_slice(args);
    let mut p = Process::start(std::path::Path::new(env!("CARGO_BIN_EXE_diaphane")), &all, &[], log);
    let addr = p.serving_on(within).unwrap();
    let deadline = std::time::Instant::now() + within;
    loop {
        if health(addr).is_some_and(|r| r.starts_with("HTTP/1.1 200")) {
            return (p, addr);
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the server did not come up: {}",
            p.log_text()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
pub(crate) fn serve_answers_health_checks_and_stops_cleanly_on_sigterm() {
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}/db.sqlite", tmp.path().display());
    let cache = tmp.path().join("cache").display().to_string();
    let (mut server, addr) = serve_until_healthy(
        &["--reference", "--database", &db, "--cache", &cache],
        tmp.path().join("serve.log"),
        Duration::from_secs(30),
    );
    let response = health(addr).unwrap();
    assert!(
        response.starts_with("HTTP/1.1 200") && response.ends_with("ok"),
        "{response}"
    );
    let killed = Command::new("kill")
        .args(["-TERM", &server.id().unwrap().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = server
        .wait_for_exit(Duration::from_secs(10))
        .expect("SIGTERM stops the server");
    assert!(status.success(), "a graceful stop exits 0, got {status}");
}

/// docker-compose.yml cannot be run here (no Docker engine), so its shape is checked:
/// Postgres with a volume and a health check, the server waiting for it, the database
/// URL pointing at it, health checks on the server, and every `diaphane` command the
/// file runs accepted by the binary's argument parser.
#[test]
pub(crate) fn the_compose_file_describes_a_postgres_deployment() {
    let out = Command::new("/usr/bin/python3")
        .args([
            "-c",
            "import json, sys, yaml; print(json.dumps(yaml.safe_load(open(sys.argv[1]))))",
            repo().join("docker-compose.yml").to_str().unwrap(),
        ])
        .output()
        .expect("Debian's python3 with python3-yaml (make test installs it)");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let c: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pg = &c["services"]["postgres"];
    assert!(pg["image"].as_str().unwrap().starts_with("postgres:"));
    assert!(pg["healthcheck"]["test"].to_string().contains("pg_isready"));
    let pg_volume = pg["volumes"][0].as_str().unwrap().split(':').next().unwrap();
    assert!(
        c["volumes"].get(pg_volume).is_some(),
        "the data volume {pg_volume} is declared"
    );
    let server = &c["services"]["server"];
    assert_eq!(server["depends_on"]["postgres"]["condition"], "service_healthy");
    let url = server["environment"]["DATABASE_URL"].as_str().unwrap();
    assert!(
        url.starts_with("postgres://diaphane:") && url.ends_with("@postgres:5432/diaphane"),
        "{url}"
    );
    assert!(server["healthcheck"]["test"].to_string().contains("/healthz"));
    assert_eq!(server["build"], ".");
    // Published on loopback only, behind the proxy, trusting its X-Forwarded-For and
    // marking cookies Secure; the demo only when asked.
    for name in ["server", "server-sqlite"] {
        for port in c["services"][name]["ports"].as_array().unwrap() {
            assert!(port.as_str().unwrap().starts_with("127.0.0.1:"), "{name}: {port}");
        }
        assert_eq!(
            c["services"][name]["environment"]["DIAPHANE_DEMO"],
            "${DIAPHANE_DEMO:-0}"
        );
    }
    let command = server["command"][0].as_str().unwrap();
    assert!(
        command.contains("--trust-forwarded-for") && command.contains("--secure-cookies"),
        "{command}"
    );
    let proxy = &c["services"]["proxy"];
    assert_eq!(proxy["depends_on"]["server"]["condition"], "service_healthy");
    assert!(
        proxy["command"].to_string().contains("server:8080"),
        "{}",
        proxy["command"]
    );
    let dockerfile = std::fs::read_to_string(repo().join("Dockerfile")).unwrap();
    assert!(dockerfile.contains("curl"), "the health check's curl is in the image");
    // The image's last USER is not root, and the servers run on a read-only root file
    // system with their data in volumes.
    let user = dockerfile
        .lines()
        .filter_map(|l| l.trim().strip_prefix("USER "))
        .next_back()
        .expect("the Dockerfile sets a USER");
    assert!(
        !["root", "0", "0:0"].contains(&user.trim()) && !user.starts_with("0:"),
        "USER {user}"
    );
    for name in ["server", "server-sqlite"] {
        let s = &c["services"][name];
        assert_eq!(s["read_only"], true, "{name}");
        assert!(s["volumes"].to_string().contains("/data"), "{name}");
    }
    // A forgotten password is an error, not a default everyone knows.
    let raw = std::fs::read_to_string(repo().join("docker-compose.yml")).unwrap();
    assert!(!raw.contains("POSTGRES_PASSWORD:-"), "POSTGRES_PASSWORD has no default");
    assert!(
        pg["environment"]["POSTGRES_PASSWORD"]
            .as_str()
            .unwrap()
            .starts_with("${POSTGRES_PASSWORD:?"),
        "{}",
        pg["environment"]["POSTGRES_PASSWORD"]
    );
    // The "scale" profile: two web servers that render nothing and one worker on one
    // Postgres and one stimulus store, behind a proxy that balances both.
    for name in ["web-1", "web-2"] {
        let command = c["services"][name]["command"][0].as_str().unwrap();
        assert!(
            command.contains("--render remote") && command.contains("--stimulus-store postgres"),
            "{command}"
        );
        assert_eq!(c["services"][name]["read_only"], true, "{name}");
    }
    let worker = c["services"]["render-worker"]["command"][0].as_str().unwrap();
    assert!(worker.contains("diaphane worker --stimulus-store postgres"), "{worker}");
    for name in ["web-1", "web-2", "render-worker"] {
        assert_eq!(
            c["services"][name]["environment"]["DATABASE_URL"],
            server["environment"]["DATABASE_URL"]
        );
        assert!(
            c["services"][name]["volumes"]
                .to_string()
                .contains("uploads:/app/models/uploads"),
            "{name}"
        );
    }
    let balanced = c["services"]["proxy-scale"]["command"].to_string();
    assert!(
        balanced.contains("web-1:8080") && balanced.contains("web-2:8080"),
        "{balanced}"
    );
    let gpu = std::fs::read_to_string(repo().join("docker-compose.gpu.yml")).unwrap();
    assert!(
        gpu.contains("render-worker:") && gpu.contains("capabilities: [gpu]"),
        "{gpu}"
    );
    for name in ["server", "server-sqlite", "web-1", "web-2", "render-worker"] {
        let command = c["services"][name]["command"][0].as_str().unwrap().to_string();
        for step in command.split("&&") {
            let words: Vec<&str> = step.split_whitespace().skip_while(|w| *w == "exec").skip(1).collect();
            // The same arguments with --help: clap checks every flag before printing help.
            let mut args = words.clone();
            args.push("--help");
            let o = diaphane(&args);
            assert!(
                o.status.success(),
                "{name}: `diaphane {}`: {}",
                words.join(" "),
                stderr(&o)
            );
        }
    }
}

/// `serve --demo` (DIAPHANE_DEMO=1 in the compose file) imports and opens the demo once;
/// a demo an experimenter closed stays closed on the next start.
#[test]
pub(crate) fn serve_demo_opens_the_demo_once_and_never_reopens_it() {
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}/demo.db", tmp.path().display());
    let serve_once = || {
        let stimuli = tmp.path().join("stimuli").display().to_string();
        let (server, _) = serve_until_healthy(
            &["--demo", "--reference", "--database", &db, "--cache", &stimuli],
            tmp.path().join("demo.log"),
            Duration::from_secs(120),
        );
        drop(server);
    };
    let status = || {
        let o = diaphane(&["study", "show", "demo", "--database", &db]);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    serve_once();
    assert!(status().contains("demo (open)"), "{}", status());
    let o = diaphane(&["study", "close", "demo", "--database", &db]);
    assert!(o.status.success(), "{}", stderr(&o));
    serve_once();
    let shown = status();
    assert!(shown.contains("demo (closed)"), "{shown}");
}
