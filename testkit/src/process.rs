//! A `diaphane` process that a test starts (`serve`, `worker`): its log in a file, its
//! address read from that log, and SIGKILL when it is dropped, so that a failing test
//! never leaves a server running, or holding the test run's output pipe open.

use std::ffi::OsStr;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// What the log filter must let through for [`Process::serving_on`] to see the address:
/// the line `serve` logs once it has bound its port.
pub const SERVING_ON_LOG: &str = "diaphane_server::http::serve=info";

/// A child process with its standard error in `log`; killed when dropped.
pub struct Process {
    child: Option<Child>,
    pub log: PathBuf,
}

impl Process {
    /// Starts `bin` with `args` and `env` (a `RUST_LOG` there replaces the default,
    /// `warn` and [`SERVING_ON_LOG`]), its standard error written to `log`.
    pub fn start(bin: &Path, args: &[impl AsRef<OsStr>], env: &[(&str, &str)], log: PathBuf) -> Process {
        let stderr = std::fs::File::create(&log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
        let child = Command::new(bin)
            .args(args)
            .env("RUST_LOG", format!("warn,{SERVING_ON_LOG}"))
            .envs(env.iter().copied())
            .current_dir(crate::repo())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .unwrap_or_else(|e| panic!("{} starts: {e}", bin.display()));
        Process {
            child: Some(child),
            log,
        }
    }

    /// The process's id, while it runs.
    pub fn id(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// SIGKILL, and waits for it: no shutdown, nothing the process can do about it.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Its exit status once it has ended, waiting up to `within`; `None` if it still runs
    /// then (it is killed when dropped).
    pub fn wait_for_exit(&mut self, within: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + within;
        loop {
            let child = self.child.as_mut()?;
            if let Ok(Some(status)) = child.try_wait() {
                self.child = None;
                return Some(status);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The log so far, without its colours' escape sequences.
    pub fn log_text(&self) -> String {
        let raw = std::fs::read_to_string(&self.log).unwrap_or_default();
        let mut out = String::with_capacity(raw.len());
        let mut chars = raw.chars();
        while let Some(c) = chars.next() {
            if c == '\u{1b}' {
                for d in chars.by_ref() {
                    if d == 'm' {
                        break;
                    }
                }
            } else {
                out.push(c);
            }
        }
        out
    }

    /// The address a `serve` process listens on, from its log's `serving on http://…`
    /// line, waiting up to `within` for it. A server started on port 0 is given its port
    /// by the kernel as it binds, so that no other test can take the port between a
    /// test choosing it and the server binding it (what a port chosen ahead could not
    /// promise). An error, with the log, if the process ended or the time ran out.
    /// (`TempPostgres`, `TempS3` and the browser tests' chromedriver still take a port
    /// chosen ahead: those servers cannot bind port 0 and say which they got.)
    pub fn serving_on(&mut self, within: Duration) -> Result<SocketAddr, String> {
        let deadline = Instant::now() + within;
        loop {
            let log = self.log_text();
            // Only a whole line: a read that meets the line half written (`…:43` of
            // `…:4321`) would otherwise take a wrong port for the right one.
            let line = log
                .split("serving on http://")
                .nth(1)
                .and_then(|rest| rest.split_once('\n'));
            if let Some((rest, _)) = line {
                let addr = rest.split_whitespace().next().unwrap_or("");
                return addr
                    .parse()
                    .map_err(|e| format!("{addr:?} is no address ({e}); the log:\n{log}"));
            }
            if let Some(status) = self.child.as_mut().and_then(|c| c.try_wait().ok().flatten()) {
                return Err(format!("it exited ({status}) before serving; the log:\n{log}"));
            }
            if Instant::now() >= deadline {
                return Err(format!("it was not serving after {within:?}; the log:\n{log}"));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        self.kill();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_process_that_ends_before_serving_says_so_with_its_log() {
        let dir = tempfile::tempdir().unwrap();
        let mut p = Process::start(
            Path::new("/bin/sh"),
            &["-c", "echo 'no database here' >&2; exit 3"],
            &[],
            dir.path().join("sh.log"),
        );
        let err = p.serving_on(Duration::from_secs(10)).unwrap_err();
        assert!(err.contains("exited") && err.contains("no database here"), "{err}");
    }

    #[test]
    fn the_address_is_read_from_the_log_and_the_process_dies_with_its_guard() {
        let dir = tempfile::tempdir().unwrap();
        let line = "printf '\\033[32m INFO\\033[0m diaphane_server::http::serve: serving on http://127.0.0.1:4321\\n' >&2; exec sleep 60";
        let mut p = Process::start(Path::new("/bin/sh"), &["-c", line], &[], dir.path().join("sh.log"));
        assert_eq!(
            p.serving_on(Duration::from_secs(10)).unwrap(),
            "127.0.0.1:4321".parse().unwrap()
        );
        let pid = p.id().unwrap();
        drop(p);
        // Killed and reaped: the pid no longer names a process of ours.
        assert!(
            !Path::new(&format!("/proc/{pid}")).exists(),
            "process {pid} outlived its guard"
        );
    }

    #[test]
    fn a_line_still_being_written_is_not_read_as_an_address() {
        let dir = tempfile::tempdir().unwrap();
        // Half the line, a pause, then the rest: only the whole line counts.
        let line = "printf 'serving on http://127.0.0.1:43' >&2; sleep 0.3; printf '21\\n' >&2; exec sleep 60";
        let mut p = Process::start(Path::new("/bin/sh"), &["-c", line], &[], dir.path().join("sh.log"));
        assert_eq!(
            p.serving_on(Duration::from_secs(10)).unwrap(),
            "127.0.0.1:4321".parse().unwrap()
        );
    }

    #[test]
    fn a_process_that_stays_silent_runs_out_of_time() {
        let dir = tempfile::tempdir().unwrap();
        let mut p = Process::start(
            Path::new("/bin/sh"),
            &["-c", "exec sleep 60"],
            &[],
            dir.path().join("sh.log"),
        );
        let err = p.serving_on(Duration::from_millis(200)).unwrap_err();
        assert!(err.contains("not serving"), "{err}");
        assert!(p.wait_for_exit(Duration::from_millis(50)).is_none(), "it still runs");
    }
}
