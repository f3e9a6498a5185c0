//! The browser test's harness: chromedriver and a Chromium per test, the server on a
//! throwaway store, the devices (desktop, phone, phone with faults) and what the faults
//! inject.

use super::*;

pub(crate) struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub(crate) fn start_chromedriver() -> (Driver, u16) {
    let port = free_port();
    let child = Command::new("chromedriver")
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromedriver runs (Debian package chromium-driver; `make test` installs it)");
    let driver = Driver(child);
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "chromedriver did not start");
        std::thread::sleep(Duration::from_millis(100));
    }
    (driver, port)
}

/// What a browser session holds until the test ends: chromedriver and the profile.
pub(crate) struct Browser {
    pub(crate) _driver: Driver,
    pub(crate) profile: tempfile::TempDir,
}

impl Drop for Browser {
    /// A test that fails before its session closes would leave Chromium running
    /// (chromedriver's death does not take it along): end every process of this
    /// session's profile.
    fn drop(&mut self) {
        let _ = Command::new("pkill")
            .args(["-f", "--"])
            .arg(format!("--user-data-dir={}", self.profile.path().display()))
            .status();
    }
}

/// The server in-process (GPU worker: lavapipe without a GPU) on a port of its own
/// (the kit's live server: stopped as a crash would, started again on the same port).
pub(crate) type Server = LiveServer;

/// A live server of `store` whose stimuli render on the GPU into `tmp/stimuli`.
pub(crate) async fn start_server(store: &Store, tmp: &std::path::Path) -> Server {
    let models = Arc::new(diaphane_renderer::ModelRoot::new(repo()));
    let engine = Engine::Gpu(diaphane_renderer::AdapterChoice::from_env());
    let worker = RenderWorker::start(models.clone(), tmp.join("stimuli"), 64, engine).unwrap();
    LiveServer::start(AppState::new(store.clone(), models, worker)).await
}

/// A screen the participant's page is shown on.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Device {
    pub(crate) name: &'static str,
    pub(crate) width: u32,
    pub(crate) height: u32,
    /// A phone: touch events, device pixel ratio 3 (Chromium's mobile emulation).
    pub(crate) phone: bool,
}

pub(crate) const DESKTOP: Device = Device {
    name: "desktop",
    width: 1280,
    height: 800,
    phone: false,
};
pub(crate) const PHONE: Device = Device {
    name: "phone",
    width: 390,
    height: 844,
    phone: true,
};

/// The phone again, for the run with faults injected (its own screenshots and exports).
pub(crate) const PHONE_FAULTS: Device = Device {
    name: "phone-faults",
    ..PHONE
};

/// What goes wrong on the way, beside what every run goes through.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Faults {
    /// Every `Storage.setItem` throws QuotaExceededError (a private mode, a full quota),
    /// from before the page's first script.
    pub(crate) storage_refused: bool,
    /// One depth trial's stimulus cannot be had (404) until the participant has reached
    /// the problem screen; then it can.
    pub(crate) failing_stimulus: bool,
    /// An uncaught error in the page, on the text part's instructions.
    pub(crate) page_error: bool,
}

impl Faults {
    pub(crate) fn any(self) -> bool {
        self.storage_refused || self.failing_stimulus || self.page_error
    }
}

/// Makes every storage refuse, as a private mode or a full quota does.
pub(crate) const REFUSE_STORAGE: &str = "Storage.prototype.setItem = function () {     throw new DOMException('The quota has been exceeded.', 'QuotaExceededError'); };";

/// A WebDriver session of a fresh headless Chromium on `device`.
pub(crate) async fn browse(device: Device) -> (fantoccini::Client, Browser) {
    let (driver, port) = start_chromedriver();
    let profile = tempfile::tempdir().unwrap();
    let mut options = json!({
        "binary": "/usr/bin/chromium",
        "args": [
            "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
            format!("--user-data-dir={}", profile.path().display()),
            format!("--window-size={},{}", device.width, device.height)
        ]
    });
    // The viewport exactly (a window's size would include the browser's own bars).
    options["mobileEmulation"] = if device.phone {
        json!({
            "deviceMetrics": {"width": device.width, "height": device.height, "pixelRatio": 3.0, "touch": true, "mobile": true},
            "userAgent": "Mozilla/5.0 (Linux; Android 14; Pixel 8) AppleWebKit/537.36 (KHTML, like Gecko) Chrome/120.0 Mobile Safari/537.36"
        })
    } else {
        json!({"deviceMetrics": {"width": device.width, "height": device.height, "pixelRatio": 1.0, "touch": false, "mobile": false}})
    };
    let caps = json!({ "goog:chromeOptions": options });
    let c = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps.as_object().unwrap().clone())
        .connect(&format!("http://127.0.0.1:{port}"))
        .await
        .expect("a WebDriver session");
    (
        c,
        Browser {
            _driver: driver,
            profile,
        },
    )
}

pub(crate) fn demo() -> StudyPackage {
    StudyPackage::from_json(&std::fs::read_to_string(repo().join("studies/demo/study.json")).unwrap()).unwrap()
}

/// What the page shows now (polled: the page changes screens by itself), and whether
/// it fits: anything wider than the viewport, and any control or stimulus outside it
/// (on a trial, vertically too: nothing to scroll to while the clock runs).
pub(crate) const STATE: &str = r##"
  const app = document.getElementById("app");
  const code = document.getElementById("completion-code");
  const vw = document.documentElement.clientWidth, vh = window.innerHeight;
  const screen = app ? app.dataset.screen || null : null;
  const outside = [];
  for (const e of document.querySelectorAll("#app button, #app input, #app canvas, #app img, #app progress, #app .stage")) {
    const r = e.getBoundingClientRect();
    if (r.width === 0 && r.height === 0) continue;
    const horizontally = r.left < -0.5 || r.right > vw + 0.5;
    const vertically = screen === "trial" && (r.top < -0.5 || r.bottom > vh + 0.5);
    if (horizontally || vertically) outside.push(`${e.tagName.toLowerCase()}#${e.id} [${Math.round(r.left)}, ${Math.round(r.top)}, ${Math.round(r.right)}, ${Math.round(r.bottom)}] in ${vw}×${vh}`);
  }
  return {
    screen,
    trial: app && app.dataset.trial || null,
    part: app && app.dataset.part || null,
    code: code ? code.textContent : null,
    banner: !!document.getElementById("banner") && !document.getElementById("banner").hidden,
    overflow: document.documentElement.scrollWidth > vw + 0.5 ? document.documentElement.scrollWidth : null,
    outside,
    focus: document.activeElement ? document.activeElement.id : null,
    check: !!document.getElementById("stimulus-note"),
    layout: app && app.dataset.layout || null,
    painted: app && app.dataset.painted || null,
    notice: !!document.getElementById("notice"),
    stage: document.getElementById("stage") ? document.getElementById("stage").getBoundingClientRect().width : null,
  };
"##;

/// A Chrome DevTools Protocol command, through chromedriver's `goog/cdp/execute`.
#[derive(Debug)]
pub(crate) struct Cdp(pub(crate) &'static str, pub(crate) Value);

impl fantoccini::wd::WebDriverCompatibleCommand for Cdp {
    fn endpoint(&self, base: &url::Url, session: Option<&str>) -> Result<url::Url, url::ParseError> {
        base.join(&format!("session/{}/goog/cdp/execute", session.unwrap_or_default()))
    }

    fn method_and_body(&self, _: &url::Url) -> (http::Method, Option<String>) {
        (
            http::Method::POST,
            Some(json!({ "cmd": self.0, "params": self.1 }).to_string()),
        )
    }
}
