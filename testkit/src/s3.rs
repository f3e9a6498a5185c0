//! A throwaway S3-protocol server per test: moto's server mode (PyPI's `moto[server]`,
//! installed by `make test` into target/moto-venv), on a free port, with one bucket,
//! killed when dropped.

use std::io::{Read, Write};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub struct TempS3 {
    child: Child,
    port: u16,
    pub bucket: String,
}

/// moto's server: `DIAPHANE_MOTO_SERVER`, or the venv `make test` makes.
fn moto_server() -> std::path::PathBuf {
    if let Ok(p) = std::env::var("DIAPHANE_MOTO_SERVER") {
        return p.into();
    }
    let p = crate::repo().join("target/moto-venv/bin/moto_server");
    assert!(
        p.exists(),
        "no {} (make test installs moto[server] there: python3 -m venv target/moto-venv && target/moto-venv/bin/pip install 'moto[server]')",
        p.display()
    );
    p
}

/// One HTTP/1.1 request with an empty body; the status code.
fn request(port: u16, method: &str, path: &str) -> std::io::Result<u16> {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port))?;
    s.set_read_timeout(Some(Duration::from_secs(10)))?;
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
    )?;
    let mut reply = String::new();
    s.read_to_string(&mut reply)?;
    reply
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| std::io::Error::other(format!("no status in {reply:?}")))
}

impl TempS3 {
    /// Starts the server and creates the bucket `diaphane-test`.
    pub fn start() -> TempS3 {
        let port = crate::free_port();
        let child = Command::new(moto_server())
            .args(["-H", "127.0.0.1", "-p", &port.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starting moto_server");
        let s3 = TempS3 {
            child,
            port,
            bucket: "diaphane-test".into(),
        };
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            match request(port, "PUT", &format!("/{}", s3.bucket)) {
                Ok(200) => break,
                Ok(code) => panic!("creating the bucket: HTTP {code}"),
                Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(100)),
                Err(e) => panic!("moto_server did not answer on port {port} within 60 s: {e}"),
            }
        }
        s3
    }

    pub fn endpoint(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    /// The object_store settings that reach this server (as `AWS_*` variables would).
    pub fn config(&self) -> Vec<(String, String)> {
        [
            ("aws_endpoint", self.endpoint()),
            ("aws_allow_http", "true".into()),
            ("aws_access_key_id", "test".into()),
            ("aws_secret_access_key", "test".into()),
            ("aws_region", "us-east-1".into()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    /// The same as environment variables, for a `diaphane` process.
    pub fn env(&self) -> Vec<(String, String)> {
        self.config().into_iter().map(|(k, v)| (k.to_uppercase(), v)).collect()
    }
}

impl Drop for TempS3 {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
