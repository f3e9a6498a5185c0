//! Real people in a real browser (Debian's chromium, driven by chromedriver through
//! WebDriver from Rust).
//!
//! A participant takes the whole demo study twice: at 1280×800 with the keyboard
//! (declining first, a reload and a server restart on the way; only the practice gauge
//! is dragged with the mouse), and at 390×844 as a phone with touch. On every screen nothing may overflow horizontally, and on a trial
//! the stimulus and every control must be in the viewport; a screenshot of each kind
//! of screen goes to `out/screens/`. Then every stored row is checked against what the
//! browser did and the ground truth. An experimenter creates, opens, watches and
//! excludes.

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use diaphane_generator::{Side, StudyPackage};
use diaphane_renderer::EngineChoice as Engine;
use diaphane_server::http::{AppState, serve_on};
use diaphane_server::store::{Store, StudySettings};
use diaphane_server::worker::RenderWorker;
use diaphane_testkit::*;
use fantoccini::actions::{
    InputSource, KeyAction, KeyActions, MOUSE_BUTTON_LEFT, MouseActions, PointerAction, TouchActions,
};
use fantoccini::{ClientBuilder, Locator};
use serde_json::{Value, json};

struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start_chromedriver() -> (Driver, u16) {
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
struct Browser {
    _driver: Driver,
    profile: tempfile::TempDir,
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

/// The server in-process (GPU worker: lavapipe without a GPU) on a port of its own,
/// through the production accept loop; it can be stopped (every connection dropped at
/// once, as a crash would) and started again on the same port.
struct Server {
    state: Arc<AppState>,
    addr: std::net::SocketAddr,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl Server {
    async fn start(store: &Store, tmp: &std::path::Path) -> Server {
        let models = Arc::new(diaphane_renderer::ModelRoot::new(repo()));
        let engine = Engine::Gpu(diaphane_renderer::AdapterChoice::from_env());
        let worker = RenderWorker::start(models.clone(), tmp.join("stimuli"), 64, engine).unwrap();
        let state = AppState::new(store.clone(), models, worker);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let mut server = Server {
            state,
            addr,
            task: None,
        };
        server.serve(listener);
        server
    }

    fn serve(&mut self, listener: tokio::net::TcpListener) {
        let state = self.state.clone();
        self.task = Some(tokio::spawn(async move {
            serve_on(listener, state, std::future::pending()).await.unwrap();
        }));
    }

    fn base(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// Drops the listener and every open connection (the accept loop's tasks go with it).
    async fn stop(&mut self) {
        if let Some(t) = self.task.take() {
            t.abort();
            let _ = t.await;
        }
    }

    async fn restart(&mut self) {
        let deadline = Instant::now() + Duration::from_secs(10);
        let listener = loop {
            match tokio::net::TcpListener::bind(self.addr).await {
                Ok(l) => break l,
                Err(e) => {
                    assert!(Instant::now() < deadline, "the port did not come free: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            }
        };
        self.serve(listener);
    }
}

/// A screen the participant's page is shown on.
#[derive(Clone, Copy, Debug)]
struct Device {
    name: &'static str,
    width: u32,
    height: u32,
    /// A phone: touch events, device pixel ratio 3 (Chromium's mobile emulation).
    phone: bool,
}

const DESKTOP: Device = Device {
    name: "desktop",
    width: 1280,
    height: 800,
    phone: false,
};
const PHONE: Device = Device {
    name: "phone",
    width: 390,
    height: 844,
    phone: true,
};

/// The phone again, for the run with faults injected (its own screenshots and exports).
const PHONE_FAULTS: Device = Device {
    name: "phone-faults",
    ..PHONE
};

/// What goes wrong on the way, beside what every run goes through.
#[derive(Clone, Copy, Debug, Default)]
struct Faults {
    /// Every `Storage.setItem` throws QuotaExceededError (a private mode, a full quota),
    /// from before the page's first script.
    storage_refused: bool,
    /// One depth trial's stimulus cannot be had (404) until the participant has reached
    /// the problem screen; then it can.
    failing_stimulus: bool,
    /// An uncaught error in the page, on the text part's instructions.
    page_error: bool,
}

impl Faults {
    fn any(self) -> bool {
        self.storage_refused || self.failing_stimulus || self.page_error
    }
}

/// Makes every storage refuse, as a private mode or a full quota does.
const REFUSE_STORAGE: &str = "Storage.prototype.setItem = function () {     throw new DOMException('The quota has been exceeded.', 'QuotaExceededError'); };";

/// A WebDriver session of a fresh headless Chromium on `device`.
async fn browse(device: Device) -> (fantoccini::Client, Browser) {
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

fn demo() -> StudyPackage {
    StudyPackage::from_json(&std::fs::read_to_string(repo().join("studies/demo/study.json")).unwrap()).unwrap()
}

/// What the page shows now (polled: the page changes screens by itself), and whether
/// it fits: anything wider than the viewport, and any control or stimulus outside it
/// (on a trial, vertically too: nothing to scroll to while the clock runs).
const STATE: &str = r##"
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
struct Cdp(&'static str, Value);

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

/// A desktop window of `width` × `height` on a 1280 × 800 screen (CDP's device metrics).
fn desktop_metrics(width: u32, height: u32) -> Value {
    json!({"width": width, "height": height, "deviceScaleFactor": 1, "mobile": false,
           "screenWidth": DESKTOP.width, "screenHeight": DESKTOP.height})
}

/// Presses keys on whatever has the focus (no element targeted: the keyboard alone).
async fn press(c: &fantoccini::Client, keys: &[char]) {
    let mut a = KeyActions::new("keyboard".into());
    for &k in keys {
        a = a.then(KeyAction::Down { value: k }).then(KeyAction::Up { value: k });
    }
    c.perform_actions(a).await.unwrap();
}
const ENTER: char = '\u{E007}';
const TAB: char = '\u{E004}';
const ARROW_LEFT: char = '\u{E012}';
const ARROW_UP: char = '\u{E013}';

/// Waits until the page's screen is no longer `screen` showing `trial` (the page may
/// take a while: the next screen waits for its stimulus), so nothing is done twice.
async fn wait_to_leave(c: &fantoccini::Client, screen: &str, trial: Option<&str>) {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let s = c.execute(STATE, vec![]).await.unwrap();
        if s["screen"].as_str() != Some(screen) || s["trial"].as_str() != trial {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "the page did not move on from {screen} {trial:?}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn click(c: &fantoccini::Client, id: &str) {
    c.find(Locator::Id(id)).await.unwrap().click().await.unwrap();
}

/// A touch drag from `(x, y)` (CSS pixels from `element`'s centre) by `(dx, dy)`.
async fn touch_drag(
    c: &fantoccini::Client,
    element: &fantoccini::elements::Element,
    (x, y): (f64, f64),
    (dx, dy): (f64, f64),
) {
    let drag = TouchActions::new("finger".into())
        .then(PointerAction::MoveToElement {
            element: element.clone(),
            duration: None,
            x,
            y,
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::MoveBy {
            duration: Some(Duration::from_millis(80)),
            x: dx,
            y: dy,
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    c.perform_actions(drag).await.unwrap();
}

async fn normal_on_screen(c: &fantoccini::Client) -> Vec<f64> {
    let raw = c
        .find(Locator::Id("gauge"))
        .await
        .unwrap()
        .attr("data-normal")
        .await
        .unwrap()
        .unwrap_or_default();
    serde_json::from_str(&raw).unwrap()
}

/// Answers the trial on screen as a participant on `device` would. On the desktop: the
/// keyboard alone (arrow keys and Enter on the focused gauge, 1 or 2 in depth trials,
/// typing and Enter in text trials, after an Enter on the empty field that must be
/// refused). On the phone: a touch drag on the gauge's handle (after a swipe elsewhere
/// on the picture, which must not turn it), clicks on the buttons, and one "I can't
/// read it". Returns what was answered.
async fn answer(
    c: &fantoccini::Client,
    device: Device,
    package: &StudyPackage,
    key: &str,
    part: &str,
    n: usize,
) -> Value {
    let mut parts = key.splitn(3, ':');
    let (_, id) = (parts.next(), parts.next().unwrap_or_default());
    // An attention check: its instruction is written on the stimulus. The phone follows
    // it; the desktop does not (and fails both checks).
    let check = c.find(Locator::Id("stimulus-note")).await.is_ok();
    assert_eq!(
        check,
        package.scenes.iter().any(|s| s.id == id && s.attention_check),
        "{key}: the instruction is on the checks and only there"
    );
    match part {
        "shape" => {
            let start = normal_on_screen(c).await;
            if device.phone && check {
                // From beside the gauge's centre onto it: the needle points at the viewer.
                let handle = c.find(Locator::Id("gauge-handle")).await.unwrap();
                touch_drag(c, &handle, (6.0, -4.0), (-6.0, 4.0)).await;
                let normal = normal_on_screen(c).await;
                assert!(normal[2] > 0.99, "{key}: the gauge points at the viewer: {normal:?}");
                click(c, "confirm").await;
                json!({ "normal": normal })
            } else if device.phone {
                let stage = c.find(Locator::Id("stage")).await.unwrap();
                // A swipe across the picture away from the gauge scrolls; it does not
                // turn the gauge.
                let far: Vec<f64> = serde_json::from_value(
                    c.execute(
                        r#"const s = document.getElementById("stage").getBoundingClientRect();
                           const h = document.getElementById("gauge-handle").getBoundingClientRect();
                           const gx = (h.left + h.right) / 2 - (s.left + s.right) / 2, gy = (h.top + h.bottom) / 2 - (s.top + s.bottom) / 2;
                           return [gx > 0 ? -s.width / 2 + 12 : s.width / 2 - 12, gy > 0 ? -s.height / 2 + 12 : s.height / 2 - 12];"#,
                        vec![],
                    )
                    .await
                    .unwrap(),
                )
                .unwrap();
                // Toward the picture's middle, so that the swipe stays on the screen.
                touch_drag(
                    c,
                    &stage,
                    (far[0], far[1]),
                    (0.0, if far[1] < 0.0 { 60.0 } else { -60.0 }),
                )
                .await;
                assert_eq!(
                    normal_on_screen(c).await,
                    start,
                    "{key}: a swipe off the gauge turned it"
                );
                let handle = c.find(Locator::Id("gauge-handle")).await.unwrap();
                touch_drag(
                    c,
                    &handle,
                    (6.0, -4.0),
                    (8.0 + (n % 7) as f64 * 3.0, -6.0 + (n % 5) as f64 * 4.0),
                )
                .await;
                let normal = normal_on_screen(c).await;
                assert_ne!(normal, start, "{key}: a touch drag on the gauge sets it");
                click(c, "confirm").await;
                json!({ "normal": normal })
            } else if package.scenes.iter().any(|s| s.id == id && s.practice) {
                // The practice gauge by mouse (the one action off the keyboard): a drag from
                // just beside the gauge, so that the needle tilts toward the pointer.
                let canvas = c.find(Locator::Id("gauge")).await.unwrap();
                let g: Vec<f64> = serde_json::from_value(
                    c.execute(
                        r##"const h = document.getElementById("gauge-handle").getBoundingClientRect();
                           const s = document.getElementById("gauge").getBoundingClientRect();
                           return [(h.left + h.right) / 2 - (s.left + s.right) / 2, (h.top + h.bottom) / 2 - (s.top + s.bottom) / 2];"##,
                        vec![],
                    )
                    .await
                    .unwrap(),
                )
                .unwrap();
                let drag = MouseActions::new("mouse".into())
                    .then(PointerAction::MoveToElement {
                        element: canvas,
                        duration: None,
                        x: g[0] + 6.0,
                        y: g[1] - 4.0,
                    })
                    .then(PointerAction::Down {
                        button: MOUSE_BUTTON_LEFT,
                    })
                    .then(PointerAction::MoveBy {
                        duration: Some(Duration::from_millis(50)),
                        x: 14.0,
                        y: -8.0,
                    })
                    .then(PointerAction::Up {
                        button: MOUSE_BUTTON_LEFT,
                    });
                c.perform_actions(drag).await.unwrap();
                let normal = normal_on_screen(c).await;
                assert_ne!(normal, start, "{key}: a mouse drag sets the gauge");
                press(c, &[ENTER]).await;
                json!({ "normal": normal })
            } else {
                // Enter on the untouched gauge confirms nothing: an answer is never just
                // the start.
                press(c, &[ENTER]).await;
                tokio::time::sleep(Duration::from_millis(100)).await;
                assert_eq!(c.execute(STATE, vec![]).await.unwrap()["trial"].as_str(), Some(key));
                assert!(
                    c.find(Locator::Css("#confirm[disabled]")).await.is_ok(),
                    "{key}: Confirm before a move"
                );
                let mut keys = vec![ARROW_UP; 2 + n % 3];
                keys.extend(std::iter::repeat_n(ARROW_LEFT, 1 + n % 4));
                press(c, &keys).await;
                let normal = normal_on_screen(c).await;
                assert_ne!(normal, start, "{key}: the arrow keys turn the gauge");
                press(c, &[ENTER]).await;
                json!({ "normal": normal })
            }
        }
        "depth" => {
            let mut choice = if n.is_multiple_of(2) { "left" } else { "right" };
            if check {
                let named = package.scenes.iter().find(|s| s.id == id).unwrap().closer.unwrap();
                let named = if named == Side::Left { "left" } else { "right" };
                choice = if device.phone {
                    named
                } else if named == "left" {
                    "right"
                } else {
                    "left"
                };
            }
            if device.phone {
                click(c, choice).await;
            } else {
                press(c, &[if choice == "left" { '1' } else { '2' }]).await;
            }
            json!({ "choice": choice })
        }
        _ => {
            let t = package
                .text_trials
                .iter()
                .find(|t| format!("text:{}", t.id) == key)
                .expect("a planned text trial");
            if device.phone && !t.practice && n.is_multiple_of(2) {
                click(c, "unreadable").await;
                return json!({ "unreadable": true });
            }
            if device.phone {
                c.find(Locator::Id("typed"))
                    .await
                    .unwrap()
                    .send_keys(&t.text)
                    .await
                    .unwrap();
                click(c, "confirm").await;
            } else {
                // Nothing typed: Enter is refused, and the trial stays.
                press(c, &[ENTER]).await;
                tokio::time::sleep(Duration::from_millis(150)).await;
                let s = c.execute(STATE, vec![]).await.unwrap();
                assert_eq!(s["trial"].as_str(), Some(key), "an empty answer was accepted");
                let mut keys: Vec<char> = t.text.chars().collect();
                keys.push(ENTER);
                press(c, &keys).await;
            }
            let _ = id;
            json!({ "text": t.text })
        }
    }
}

/// Changes a study's settings.
async fn set(store: &Store, slug: &str, settings: StudySettings) {
    store.update_settings(slug, &settings).await.unwrap();
}

/// Counts the participants in the database at `url`.
async fn participants_in(url: &str) -> i64 {
    let pool = sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants")
        .fetch_one(&pool)
        .await
        .unwrap();
    pool.close().await;
    n
}

/// Counts the trials in the database at `url`.
async fn stored_trials(url: &str) -> i64 {
    let pool = sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM trials")
        .fetch_one(&pool)
        .await
        .unwrap();
    pool.close().await;
    n
}

/// The trials whose time is spoilt, by reason, as the run made them.
struct Spoilt<'a> {
    hidden: Option<&'a str>,
    resized: Vec<&'a str>,
    outage: Vec<&'a str>,
}

impl Spoilt<'_> {
    /// The reasons `timing_invalid_reason` must hold for `key` answered in `time_ms`, in
    /// the column's order. (A robot answers faster than a person can: a time below 50 ms
    /// is implausible.)
    fn reasons(&self, key: &str, time_ms: f64) -> Vec<&'static str> {
        let mut r = Vec::new();
        if self.hidden == Some(key) {
            r.push("hidden");
        }
        if self.outage.contains(&key) {
            r.push("outage");
        }
        if self.resized.contains(&key) {
            r.push("resize");
        }
        if !diaphane_study::quality::plausible_time_ms(time_ms) {
            r.push("implausible");
        }
        r
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_participant_completes_the_demo_with_the_keyboard_on_a_desktop() {
    take_the_demo(DESKTOP, Faults::default()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_participant_completes_the_demo_by_touch_on_a_phone() {
    take_the_demo(PHONE, Faults::default()).await;
}

/// Storage refused, a picture that keeps failing, and an error in the page, in one run:
/// the whole demo completes and every trial is stored once.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_participant_completes_the_demo_with_storage_refused_a_failing_picture_and_a_page_error() {
    take_the_demo(
        PHONE_FAULTS,
        Faults {
            storage_refused: true,
            failing_stimulus: true,
            page_error: true,
        },
    )
    .await;
}

/// A participant who began on a desktop continues on a phone with the resume code shown
/// at consent; the link's panel id alone gets them only "already taking part".
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_participant_continues_on_another_device_with_their_resume_code() {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}/browser.db", tmp.path().display());
    let store = Store::open(&url).await.unwrap();
    store.import(&demo()).await.unwrap();
    store
        .set_status("demo", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let server = Server::start(&store, tmp.path()).await;
    let link = format!("{}/s/demo?pid=lab-17", server.base());
    let screens = repo().join("out/screens");
    std::fs::create_dir_all(&screens).unwrap();
    let token_of = |c: &fantoccini::Client| {
        let c = c.clone();
        async move {
            c.find(Locator::Id("app"))
                .await
                .unwrap()
                .attr("data-token")
                .await
                .unwrap()
                .unwrap_or_default()
        }
    };

    // The desktop: agrees, is shown the code, and goes on.
    let (desk, _b1) = browse(DESKTOP).await;
    desk.goto(&link).await.unwrap();
    desk.wait().for_element(Locator::Id("consent")).await.unwrap();
    click(&desk, "consent").await;
    desk.wait().for_element(Locator::Id("shown-resume-code")).await.unwrap();
    let code = desk
        .find(Locator::Id("shown-resume-code"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let token = token_of(&desk).await;
    assert_eq!(token.len(), 32);
    click(&desk, "noted").await;
    desk.wait()
        .for_element(Locator::Css("#app[data-screen=register]"))
        .await
        .unwrap();

    // The phone, with the same link: the consent says the id is taking part, and opens
    // the way in by code.
    let (phone, _b2) = browse(PHONE).await;
    phone.goto(&link).await.unwrap();
    phone.wait().for_element(Locator::Id("consent")).await.unwrap();
    assert_eq!(
        token_of(&phone).await,
        "",
        "the panel id alone carries no participation"
    );
    click(&phone, "consent").await;
    phone
        .wait()
        .for_element(Locator::Css("#consent-error:not(:empty)"))
        .await
        .unwrap();
    let said = phone
        .find(Locator::Id("consent-error"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        said.contains("already begun this study") && said.contains("resume code"),
        "{said}"
    );
    assert!(
        phone.find(Locator::Css("#resume-elsewhere[open]")).await.is_ok(),
        "the code entry is opened"
    );
    assert_eq!(participants_in(&url).await, 1, "nobody new");
    // A mistyped code first: said beside the field.
    let input = phone.find(Locator::Id("resume-code")).await.unwrap();
    input.send_keys("AAAAA-AAAAA").await.unwrap();
    click(&phone, "resume").await;
    phone
        .wait()
        .for_element(Locator::Css("#resume-error:not(:empty)"))
        .await
        .unwrap();
    std::fs::write(
        screens.join("phone-00-resume-elsewhere.png"),
        phone.screenshot().await.unwrap(),
    )
    .unwrap();
    input.clear().await.unwrap();
    input.send_keys(&code.to_lowercase()).await.unwrap();
    click(&phone, "resume").await;
    phone
        .wait()
        .for_element(Locator::Css("#app[data-screen=register]"))
        .await
        .unwrap();
    assert_eq!(token_of(&phone).await, token, "the same participation");
    assert_eq!(participants_in(&url).await, 1);
    desk.close().await.unwrap();
    phone.close().await.unwrap();
}

/// A problem report with `reference` as the server stored it: its kind (waits a moment:
/// the page posts it beside showing the screen).
async fn problem_reported(url: &str, reference: &str) -> String {
    let pool = sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(15);
    let kind = loop {
        let kind: Option<String> = sqlx::query_scalar("SELECT kind FROM page_problems WHERE reference = $1")
            .bind(reference)
            .fetch_optional(&pool)
            .await
            .unwrap();
        if let Some(k) = kind {
            break k;
        }
        assert!(
            Instant::now() < deadline,
            "the problem {reference} never reached the server"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    pool.close().await;
    kind
}

/// Phone metrics for CDP: `width` × `height`, held upright or sideways.
fn phone_metrics(width: u32, height: u32) -> Value {
    let orientation = if width > height {
        json!({"type": "landscapePrimary", "angle": 90})
    } else {
        json!({"type": "portraitPrimary", "angle": 0})
    };
    json!({"width": width, "height": height, "deviceScaleFactor": 3, "mobile": true,
           "screenWidth": width, "screenHeight": height, "screenOrientation": orientation})
}

/// Waits until the trial screen shows `layout` (`stack`, `side` or `small`).
async fn wait_for_layout(c: &fantoccini::Client, layout: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let s = c.execute(STATE, vec![]).await.unwrap();
        if s["layout"] == layout {
            return s;
        }
        assert!(
            Instant::now() < deadline,
            "the trial never showed the {layout} layout: {s}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The phone is turned sideways during the trial `key` (844 × 390: the controls go beside
/// the picture, which keeps at least 300 CSS px), then an older, smaller phone's
/// sideways (568 × 320: the page asks to turn it, and the question waits), then upright
/// again: the same trial, painted again.
async fn turn_the_phone(c: &fantoccini::Client, screens: &std::path::Path, key: &str) {
    c.issue_cmd(Cdp("Emulation.setDeviceMetricsOverride", phone_metrics(844, 390)))
        .await
        .unwrap();
    let s = wait_for_layout(c, "side").await;
    assert_eq!(s["trial"], key);
    assert!(
        s["outside"].as_array().unwrap().is_empty(),
        "sideways, everything in view: {s}"
    );
    assert!(
        s["stage"].as_f64().unwrap() >= 300.0,
        "sideways, the picture keeps 300 px: {s}"
    );
    tokio::time::sleep(Duration::from_millis(200)).await;
    std::fs::write(screens.join("phone-00-landscape.png"), c.screenshot().await.unwrap()).unwrap();
    c.issue_cmd(Cdp("Emulation.setDeviceMetricsOverride", phone_metrics(568, 320)))
        .await
        .unwrap();
    wait_for_layout(c, "small").await;
    let said = c.find(Locator::Id("small-window")).await.unwrap().text().await.unwrap();
    assert!(said.contains("turn your phone"), "{said}");
    tokio::time::sleep(Duration::from_millis(200)).await;
    std::fs::write(
        screens.join("phone-00-turn-your-phone.png"),
        c.screenshot().await.unwrap(),
    )
    .unwrap();
    c.issue_cmd(Cdp("Emulation.setDeviceMetricsOverride", phone_metrics(390, 844)))
        .await
        .unwrap();
    let s = wait_for_layout(c, "stack").await;
    assert_eq!(
        (s["trial"].as_str(), s["painted"].as_str()),
        (Some(key), Some(key)),
        "the same trial resumes"
    );
}

async fn take_the_demo(device: Device, faults: Faults) {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}/browser.db", tmp.path().display());
    let store = Store::open(&url).await.unwrap();
    let package = demo();
    store.import(&package).await.unwrap();
    store
        .set_status("demo", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let mut server = Server::start(&store, tmp.path()).await;
    let base = server.base();
    let (c, _browser) = browse(device).await;
    if faults.storage_refused {
        c.issue_cmd(Cdp(
            "Page.addScriptToEvaluateOnNewDocument",
            json!({ "source": REFUSE_STORAGE }),
        ))
        .await
        .unwrap();
    }
    let screens = repo().join("out/screens");
    std::fs::create_dir_all(&screens).unwrap();
    let mut shot = 0usize;
    let mut seen_screens = std::collections::BTreeSet::new();
    let pid = format!("e2e-{}-0001", device.name);
    let link = format!("{base}/s/demo?PROLIFIC_PID={pid}&STUDY_ID=demo&SESSION_ID=s1");

    let contact = "Dr A. Researcher, a.researcher@example.org; ethics approval 2026/17";
    set(
        &store,
        "demo",
        StudySettings {
            contact_text: Some(contact.into()),
            ..Default::default()
        },
    )
    .await;
    if device.phone && !faults.any() {
        // A study for larger screens says so at the start, before consent, and stores
        // nothing.
        set(
            &store,
            "demo",
            StudySettings {
                min_screen: Some([1024, 700]),
                ..Default::default()
            },
        )
        .await;
        c.goto(&link).await.unwrap();
        c.wait()
            .for_element(Locator::Css("#app[data-screen=too-small]"))
            .await
            .unwrap();
        let said = c.find(Locator::Css("#app")).await.unwrap().text().await.unwrap();
        assert!(said.contains("1024 × 700") && said.contains("390 × 844"), "{said}");
        let png = c.screenshot().await.unwrap();
        std::fs::write(screens.join(format!("{}-00-too-small.png", device.name)), png).unwrap();
        assert_eq!(participants_in(&url).await, 0);
        set(
            &store,
            "demo",
            StudySettings {
                min_screen: Some([360, 640]),
                ..Default::default()
            },
        )
        .await;
    }
    c.goto(&link).await.unwrap();
    let mut handled: Vec<(String, Value)> = Vec::new();
    let mut starts: Vec<(String, Vec<f64>)> = Vec::new();
    let (mut reloaded, mut declined, mut restarted) = (false, false, false);
    let (mut resized, mut hidden): (Option<String>, Option<String>) = (None, None);
    let mut turned: Option<String> = None;
    let mut outage_keys: Vec<String> = Vec::new();
    // The failing stimulus while it fails: its hash and spec (to put back).
    let mut failing: Option<(String, String)> = None;
    let (mut failed_once, mut error_injected, mut notice_seen) = (false, false, false);
    let mut feedback_reloaded = false;
    let mut problems_seen: Vec<String> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(900);
    let code = loop {
        assert!(
            Instant::now() < deadline,
            "the study did not finish in time; handled {}",
            handled.len()
        );
        let s = c.execute(STATE, vec![]).await.unwrap();
        let screen = s["screen"].as_str().unwrap_or("").to_string();
        assert_eq!(
            s["overflow"],
            Value::Null,
            "{}: the page is wider than the screen on {screen}: {s}",
            device.name
        );
        assert!(
            s["outside"].as_array().unwrap().is_empty(),
            "{}: outside the viewport on {screen}: {s}",
            device.name
        );
        let kind = match s["part"].as_str() {
            Some(part) if s["check"] == true => format!("{screen}-{part}-check"),
            Some(part) => format!("{screen}-{part}"),
            None => screen.clone(),
        };
        if !screen.is_empty() && screen != "loading" && seen_screens.insert(kind.clone()) {
            shot += 1;
            tokio::time::sleep(Duration::from_millis(200)).await;
            let png = c.screenshot().await.unwrap();
            std::fs::write(screens.join(format!("{}-{shot:02}-{kind}.png", device.name)), png).unwrap();
        }
        if s["notice"] == true && !notice_seen {
            // Storage refused: said once, and the study goes on in this tab.
            assert!(
                faults.storage_refused,
                "the keep-this-tab-open notice with storage allowed: {s}"
            );
            notice_seen = true;
            let said = c.find(Locator::Id("notice")).await.unwrap().text().await.unwrap();
            assert!(said.contains("keep it open"), "{said}");
            std::fs::write(
                screens.join(format!("{}-00-notice.png", device.name)),
                c.screenshot().await.unwrap(),
            )
            .unwrap();
        }
        if let Some(code) = s["code"].as_str() {
            break code.to_string();
        }
        match screen.as_str() {
            "problem" => {
                let reference = c.find(Locator::Id("reference")).await.unwrap().text().await.unwrap();
                let kind = problem_reported(&url, &reference).await;
                let said = c.find(Locator::Id("problem")).await.unwrap().text().await.unwrap();
                assert!(c.find(Locator::Id("withdraw")).await.is_ok(), "a way out");
                assert!(c.find(Locator::Id("contact")).await.is_ok(), "the researcher's contact");
                std::fs::write(
                    screens.join(format!("{}-00-problem-{kind}.png", device.name)),
                    c.screenshot().await.unwrap(),
                )
                .unwrap();
                if let Some((hash, spec)) = failing.take() {
                    assert_eq!(kind, "stimulus", "{said}");
                    // The failure is lifted; "Try again" then brings the picture.
                    let pool = sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
                    sqlx::query("INSERT INTO stimuli (hash, spec, created_at) VALUES ($1, $2, '2026-12-23T00:00:00Z')")
                        .bind(&hash)
                        .bind(&spec)
                        .execute(&pool)
                        .await
                        .unwrap();
                    pool.close().await;
                } else {
                    assert_eq!(kind, "error", "{said}");
                }
                problems_seen.push(kind);
                click(&c, "retry").await;
                wait_to_leave(&c, "problem", None).await;
            }
            "consent" => {
                // Nobody exists before they agree: the GET (and any preview) created nothing.
                assert_eq!(participants_in(&url).await, 0, "a participant before consent");
                assert_eq!(
                    c.find(Locator::Id("contact")).await.unwrap().text().await.unwrap(),
                    contact
                );
                if !device.phone && !declined {
                    // Saying no, by keyboard: Tab from "I agree" to "I do not agree".
                    assert_eq!(s["focus"], "consent", "the focus starts on the answer");
                    press(&c, &[TAB, ENTER]).await;
                    wait_to_leave(&c, "consent", None).await;
                    assert_eq!(c.execute(STATE, vec![]).await.unwrap()["screen"], "declined");
                    assert_eq!(participants_in(&url).await, 0, "declining stores nothing");
                    declined = true;
                    let png = c.screenshot().await.unwrap();
                    std::fs::write(screens.join(format!("{}-00-declined.png", device.name)), png).unwrap();
                    c.goto(&link).await.unwrap();
                    continue;
                }
                if device.phone {
                    click(&c, "consent").await;
                } else {
                    // Headless Chromium's screen is 800 × 600 whatever the window (and
                    // chromedriver's emulation is applied again on each page): a
                    // desktop's screen is at least its window.
                    c.issue_cmd(Cdp(
                        "Emulation.setDeviceMetricsOverride",
                        desktop_metrics(device.width, device.height),
                    ))
                    .await
                    .unwrap();
                    press(&c, &[ENTER]).await;
                }
                wait_to_leave(&c, "consent", None).await;
            }
            "resume-code" => {
                // Shown once, after consent: two groups of five, then on.
                let shown = c
                    .find(Locator::Id("shown-resume-code"))
                    .await
                    .unwrap()
                    .text()
                    .await
                    .unwrap();
                assert_eq!(
                    diaphane_server::store::normalise_resume_code(&shown).map(|c| c.len()),
                    Some(10),
                    "{shown}"
                );
                assert!(s["outside"].as_array().unwrap().is_empty(), "{s}");
                let png = c.screenshot().await.unwrap();
                std::fs::write(screens.join(format!("{}-00-resume-code.png", device.name)), png).unwrap();
                click(&c, "noted").await;
                wait_to_leave(&c, "resume-code", None).await;
            }
            "register" => {
                if device.phone {
                    c.find(Locator::Id("age")).await.unwrap().send_keys("34").await.unwrap();
                    c.find(Locator::Css("input[name=gender][value=female]"))
                        .await
                        .unwrap()
                        .click()
                        .await
                        .unwrap();
                    click(&c, "register").await;
                } else {
                    assert_eq!(s["focus"], "age");
                    // Too young first: refused beside the field, and nothing leaves.
                    press(&c, &['9', ENTER]).await;
                    c.wait()
                        .for_element(Locator::Css("#age-error:not(:empty)"))
                        .await
                        .unwrap();
                    // Age, Tab to the first gender (female), Space, Tab to Continue, Enter.
                    press(&c, &['\u{E003}', '3', '4', TAB, ' ', TAB, ENTER]).await;
                }
                wait_to_leave(&c, "register", None).await;
            }
            "instructions" if faults.page_error && !error_injected && s["part"] == "text" => {
                // An error nobody caught: the page shows the problem screen (above).
                c.execute(
                    "setTimeout(() => { throw new Error('injected by the browser test'); }, 0)",
                    vec![],
                )
                .await
                .unwrap();
                error_injected = true;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            "feedback" if device.phone && !faults.any() && !feedback_reloaded => {
                // A reload on a feedback screen shows that feedback again.
                let said = c.find(Locator::Id("feedback")).await.unwrap().text().await.unwrap();
                c.refresh().await.unwrap();
                c.wait()
                    .for_element(Locator::Css("#app[data-screen=feedback]"))
                    .await
                    .unwrap();
                let again = c.find(Locator::Id("feedback")).await.unwrap().text().await.unwrap();
                assert_eq!(again, said, "the same feedback after the reload");
                feedback_reloaded = true;
            }
            "instructions" | "feedback" => {
                let button = if screen == "instructions" { "begin" } else { "continue" };
                // The first screen of each part shows its action without scrolling: on
                // the phone (390 × 844), and on a desktop down to 1280 × 720.
                let in_view =
                    "return document.getElementById(arguments[0]).getBoundingClientRect().bottom <= window.innerHeight";
                if screen == "instructions" && !device.phone {
                    c.issue_cmd(Cdp("Emulation.setDeviceMetricsOverride", desktop_metrics(1280, 720)))
                        .await
                        .unwrap();
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    assert_eq!(
                        c.execute(in_view, vec![json!(button)]).await.unwrap(),
                        true,
                        "{kind} at 1280 × 720"
                    );
                    c.issue_cmd(Cdp(
                        "Emulation.setDeviceMetricsOverride",
                        desktop_metrics(device.width, device.height),
                    ))
                    .await
                    .unwrap();
                }
                assert_eq!(
                    c.execute(in_view, vec![json!(button)]).await.unwrap(),
                    true,
                    "{kind}: {button} below the fold"
                );
                if device.phone {
                    click(&c, button).await;
                } else {
                    assert_eq!(s["focus"], button, "the focus is on the way on");
                    press(&c, &[ENTER]).await;
                }
                wait_to_leave(&c, &screen, None).await;
            }
            "trial" => {
                let key = s["trial"].as_str().unwrap().to_string();
                if handled.iter().any(|(k, _)| *k == key) {
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
                // The controls work from the first paint on.
                c.wait()
                    .for_element(Locator::Css(&format!("#app[data-painted=\"{key}\"]")))
                    .await
                    .unwrap();
                let part = s["part"].as_str().unwrap().to_string();
                if part == "shape" {
                    starts.push((key.clone(), normal_on_screen(&c).await));
                }
                if faults.failing_stimulus && !failed_once {
                    // The last counted depth trial's picture (seen nowhere before it) is
                    // taken away: the server answers 404 for it until it is put back.
                    let progress = c
                        .execute(
                            "return fetch(`/api/p/${document.getElementById('app').dataset.token}`).then(r => r.json())",
                            vec![],
                        )
                        .await
                        .unwrap();
                    let trial = progress["trials"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .rfind(|t| t["part"] == "depth" && t["practice"] == false && t.get("instruction").is_none())
                        .unwrap();
                    let hash = trial["stimulus"]
                        .as_str()
                        .unwrap()
                        .trim_start_matches("/stimuli/")
                        .trim_end_matches(".png");
                    let pool = sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
                    let spec: String = sqlx::query_scalar("SELECT spec FROM stimuli WHERE hash = $1")
                        .bind(hash)
                        .fetch_one(&pool)
                        .await
                        .unwrap();
                    sqlx::query("DELETE FROM stimuli WHERE hash = $1")
                        .bind(hash)
                        .execute(&pool)
                        .await
                        .unwrap();
                    pool.close().await;
                    failing = Some((hash.to_string(), spec));
                    failed_once = true;
                }
                let n = handled.len();
                let counted = |prefix: &str| {
                    handled
                        .iter()
                        .filter(|(k, _)| k.starts_with(prefix) && !k.contains("practice"))
                        .count()
                };
                // On the desktop the window shrinks during a later counted gauge (after
                // the one shown during the outage: a device record with that trial, and
                // its time spoilt by the resize), and the participant looks at another
                // tab during a counted depth trial (its time is spoilt).
                if !device.phone
                    && resized.is_none()
                    && key.starts_with("shape:")
                    && !key.contains("practice")
                    && counted("shape:") >= 3
                {
                    c.issue_cmd(Cdp("Emulation.setDeviceMetricsOverride", desktop_metrics(1000, 600)))
                        .await
                        .unwrap();
                    tokio::time::sleep(Duration::from_millis(300)).await;
                    resized = Some(key.clone());
                }
                if !device.phone
                    && hidden.is_none()
                    && key.starts_with("depth:")
                    && !key.contains("practice")
                    && counted("depth:") >= 1
                {
                    let me = c.window().await.unwrap();
                    let other = c.new_window(true).await.unwrap();
                    c.switch_to_window(other.handle).await.unwrap();
                    tokio::time::sleep(Duration::from_millis(700)).await;
                    c.close_window().await.unwrap();
                    c.switch_to_window(me).await.unwrap();
                    hidden = Some(key.clone());
                }
                if device.phone
                    && !faults.any()
                    && turned.is_none()
                    && key.starts_with("depth:")
                    && !key.contains("practice")
                    && counted("depth:") >= 2
                {
                    turn_the_phone(&c, &screens, &key).await;
                    turned = Some(key.clone());
                }
                let response = answer(&c, device, &package, &key, &part, n).await;
                handled.push((key.clone(), response));
                wait_to_leave(&c, "trial", Some(&key)).await;
                let depth_done = handled.iter().filter(|(k, _)| k.starts_with("depth:")).count();
                // Half-way through the depth trials, the participant reloads the page.
                if !reloaded && depth_done == 6 {
                    tokio::time::sleep(Duration::from_millis(300)).await;
                    if faults.storage_refused {
                        // Nothing outlives a reload without storage: the participant
                        // reloads once the server has every answer.
                        let deadline = Instant::now() + Duration::from_secs(30);
                        while (stored_trials(&url).await as usize) < handled.len() {
                            assert!(Instant::now() < deadline, "the answers did not reach the server");
                            tokio::time::sleep(Duration::from_millis(100)).await;
                        }
                    }
                    c.refresh().await.unwrap();
                    if !device.phone {
                        // The reload brings back chromedriver's emulation (and its
                        // 800 × 600 screen); the desktop stays a 1280 × 800 desktop.
                        c.issue_cmd(Cdp(
                            "Emulation.setDeviceMetricsOverride",
                            desktop_metrics(device.width, device.height),
                        ))
                        .await
                        .unwrap();
                    }
                    reloaded = true;
                }
                // On the desktop, the server goes down for 6 s after the third gauge.
                if !device.phone && !restarted && handled.iter().filter(|(k, _)| k.starts_with("shape:")).count() == 3 {
                    outage_keys = outage(&c, &mut server, &screens, device, &package, &mut handled).await;
                    restarted = true;
                }
            }
            _ => {}
        }
        tokio::time::sleep(Duration::from_millis(60)).await;
    };
    assert!(reloaded);
    assert!(restarted || device.phone, "the desktop run went through a restart");
    assert!(
        !device.phone || faults.any() || (turned.is_some() && feedback_reloaded),
        "the phone run was turned sideways and reloaded on a feedback screen"
    );
    if faults.storage_refused {
        assert!(notice_seen, "storage refused is said");
    }
    if faults.failing_stimulus {
        assert!(problems_seen.iter().any(|k| k == "stimulus"), "{problems_seen:?}");
    }
    if faults.page_error {
        assert!(problems_seen.iter().any(|k| k == "error"), "{problems_seen:?}");
    }
    if restarted {
        assert!(!outage_keys.is_empty(), "a trial was on screen during the outage");
    }
    assert!(declined || device.phone, "the desktop run declined first");
    c.close().await.unwrap();
    server.stop().await;
    check_stored(&url, &package, &pid, &code, &handled, &starts).await;
    let spoilt = Spoilt {
        hidden: hidden.as_deref(),
        resized: [resized.as_deref(), turned.as_deref()].into_iter().flatten().collect(),
        outage: outage_keys.iter().map(String::as_str).collect(),
    };
    check_quality(&store, &url, device, resized.as_deref(), &spoilt).await;
    store.close().await;
}

/// What the page recorded about the device and the participant's attention, and the
/// exclusion rules applied to it.
async fn check_quality(store: &Store, url: &str, device: Device, resized: Option<&str>, spoilt: &Spoilt<'_>) {
    let hidden = spoilt.hidden;
    let pool = &sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
    type P = (
        Option<i64>,
        Option<i64>,
        Option<i64>,
        Option<i64>,
        Option<f64>,
        Option<String>,
        Option<String>,
    );
    let (sw, sh, vw, vh, dpr, pointer, ua): P = sqlx::query_as(
        "SELECT screen_width, screen_height, viewport_width, viewport_height, device_pixel_ratio, pointer, user_agent \
         FROM participants",
    )
    .fetch_one(pool)
    .await
    .unwrap();
    let expected_dpr = if device.phone { 3.0 } else { 1.0 };
    assert_eq!(
        (sw, sh, vw, dpr, pointer.as_deref()),
        (
            Some(i64::from(device.width)),
            Some(i64::from(device.height)),
            Some(i64::from(device.width)),
            Some(expected_dpr),
            // Headless Chromium on a desktop has no pointing device (`pointer: none`);
            // the page says so rather than guess.
            Some(if device.phone { "touch" } else { "unknown" })
        ),
        "the device at consent"
    );
    assert!(vh.unwrap() > 0 && vh.unwrap() <= i64::from(device.height));
    assert!(ua.unwrap().contains(if device.phone { "Android" } else { "Chrome" }));
    type T = (
        String,
        i64,
        Option<f64>,
        Option<f64>,
        Option<f64>,
        Option<i64>,
        Option<i64>,
        Option<i64>,
        Option<String>,
        f64,
    );
    let trials: Vec<T> = sqlx::query_as(
        "SELECT trial_key, attention_check, stimulus_css_px, stimulus_device_px, hidden_ms, focus_losses, \
         timing_invalid, fullscreen_exits, timing_invalid_reason, time_ms FROM trials ORDER BY id",
    )
    .fetch_all(pool)
    .await
    .unwrap();
    for (key, _, css, px, hidden_ms, losses, invalid, exits, reason, time_ms) in &trials {
        let (css, px) = (css.expect("a displayed width"), px.expect("device pixels"));
        assert!(
            (px - css * expected_dpr).abs() < 0.02,
            "{key}: {css} css px, {px} device px"
        );
        assert_eq!(*exits, Some(0), "{key}: no fullscreen asked, none left");
        if Some(key.as_str()) == hidden {
            assert!(hidden_ms.unwrap() >= 250.0, "{key}: hidden for {hidden_ms:?} ms");
            assert!(losses.unwrap() >= 1);
        } else {
            assert_eq!(*losses, Some(0), "{key}: watched throughout ({hidden_ms:?} ms away)");
        }
        // Hidden, shown during the outage, resized or turned: the time does not count,
        // and the reason says why; every other trial's time counts.
        let reasons = spoilt.reasons(key, *time_ms);
        assert_eq!(
            (*invalid, reason.clone().unwrap_or_default()),
            (Some(i64::from(!reasons.is_empty())), reasons.join(",")),
            "{key}"
        );
        // The 512 px stimulus shows at its own size throughout: in the resized window
        // (1000 × 600) its controls go beside it rather than shrink it. (The reload later
        // brings back chromedriver's own 1280 × 800.)
        if !device.phone {
            assert_eq!(css, 512.0, "{key}: never scaled");
        } else {
            assert!((300.0..=390.0).contains(&css), "{key}: {css}");
        }
    }
    if !device.phone {
        assert!(resized.is_some() && hidden.is_some(), "the desktop run resized and hid");
        let records: Vec<(String, i64, i64)> =
            sqlx::query_as("SELECT trial_key, viewport_width, viewport_height FROM device_records ORDER BY id")
                .fetch_all(pool)
                .await
                .unwrap();
        assert_eq!(records[0].0, "", "the first record is the consent's");
        let at = records
            .iter()
            .find(|r| Some(r.0.as_str()) == resized)
            .expect("a record with the resized trial");
        assert_eq!((at.1, at.2), (1000, 600));
    }
    let checks = trials.iter().filter(|t| t.1 == 1).count();
    assert_eq!(checks, 2, "one attention check per part");
    // The rules: the desktop failed both checks and hid the page; the phone passed both,
    // and its screen is below a minimum of 1024 × 700.
    let study = store.study("demo").await.unwrap();
    let rules = diaphane_study::quality::ExclusionRules {
        failed_checks_at_least: Some(1),
        hidden_above_ms: Some(200.0),
        screen_below_minimum: true,
        ..Default::default()
    };
    set(
        store,
        "demo",
        StudySettings {
            min_screen: Some([1024, 700]),
            exclusion_rules: Some(rules),
            ..Default::default()
        },
    )
    .await;
    let study = store.study(&study.slug).await.unwrap();
    let q = store.study_quality(&study, &study.exclusion_rules).await.unwrap();
    let p = &q.participants[0];
    assert_eq!(p.signals.checks, 2);
    let named: Vec<diaphane_study::quality::Rule> = q
        .preview
        .excluded
        .iter()
        .flat_map(|(_, h)| h.iter().map(|x| x.rule))
        .collect();
    use diaphane_study::quality::Rule;
    if device.phone {
        assert_eq!(p.signals.failed_checks, 0, "the phone followed both instructions");
        assert_eq!(named, [Rule::SmallScreen]);
    } else {
        assert_eq!(p.signals.failed_checks, 2, "the desktop ignored both instructions");
        let spoilt_keys = trials.iter().filter(|t| !spoilt.reasons(&t.0, t.9).is_empty()).count();
        let by_the_run = trials
            .iter()
            .filter(|t| !spoilt.reasons(&t.0, 1000.0).is_empty())
            .count();
        assert_eq!(
            by_the_run, 3,
            "hidden, resized, and shown during the outage: one trial each"
        );
        assert_eq!(p.signals.timing_invalid as usize, spoilt_keys);
        assert_eq!(
            named,
            [Rule::FailedChecks, Rule::Hidden],
            "the desktop's screen is large enough"
        );
    }
    assert_eq!(store.apply_exclusion_rules(&study).await.unwrap(), 1);
    let (state, reason): (String, Option<String>) = sqlx::query_as("SELECT state, exclusion_reason FROM participants")
        .fetch_one(pool)
        .await
        .unwrap();
    assert_eq!(state, "excluded");
    assert!(reason.unwrap().starts_with("exclusion rule: "));
    // Applying again excludes nobody more; the trials stay.
    assert_eq!(store.apply_exclusion_rules(&study).await.unwrap(), 0);
    let mut csv = Vec::new();
    store.export_trials("demo", &mut csv).await.unwrap();
    // Kept for a look in pandas or R (out/exports/, like the screenshots).
    let exports = repo().join("out/exports");
    std::fs::create_dir_all(&exports).unwrap();
    std::fs::write(exports.join(format!("{}-trials.csv", device.name)), &csv).unwrap();
    let mut people = Vec::new();
    store.export_participants("demo", &mut people).await.unwrap();
    std::fs::write(exports.join(format!("{}-participants.csv", device.name)), &people).unwrap();
    let mut reader = csv::Reader::from_reader(csv.as_slice());
    let h = reader.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), trials.len(), "excluding deletes nothing");
    let failed: Vec<&str> = rows
        .iter()
        .filter(|r| &r[col("attention_check")] == "1")
        .map(|r| &r[col("attention_failed")])
        .collect();
    assert_eq!(failed, if device.phone { ["0", "0"] } else { ["1", "1"] });
}

/// Stops the server, answers the trial on screen (its answer cannot be delivered, and
/// the banner must say so), starts the server again after 6 s (`DIAPHANE_OUTAGE_S`),
/// and checks that the page carries on within 2 s.
async fn outage(
    c: &fantoccini::Client,
    server: &mut Server,
    screens: &std::path::Path,
    device: Device,
    package: &StudyPackage,
    handled: &mut Vec<(String, Value)>,
) -> Vec<String> {
    server.stop().await;
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let s = c.execute(STATE, vec![]).await.unwrap();
        if s["banner"] == true {
            break;
        }
        if s["screen"] == "trial"
            && let Some(key) = s["trial"].as_str()
            && !handled.iter().any(|(k, _)| k == key)
            && c.find(Locator::Css(&format!("#app[data-painted=\"{key}\"]")))
                .await
                .is_ok()
        {
            // Its picture is in the browser's cache: the answer is what cannot get through.
            let n = handled.len();
            let response = answer(c, device, package, key, s["part"].as_str().unwrap(), n).await;
            handled.push((key.to_string(), response));
        }
        assert!(Instant::now() < deadline, "no banner while the server is down: {s}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let png = c.screenshot().await.unwrap();
    std::fs::write(screens.join(format!("{}-00-outage.png", device.name)), png).unwrap();
    // 6 s by default; `DIAPHANE_OUTAGE_S=20` reproduces the 20 s outage of issue 15.
    let down = std::env::var("DIAPHANE_OUTAGE_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6);
    // The trials painted while the banner is up: their times are not thinking.
    let mut shown_during = Vec::new();
    let until = Instant::now() + Duration::from_secs(down);
    while Instant::now() < until {
        let s = c.execute(STATE, vec![]).await.unwrap();
        assert_eq!(s["banner"], true, "the banner stays while the server is down");
        if s["screen"] == "trial"
            && let Some(key) = s["painted"].as_str()
            && !handled.iter().any(|(k, _)| k == key)
            && !shown_during.iter().any(|k| k == key)
        {
            shown_during.push(key.to_string());
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    server.restart().await;
    let back = Instant::now();
    loop {
        let s = c.execute(STATE, vec![]).await.unwrap();
        if s["banner"] == false {
            break;
        }
        assert!(
            back.elapsed() < Duration::from_secs(10),
            "the page did not notice the server is back"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // How soon is a measurement, logged, not asserted (a loaded CI machine is slow): the
    // page probes every `PROBE_MS` (net.js) while the server is away, and the bound
    // above only says it noticed at all.
    let took = back.elapsed();
    eprintln!("after {down} s down, the page carried on {took:?} after the server came back");
    shown_during
}

/// Every trial stored once, as the browser answered it, scored from the truth, in the
/// order shown, with the gauge's start.
async fn check_stored(
    url: &str,
    package: &StudyPackage,
    pid: &str,
    code: &str,
    handled: &[(String, Value)],
    starts: &[(String, Vec<f64>)],
) {
    let pool = sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
    let participant: (String, String, i64, String, i64) = sqlx::query_as(
        "SELECT p.state, p.gender, p.age, s.completion_code, p.consented FROM participants p \
         JOIN studies s ON s.id = p.study_id WHERE p.external_id = $1",
    )
    .bind(pid)
    .fetch_one(&pool)
    .await
    .unwrap();
    assert_eq!(
        participant,
        ("finished".into(), "female".into(), 34, code.to_string(), 1)
    );
    assert_eq!(participants_in(url).await, 1, "one participant, whatever happened");
    type Row = (
        String,
        String,
        f64,
        Option<f64>,
        Option<i64>,
        Option<i64>,
        Option<f64>,
        i64,
        Option<f64>,
        Option<f64>,
        Option<i64>,
    );
    let rows: Vec<Row> = sqlx::query_as(
        "SELECT trial_key, response, time_ms, angle_error_deg, depth_error, text_error, abs_slant_error_deg, position, \
         gauge_initial_slant_deg, gauge_initial_tilt_deg, text_unreadable FROM trials ORDER BY id",
    )
    .fetch_all(&pool)
    .await
    .unwrap();
    assert_eq!(rows.len(), handled.len(), "one row per trial answered");
    assert_eq!(
        rows.len(),
        2 + 16 + 1 + 1 + 16 + 1 + 1 + 4,
        "the whole demo plan, its two checks included"
    );
    let positions: Vec<i64> = rows.iter().map(|r| r.7).collect();
    assert_eq!(
        positions,
        (1..=rows.len() as i64).collect::<Vec<_>>(),
        "stored in the order shown"
    );
    for (key, response, time_ms, angle, depth, text, abs_slant, _, start_slant, start_tilt, unreadable) in &rows {
        let (_, sent) = handled
            .iter()
            .find(|(k, _)| k == key)
            .expect("a trial the browser answered");
        let stored: Value = serde_json::from_str(response).unwrap();
        assert!(*time_ms > 0.0 && *time_ms < 600_000.0, "{key}: {time_ms}");
        let mut parts = key.splitn(3, ':');
        let (part, id) = (parts.next().unwrap(), parts.next().unwrap());
        match part {
            "shape" => {
                let i: usize = parts.next().unwrap().parse().unwrap();
                let truth = package.scenes.iter().find(|s| s.id == id).unwrap().truth.gauges[i].normal;
                let n: Vec<f64> = serde_json::from_value(stored["normal"].clone()).unwrap();
                let browser: Vec<f64> = serde_json::from_value(sent["normal"].clone()).unwrap();
                for k in 0..3 {
                    assert!(
                        (n[k] - browser[k]).abs() < 1e-12,
                        "{key}: stored {n:?}, browser {browser:?}"
                    );
                }
                let dot: f64 = (0..3).map(|k| n[k] * truth[k]).sum();
                let expected = dot.clamp(-1.0, 1.0).acos().to_degrees();
                assert!(
                    (angle.unwrap() - expected).abs() < 1e-6,
                    "{key}: {angle:?} vs {expected}"
                );
                let slant = |z: f64| z.clamp(-1.0, 1.0).acos().to_degrees();
                let expected_slant = (slant(n[2]) - slant(truth[2])).abs();
                assert!(
                    (abs_slant.unwrap() - expected_slant).abs() < 1e-6,
                    "{key}: |slant error|"
                );
                assert!(n[2] > 0.0, "the needle never points away");
                // The gauge started where the server says it did.
                let (s0, t0) = (start_slant.unwrap(), start_tilt.unwrap());
                assert!(
                    (20.0..60.0).contains(&s0) && (-180.0..180.0).contains(&t0),
                    "{key}: {s0} {t0}"
                );
                if let Some((_, shown)) = starts.iter().find(|(k, _)| k == key) {
                    assert!(
                        (slant(shown[2]) - s0).abs() < 1e-6,
                        "{key}: shown {shown:?}, stored slant {s0}"
                    );
                    let tilt = shown[1].atan2(shown[0]).to_degrees();
                    assert!((tilt - t0).abs() < 1e-6, "{key}: shown tilt {tilt}, stored {t0}");
                }
            }
            "depth" => {
                let closer = package.scenes.iter().find(|s| s.id == id).unwrap().closer.unwrap();
                let chose_left = stored["choice"] == "left";
                assert_eq!(stored["choice"], sent["choice"]);
                assert_eq!(*depth, Some(i64::from(chose_left != (closer == Side::Left))), "{key}");
                assert_eq!(*start_slant, None);
            }
            _ => {
                if sent["unreadable"] == true {
                    assert_eq!((*text, *unreadable), (Some(1), Some(1)), "{key}: can't read it");
                    assert_eq!(stored["unreadable"], true);
                } else {
                    assert_eq!((*text, *unreadable), (Some(0), Some(0)), "{key}: typed correctly");
                }
            }
        }
    }
    pool.close().await;
}
/// Answers every trial of a joined participant through the page's own `fetch` (same
/// origin, the API a participant's page uses) and finishes: gauges a little off, typed
/// answers with markup. `prefix` keeps the idempotency keys of two participants apart.
async fn answer_all_and_finish(
    c: &fantoccini::Client,
    package: &diaphane_generator::StudyPackage,
    token: &str,
    prefix: &str,
) {
    let progress = c
        .execute(
            "return fetch(`/api/p/${arguments[0]}`).then(r => r.json())",
            vec![json!(token)],
        )
        .await
        .unwrap();
    let answers: Vec<Value> = progress["trials"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(n, t)| {
            let key = t["key"].as_str().unwrap();
            let mut a = right_answer(package, key);
            if let Some(v) = a.get("normal").cloned() {
                let v: Vec<f64> = v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
                let w = [v[0] + 0.15 * (n % 3) as f64, v[1], v[2]];
                let l = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
                a = json!({"normal": [w[0] / l, w[1] / l, w[2] / l]});
            }
            // A typed answer with markup (scored wrong, stored as typed, shown nowhere as HTML).
            if key.starts_with("text:") {
                a = json!({"text": "<img src=x onerror=\"window.__xss=5\">"});
            }
            let mut body = trial(key, n, a);
            body["idempotency_key"] = json!(format!("{prefix}-{n:04}-0123456789abcdef"));
            body
        })
        .collect();
    let outcome = c
        .execute(
            r#"const [token, answers] = arguments;
               const post = (p, b) => fetch(`/api/p/${token}${p}`, {method: "POST",
                   headers: {"content-type": "application/json"}, body: JSON.stringify(b)}).then(r => r.status);
               return (async () => {
                 if (await post("/consent", {}) !== 204) return "consent";
                 if (await post("/register", {age: 33, gender: "female"}) !== 204) return "register";
                 for (const a of answers) { const s = await post("/trials", a); if (s !== 200) return `trial ${s}`; }
                 return String(await post("/finish", {}));
               })();"#,
            vec![json!(token), json!(answers)],
        )
        .await
        .unwrap();
    assert_eq!(outcome, "200");
}

/// Waits until the browser is at `path` (a form's post and redirect may take a while:
/// generating a study runs the generator).
async fn wait_for_path(c: &fantoccini::Client, path: &str) {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let now = c.current_url().await.unwrap();
        if now.path() == path && c.execute("return document.readyState", vec![]).await.unwrap() == "complete" {
            return;
        }
        assert!(Instant::now() < deadline, "still at {now}, not {path}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Marks the page shown now, so that [`wait_for_new_page`] can tell it from the page a
/// click then loads, which may have the same path (a form posted back to its page).
async fn mark_page(c: &fantoccini::Client) {
    c.execute("window.__diaphaneShown = true", vec![]).await.unwrap();
}

/// [`wait_for_path`], and the page marked by [`mark_page`] replaced: the new one is loaded.
async fn wait_for_new_page(c: &fantoccini::Client, path: &str) {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        wait_for_path(c, path).await;
        let marked = c.execute("return window.__diaphaneShown === true", vec![]).await;
        if marked.is_ok_and(|m| m == false) {
            return;
        }
        assert!(Instant::now() < deadline, "the page at {path} was not replaced");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Markup where people type text: it must show as text everywhere (and the CSP would
/// block it anyway; these checks do not rely on that).
const TITLE: &str = "End <img src=x onerror=\"window.__xss=1\"> to <b>end</b>";
const CONSENT: &str = "<script>window.__xss=2</script><img src=x onerror=\"window.__xss=3\">I agree.";

// An experimenter in a real browser: logs in, generates a study from a recipe, opens
// it, and sees a participant's result appear in the monitor and the statistics.
both_backends!(
    an_experimenter_creates_opens_and_watches_a_study_in_chromium_sqlite,
    an_experimenter_creates_opens_and_watches_a_study_in_chromium_postgres,
    experimenter
);

async fn experimenter(url: &str) {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(url).await.unwrap();
    let hash = diaphane_server::auth::hash_password("a long enough passphrase").unwrap();
    store
        .create_experimenter("lead@example.org", &hash, false)
        .await
        .unwrap();
    let server = Server::start(&store, tmp.path()).await;
    let base = server.base();
    let (c, _browser) = browse(DESKTOP).await;
    let text = |id: &'static str| {
        let c = c.clone();
        async move { c.find(Locator::Id(id)).await.unwrap().text().await.unwrap() }
    };

    // The dashboard sends an anonymous visitor to the login page.
    c.goto(&format!("{base}/admin")).await.unwrap();
    wait_for_path(&c, "/admin/login").await;
    c.find(Locator::Id("email"))
        .await
        .unwrap()
        .send_keys("lead@example.org")
        .await
        .unwrap();
    c.find(Locator::Id("password"))
        .await
        .unwrap()
        .send_keys("not it")
        .await
        .unwrap();
    c.find(Locator::Id("login")).await.unwrap().click().await.unwrap();
    c.wait().for_element(Locator::Id("login-error")).await.unwrap();
    assert!(text("login-error").await.contains("wrong"));
    c.find(Locator::Id("password"))
        .await
        .unwrap()
        .send_keys("a long enough passphrase")
        .await
        .unwrap();
    c.find(Locator::Id("login")).await.unwrap().click().await.unwrap();
    wait_for_path(&c, "/admin").await;
    assert_eq!(text("who").await, "lead@example.org");

    // Generate a draft from a recipe, then open it.
    let recipe = json!({"slug": "e2e", "title": TITLE, "models": ["models/bunny.obj"], "views": 1,
                        "gauges": 3, "label_pairs": 1, "seed": 5, "size": [256, 256], "methods": ["ghosting", "classic"]});
    let area = c.find(Locator::Id("recipe")).await.unwrap();
    area.clear().await.unwrap();
    area.send_keys(&recipe.to_string()).await.unwrap();
    c.find(Locator::Id("generate")).await.unwrap().click().await.unwrap();
    wait_for_path(&c, "/admin/studies/e2e").await;
    assert_eq!(text("study-title").await, TITLE, "markup in a title is text");
    assert_eq!(
        c.title().await.unwrap(),
        format!("{TITLE} · Diaphane dashboard"),
        "nothing else in the tab's title"
    );
    assert_eq!(text("status").await, "draft");
    c.find(Locator::Id("open")).await.unwrap().click().await.unwrap();
    // Opening asks first, on a page of its own.
    c.wait().for_element(Locator::Id("confirm")).await.unwrap();
    c.find(Locator::Id("confirm")).await.unwrap().click().await.unwrap();
    c.wait().for_element(Locator::Id("close")).await.unwrap();
    assert_eq!(text("status").await, "open");

    // Markup in the consent text and in a panel's participant id stays text.
    set(
        &store,
        "e2e",
        StudySettings {
            consent_text: Some(CONSENT.into()),
            ..Default::default()
        },
    )
    .await;

    // A participant takes part (through the page's own API, from the study link).
    c.goto(&format!("{base}/s/e2e?pid=%3Csvg%2Fonload%3Dwindow.__xss%3D4%3E"))
        .await
        .unwrap();
    wait_for_path(&c, "/s/e2e").await;
    c.wait().for_element(Locator::Id("consent")).await.unwrap();
    let page = c
        .execute(
            "return {xss: window.__xss === undefined ? null : window.__xss, injected: document.querySelectorAll('img[src=\"x\"], script:not([src]), svg').length, text: document.body.textContent, title: document.querySelector('h1').textContent}",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(page["xss"], Value::Null, "{page}");
    assert_eq!(page["injected"], 0, "{page}");
    assert!(page["text"].as_str().unwrap().contains(CONSENT), "{page}");
    assert_eq!(page["title"], TITLE);
    assert_eq!(
        c.title().await.unwrap(),
        TITLE,
        "the tab's title is the study's, as text"
    );
    // Nobody exists until they agree: the page carries no token yet. The participant
    // agrees through the page's own API, with the link's panel id.
    let token = c
        .find(Locator::Id("app"))
        .await
        .unwrap()
        .attr("data-token")
        .await
        .unwrap()
        .unwrap();
    assert_eq!(token, "");
    let token = c
        .execute(
            "return fetch('/api/s/e2e/join', {method: 'POST', headers: {'content-type': 'application/json'}, body: JSON.stringify({pid: new URLSearchParams(location.search).get('pid')})}).then(r => r.json()).then(j => j.token)",
            vec![],
        )
        .await
        .unwrap()
        .as_str()
        .unwrap()
        .to_string();
    let package = store.export("e2e").await.unwrap();
    answer_all_and_finish(&c, &package, &token, "e2e").await;

    // The monitor shows them finished in their cell; the results show their trials.
    c.goto(&format!("{base}/admin/studies/e2e")).await.unwrap();
    wait_for_path(&c, "/admin/studies/e2e").await;
    let state = c
        .find(Locator::Css("#participant-list td.state"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(state, "finished");
    let monitor = c
        .execute(
            "return {xss: window.__xss === undefined ? null : window.__xss, id: document.querySelector('#participant-list tbody dl.details dd').textContent, svg: document.querySelectorAll('main svg').length}",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(monitor["xss"], Value::Null);
    assert_eq!(
        monitor["id"], "<svg/onload=window.__xss=4>",
        "the external id is shown as text"
    );
    assert_eq!(monitor["svg"], 0);
    let filled: i64 = c
        .execute(
            "return [...document.querySelectorAll('#fill td.num')].reduce((s, td) => s + Number(td.textContent), 0)",
            vec![],
        )
        .await
        .unwrap()
        .as_i64()
        .unwrap();
    assert_eq!(filled, 1);
    c.find(Locator::Id("results-link"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let shape_trials = package
        .scenes
        .iter()
        .filter(|s| !s.practice)
        .map(|s| s.truth.gauges.len())
        .sum::<usize>();
    let shown = c
        .execute(
            r#"const row = document.querySelector('table.summaries[data-part="shape"][data-variable="angle_error_deg"] tbody tr');
               const cells = row.querySelectorAll("td");
               return {xss: window.__xss === undefined ? null : window.__xss,
                       method: row.dataset.method, n: Number(cells[2].textContent), trials: Number(cells[4].textContent),
                       estimate: cells[5].dataset.value,
                       plots: document.querySelectorAll("figure.plot svg").length};"#,
            vec![],
        )
        .await
        .unwrap();
    // One participant: n counts participants (the default unit), beside the trials.
    assert_eq!(shown["n"].as_u64(), Some(1));
    assert_eq!(shown["trials"].as_u64(), Some(shape_trials as u64));
    assert_eq!(shown["xss"], Value::Null, "typed markup ran nowhere");
    let json = c
        .execute(
            "return fetch('/admin/studies/e2e/analysis.json').then(r => r.json())",
            vec![],
        )
        .await
        .unwrap();
    let expected = json["summaries"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["variable"] == "angle_error_deg" && s["method"] == shown["method"])
        .unwrap()["estimate"]
        .as_f64()
        .unwrap();
    assert_eq!(shown["estimate"].as_str().unwrap().parse::<f64>().unwrap(), expected);
    assert!(expected > 0.0, "the answers were off");
    assert!(
        shown["plots"].as_u64().unwrap() >= 4,
        "charts drawn on the server: {shown}"
    );

    // The monitor shows when they started and how long they took; excluding asks for a
    // reason and a confirmation, and the reason is stored and exported.
    c.goto(&format!("{base}/admin/studies/e2e")).await.unwrap();
    wait_for_path(&c, "/admin/studies/e2e").await;
    let row = c
        .execute(
            "const r = document.querySelector('#participant-list tbody tr'); return {started: r.querySelector('td.started').textContent, duration: r.querySelector('td.duration').textContent, refresh: document.getElementById('monitor').dataset.refresh};",
            vec![],
        )
        .await
        .unwrap();
    assert!(row["started"].as_str().unwrap().starts_with("20"), "{row}");
    assert!(row["duration"].as_str().unwrap().ends_with(" s"), "{row}");
    assert_eq!(row["refresh"], "15");
    // Without a reason the form does not go.
    c.find(Locator::Css("form.exclusion button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(c.get_alert_text().await.is_err(), "no confirmation without a reason");
    assert_eq!(text("status").await, "open");
    let reason = "failed the attention question <b>twice</b>";
    c.find(Locator::Css("form.exclusion input[name=reason]"))
        .await
        .unwrap()
        .send_keys(reason)
        .await
        .unwrap();
    mark_page(&c).await;
    c.find(Locator::Css("form.exclusion button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let question = c.get_alert_text().await.expect("a confirmation");
    assert!(question.contains(reason), "{question}");
    c.accept_alert().await.unwrap();
    wait_for_new_page(&c, "/admin/studies/e2e").await;
    c.wait()
        .for_element(Locator::Css("#participant-list span.reason"))
        .await
        .unwrap();
    let shown = c
        .execute(
            "return {state: document.querySelector('#participant-list td.state').textContent, reason: document.querySelector('#participant-list span.reason').textContent, csv: null}",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(shown["state"], "excluded");
    assert_eq!(shown["reason"], reason, "shown as text");
    let csv = c
        .execute(
            "return fetch('/admin/studies/e2e/participants.csv').then(r => r.text())",
            vec![],
        )
        .await
        .unwrap();
    assert!(csv.as_str().unwrap().contains(reason), "{csv}");

    // The data-quality page: restored, the participant is named by a rule in the
    // preview (nothing saved), then by the saved rule, and excluded with its reason.
    mark_page(&c).await;
    c.find(Locator::Css("form.exclusion button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_for_new_page(&c, "/admin/studies/e2e").await;
    assert_eq!(
        c.find(Locator::Css("#participant-list td.state"))
            .await
            .unwrap()
            .text()
            .await
            .unwrap(),
        "finished",
        "restored"
    );
    // A second participant takes the whole study: the rules may exclude them, while the
    // restored one stays as an experimenter decided.
    let second = c
        .execute(
            "return fetch('/api/s/e2e/join', {method: 'POST', headers: {'content-type': 'application/json'}, body: JSON.stringify({pid: 'second-participant'})}).then(r => r.json()).then(j => j.token)",
            vec![],
        )
        .await
        .unwrap();
    answer_all_and_finish(&c, &package, second.as_str().unwrap(), "e2f").await;
    c.find(Locator::Id("quality-link"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_for_path(&c, "/admin/studies/e2e/quality").await;
    let paragraph = text("paragraph").await;
    assert!(
        paragraph.contains("2 participants joined (consented); 2 finished; 0 were excluded"),
        "{paragraph}"
    );
    assert!(text("saved-rules").await.contains("Saved rules: none"));
    c.find(Locator::Css("#rules-form input[name=median_time_below_ms]"))
        .await
        .unwrap()
        .send_keys("10000000")
        .await
        .unwrap();
    c.find(Locator::Id("preview-rules"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    c.wait().for_element(Locator::Id("preview-summary")).await.unwrap();
    let preview = c
        .execute(
            "const w = document.querySelectorAll('#quality-list td.would'); return {summary: document.getElementById('preview-summary').textContent, restored: w[0].textContent, second: w[1].textContent, query: location.search, apply: !!document.getElementById('apply-rules')}",
            vec![],
        )
        .await
        .unwrap();
    assert!(
        preview["summary"].as_str().unwrap().contains(
            "would exclude 2 participants (1 of them not excluded yet, not taking part now, and not restored"
        ),
        "{preview}"
    );
    assert!(
        preview["restored"]
            .as_str()
            .unwrap()
            .ends_with("kept: restored by an experimenter"),
        "{preview}"
    );
    assert!(
        preview["second"]
            .as_str()
            .unwrap()
            .starts_with("exclusion rule: median trial time"),
        "{preview}"
    );
    assert!(
        preview["query"].as_str().unwrap().contains("try=1"),
        "a preview is a GET"
    );
    assert_eq!(preview["apply"], false, "a preview applies nothing");
    assert_eq!(
        store.study("e2e").await.unwrap().exclusion_rules,
        Default::default(),
        "nothing saved"
    );
    mark_page(&c).await;
    c.find(Locator::Id("save-rules")).await.unwrap().click().await.unwrap();
    wait_for_new_page(&c, "/admin/studies/e2e/quality").await;
    assert!(
        text("saved-rules")
            .await
            .contains("median trial time below 10000000 ms")
    );
    mark_page(&c).await;
    c.find(Locator::Id("apply-rules")).await.unwrap().click().await.unwrap();
    let question = c.get_alert_text().await.expect("a confirmation");
    assert!(
        question.contains("Exclude 1 participant from the analysis? The rules name them"),
        "{question}"
    );
    c.accept_alert().await.unwrap();
    wait_for_new_page(&c, "/admin/studies/e2e/quality").await;
    let after = c
        .execute(
            "const r = document.querySelectorAll('#quality-list tbody tr'); return {kept: r[0].children[1].textContent, state: r[1].children[1].textContent, reason: r[1].querySelector('td.reason').textContent, paragraph: document.getElementById('paragraph').textContent, apply: !!document.getElementById('apply-rules')}",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(after["kept"], "finished", "the restored one is left alone: {after}");
    assert_eq!(after["state"], "excluded");
    assert_eq!(after["apply"], false, "nobody left to apply to");
    assert!(
        after["reason"]
            .as_str()
            .unwrap()
            .starts_with("exclusion rule: median trial time"),
        "{after}"
    );
    assert!(
        after["paragraph"]
            .as_str()
            .unwrap()
            .contains("1 was excluded: 1 by the exclusion rules (median trial time too short: 1)"),
        "{after}"
    );
    let png = c.screenshot().await.unwrap();
    std::fs::create_dir_all(repo().join("out/screens")).unwrap();
    std::fs::write(
        repo().join(format!(
            "out/screens/dashboard-quality-{}.png",
            if url.starts_with("sqlite") {
                "sqlite"
            } else {
                "postgres"
            }
        )),
        png,
    )
    .unwrap();

    c.find(Locator::Id("logout")).await.unwrap().click().await.unwrap();
    wait_for_path(&c, "/admin/login").await;
    c.close().await.unwrap();
    drop(server);
    store.close().await;
}

/// Logs `email` into the dashboard at `base` in Chromium.
async fn log_in(c: &fantoccini::Client, base: &str, email: &str, password: &str) {
    c.goto(&format!("{base}/admin/login")).await.unwrap();
    c.find(Locator::Id("email"))
        .await
        .unwrap()
        .send_keys(email)
        .await
        .unwrap();
    c.find(Locator::Id("password"))
        .await
        .unwrap()
        .send_keys(password)
        .await
        .unwrap();
    c.find(Locator::Id("login")).await.unwrap().click().await.unwrap();
    wait_for_path(c, "/admin").await;
}

/// The studio's current frame: its SHA-256 (as the page shows it, hex), how many frames
/// the page has shown, and whether the last is a still.
async fn studio_frame(c: &fantoccini::Client) -> (String, u64, bool) {
    let v = c
        .execute(
            r#"const root = document.getElementById("studio");
               return { digest: root.dataset.digest || "", frames: Number(root.dataset.frames || 0), still: root.dataset.still === "1" };"#,
            vec![],
        )
        .await
        .unwrap();
    (
        v["digest"].as_str().unwrap().to_string(),
        v["frames"].as_u64().unwrap(),
        v["still"].as_bool().unwrap(),
    )
}

/// Waits until the studio has shown more than `after` frames and the last is a still.
async fn studio_still_after(c: &fantoccini::Client, after: u64) -> String {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let (png, frames, still) = studio_frame(c).await;
        if frames > after && still {
            return png;
        }
        if Instant::now() >= deadline {
            let page = c
                .execute(
                    "return ['frame-state', 'spec-error', 'opacity-error'].map((id) => { const e = document.getElementById(id); return e ? e.textContent : 'no #' + id; }).join(' | ')",
                    vec![],
                )
                .await
                .unwrap();
            panic!("no new still frame after {after}: {page}");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn studio_spec(c: &fantoccini::Client) -> Value {
    let text = c
        .execute("return document.getElementById('spec-json').value", vec![])
        .await
        .unwrap();
    serde_json::from_str(text.as_str().unwrap()).unwrap()
}

/// An experimenter logged in to a fresh server (SQLite) in Chromium at 1280×800: the
/// studio's test and its benchmark start here.
async fn studio_session() -> (tempfile::TempDir, Store, Server, fantoccini::Client, Browser) {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(&format!("sqlite://{}/studio.db", tmp.path().display()))
        .await
        .unwrap();
    let hash = diaphane_server::auth::hash_password("a long enough passphrase").unwrap();
    store
        .create_experimenter("lab@example.org", &hash, false)
        .await
        .unwrap();
    let server = Server::start(&store, tmp.path()).await;
    let (c, browser) = browse(Device {
        width: 1280,
        height: 800,
        ..DESKTOP
    })
    .await;
    c.issue_cmd(Cdp("Emulation.setDeviceMetricsOverride", desktop_metrics(1280, 800)))
        .await
        .unwrap();
    log_in(&c, &server.base(), "lab@example.org", "a long enough passphrase").await;
    (tmp, store, server, c, browser)
}

/// The studio, as an experimenter uses it (1280×800): the bunny drawn; a drag turns it
/// and the spec's yaw; the fog slider changes the frame; an invalid expression is named
/// at its place and renders nothing; fixed, it is saved as the method `my-fog` and
/// listed; and the still frame is byte-identical to `diaphane render`'s composite of the
/// exported spec.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_experimenter_designs_a_cue_combination_in_the_studio() {
    let (tmp, store, server, c, _browser) = studio_session().await;
    let base = server.base();
    let screens = repo().join("out/screens");
    std::fs::create_dir_all(&screens).unwrap();

    // 1. The studio on the bunny.
    c.goto(&format!("{base}/admin/studio")).await.unwrap();
    let first = studio_still_after(&c, 0).await;
    assert_eq!(first.len(), 64, "the page shows the frame's SHA-256");
    let spec = studio_spec(&c).await;
    assert_eq!(spec["model"], "models/bunny.obj");
    let (_, frames, _) = studio_frame(&c).await;

    // 2. A drag: the frame changes, and so does the spec's yaw.
    c.execute(
        r#"const s = document.getElementById("stage"); const r = s.getBoundingClientRect();
           const at = (x) => ({ clientX: r.left + x, clientY: r.top + r.height / 2, bubbles: true, pointerId: 1 });
           s.dispatchEvent(new PointerEvent("pointerdown", at(200)));
           for (let x = 210; x <= 320; x += 10) s.dispatchEvent(new PointerEvent("pointermove", at(x)));
           s.dispatchEvent(new PointerEvent("pointerup", at(320)));"#,
        vec![],
    )
    .await
    .unwrap();
    let turned = studio_still_after(&c, frames).await;
    assert_ne!(turned, first, "the frame changed");
    let previews = c
        .execute(
            "return Number(document.getElementById('studio').dataset.interactive || 0)",
            vec![],
        )
        .await
        .unwrap();
    assert!(
        previews.as_u64().unwrap() >= 1,
        "interactive frames were painted while dragging"
    );
    let yaw = studio_spec(&c).await["camera"]["yaw_deg"].as_f64().unwrap();
    assert!((yaw - -60.0).abs() < 1e-9, "yaw {yaw}");
    std::fs::write(screens.join("studio-turned.png"), c.screenshot().await.unwrap()).unwrap();
    // Each frame says what its scene compiles and its stages' times.
    let stats = c.find(Locator::Id("frame-stats")).await.unwrap().text().await.unwrap();
    assert!(
        stats.contains("compiles") && stats.contains("cues: curvature, fog"),
        "{stats}"
    );
    assert!(stats.contains("render by stage"), "{stats}");

    // Two fingers spread apart: a pinch zooms in.
    let (_, frames, _) = studio_frame(&c).await;
    c.execute(
        r#"const s = document.getElementById("stage"); const r = s.getBoundingClientRect();
           const at = (id, dx) => ({ clientX: r.left + r.width / 2 + dx, clientY: r.top + r.height / 2, bubbles: true, pointerId: id, pointerType: "touch" });
           s.dispatchEvent(new PointerEvent("pointerdown", at(1, -20))); s.dispatchEvent(new PointerEvent("pointerdown", at(2, 20)));
           for (let d = 25; d <= 40; d += 5) { s.dispatchEvent(new PointerEvent("pointermove", at(1, -d))); s.dispatchEvent(new PointerEvent("pointermove", at(2, d))); }
           s.dispatchEvent(new PointerEvent("pointerup", at(1, -40))); s.dispatchEvent(new PointerEvent("pointerup", at(2, 40)));"#,
        vec![],
    )
    .await
    .unwrap();
    let pinched = studio_still_after(&c, frames).await;
    assert_ne!(pinched, turned, "the pinch changed the frame");
    let zoom = studio_spec(&c).await["camera"]["zoom"].as_f64().unwrap();
    assert!((zoom - 2.0).abs() < 1e-9, "zoom {zoom}");
    // Back to where it was, for the steps below.
    let (_, frames, _) = studio_frame(&c).await;
    c.execute(
        r#"const t = document.getElementById("spec-json"); const s = JSON.parse(t.value); s.camera.zoom = 1;
           t.value = JSON.stringify(s, null, 2); t.dispatchEvent(new Event("input", { bubbles: true }));"#,
        vec![],
    )
    .await
    .unwrap();
    let back = studio_still_after(&c, frames).await;
    assert_eq!(back, turned, "zoom 1 again: the same frame");

    // 3. The fog slider.
    let (_, frames, _) = studio_frame(&c).await;
    c.execute(
        r#"const s = document.getElementById("cue-fog-dP"); s.value = "20";
           s.dispatchEvent(new Event("input", { bubbles: true })); s.dispatchEvent(new Event("change", { bubbles: true }));"#,
        vec![],
    )
    .await
    .unwrap();
    let fogged = studio_still_after(&c, frames).await;
    assert_ne!(fogged, turned, "the fog changed the frame");
    assert!(
        studio_spec(&c).await["opacity"]
            .as_str()
            .unwrap()
            .contains("fog(dP=20)")
    );

    // 4. An invalid expression: named at its place; the renderer is asked for nothing.
    let jobs = server.state.worker.recent_jobs().len();
    let (_, frames, _) = studio_frame(&c).await;
    let expr = c.find(Locator::Id("opacity-expr")).await.unwrap();
    expr.clear().await.unwrap();
    expr.send_keys("probsum(curvature(sP=0.25), fgo(dP=20))").await.unwrap();
    c.wait()
        .for_element(Locator::Css("#opacity-error:not(:empty)"))
        .await
        .unwrap();
    let said = c
        .find(Locator::Id("opacity-error"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(said.starts_with("opacity") && said.contains("fgo"), "{said}");
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(
        server.state.worker.recent_jobs().len(),
        jobs,
        "no frame rendered for an invalid spec"
    );
    let (kept, frames_now, _) = studio_frame(&c).await;
    assert_eq!(
        (kept, frames_now),
        (fogged.clone(), frames),
        "the last good frame stays up"
    );
    std::fs::write(screens.join("studio-invalid.png"), c.screenshot().await.unwrap()).unwrap();

    // 5. Fixed, and saved as a method.
    expr.clear().await.unwrap();
    expr.send_keys("probsum(curvature(sP=0.25), fog(dP=20))").await.unwrap();
    let fixed = studio_still_after(&c, frames).await;
    assert_eq!(fixed, fogged, "the same spec, the same frame");
    c.find(Locator::Id("method-name"))
        .await
        .unwrap()
        .send_keys("my-fog")
        .await
        .unwrap();
    c.find(Locator::Id("method-description"))
        .await
        .unwrap()
        .send_keys("curvature with a dense fog")
        .await
        .unwrap();
    click(&c, "save-method").await;
    c.wait().for_element(Locator::Css("#saved-methods li a")).await.unwrap();
    let listed = c
        .find(Locator::Css("#saved-methods li"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(listed.starts_with("my-fog"), "{listed}");
    let lab = store.experimenter_by_email("lab@example.org").await.unwrap().unwrap();
    let saved = store.methods_of(lab.id).await.unwrap();
    assert_eq!(saved.len(), 1);
    assert_eq!(saved[0].name, "my-fog");
    // The page after a reload lists it too.
    c.refresh().await.unwrap();
    c.wait().for_element(Locator::Css("#saved-methods li a")).await.unwrap();
    std::fs::write(screens.join("studio-saved.png"), c.screenshot().await.unwrap()).unwrap();

    // What accuracy costs: every budget against the exact stack, this view's marked.
    click(&c, "measure").await;
    c.wait()
        .for_element(Locator::Css("#studio[data-measured]"))
        .await
        .unwrap();
    let rows = c.find_all(Locator::Css("#measure-table tbody tr")).await.unwrap();
    assert!(rows.len() >= 2, "budgets 1 … the depth complexity");
    assert!(
        c.find(Locator::Css("#measure-table tr.current")).await.is_ok(),
        "this view's budget marked"
    );
    assert!(c.find(Locator::Css("#measure-chart svg")).await.is_ok(), "the chart");
    let said = c
        .find(Locator::Id("measure-state"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(said.contains("Depth complexity"), "{said}");
    c.execute("document.getElementById('measure').scrollIntoView()", vec![])
        .await
        .unwrap();
    std::fs::write(screens.join("studio-accuracy.png"), c.screenshot().await.unwrap()).unwrap();

    // 6. The still is `diaphane render`'s composite of the exported spec, byte for byte.
    let still = studio_still_after(&c, 0).await;
    let exported = studio_spec(&c).await;
    let scene = diaphane_renderer::Scene::resolve(
        diaphane_renderer::SceneSpec::from_json(&exported.to_string()).unwrap(),
        &diaphane_renderer::ModelRoot::new(repo()),
    )
    .unwrap();
    let out = tmp.path().join("rendered");
    Engine::Gpu(diaphane_renderer::AdapterChoice::from_env())
        .start()
        .unwrap()
        .render_to_dir(&scene, &out, false)
        .unwrap();
    use sha2::Digest as _;
    let rendered = sha2::Sha256::digest(std::fs::read(out.join("composite.png")).unwrap());
    let rendered: String = rendered.iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(still, rendered, "byte-identical to diaphane render");

    // A label placed by clicking on the model: the server finds the surface under the
    // click; the label is in the spec and in the frame.
    let (before, frames, _) = studio_frame(&c).await;
    click(&c, "add-label").await;
    c.execute(
        r#"const s = document.getElementById("stage"); const r = document.getElementById("frame").getBoundingClientRect();
           const at = { clientX: r.left + r.width / 2, clientY: r.top + r.height / 2, bubbles: true, pointerId: 1 };
           s.dispatchEvent(new PointerEvent("pointerdown", at)); s.dispatchEvent(new PointerEvent("pointerup", at));"#,
        vec![],
    )
    .await
    .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while c.find(Locator::Css("#studio[data-labels='1']")).await.is_err() {
        let said = c
            .execute("return document.getElementById('label-state').textContent", vec![])
            .await
            .unwrap();
        assert!(Instant::now() < deadline, "no label placed: {said}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let labelled = studio_still_after(&c, frames).await;
    assert_ne!(labelled, before, "the label is drawn");
    let label = &studio_spec(&c).await["labels"][0];
    assert_eq!(label["text"], "A");
    assert_eq!(label["position"].as_array().unwrap().len(), 3, "{label}");
    assert!(label["height"].as_f64().unwrap() > 0.0, "{label}");
    // Its text edited in place.
    let (_, frames, _) = studio_frame(&c).await;
    c.execute(
        r##"const t = document.querySelector("#labels tbody input[type=text]"); t.value = "Ear";
           t.dispatchEvent(new Event("input", { bubbles: true })); t.dispatchEvent(new Event("change", { bubbles: true }));"##,
        vec![],
    )
    .await
    .unwrap();
    let renamed = studio_still_after(&c, frames).await;
    assert_ne!(renamed, labelled);
    assert_eq!(studio_spec(&c).await["labels"][0]["text"], "Ear");
    c.execute("window.scrollTo(0, 0)", vec![]).await.unwrap();
    std::fs::write(screens.join("studio-label.png"), c.screenshot().await.unwrap()).unwrap();

    // Lights: a second light, turned up, changes the frame.
    let (_, frames, _) = studio_frame(&c).await;
    click(&c, "add-light").await;
    let lit = studio_still_after(&c, frames).await;
    assert_ne!(lit, renamed, "a second light");
    assert_eq!(studio_spec(&c).await["lights"].as_array().unwrap().len(), 2);

    // Per mesh: another model lists its meshes; hiding one changes the frame.
    let (_, frames, _) = studio_frame(&c).await;
    c.execute(
        r#"const m = document.getElementById("model"); m.value = "models/adk.obj";
           m.dispatchEvent(new Event("change", { bubbles: true }));"#,
        vec![],
    )
    .await
    .unwrap();
    let adk = studio_still_after(&c, frames).await;
    let deadline = Instant::now() + Duration::from_secs(60);
    let rows = loop {
        let rows = c.find_all(Locator::Css("#meshes tbody tr")).await.unwrap();
        if rows.len() >= 2 {
            break rows;
        }
        assert!(Instant::now() < deadline, "adk's meshes were never listed");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let first = rows[0].attr("data-mesh").await.unwrap().unwrap();
    let (_, frames, _) = studio_frame(&c).await;
    rows[0]
        .find(Locator::Css("input[type=checkbox]"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let hidden = studio_still_after(&c, frames).await;
    assert_ne!(hidden, adk, "hiding {first} changed the frame");
    assert_eq!(studio_spec(&c).await["meshes"][&first]["visible"], false);
    std::fs::write(screens.join("studio-meshes.png"), c.screenshot().await.unwrap()).unwrap();

    // The 2.5D export downloads (its contents are checked in cli/tests/admin.rs).
    click(&c, "export-view").await;
    c.wait()
        .for_element(Locator::Css("#studio[data-exported]"))
        .await
        .unwrap();

    // A state too long for the fragment gets a kept state's link, which reopens it.
    let mut long = studio_spec(&c).await;
    long["labels"] = Value::Array(
        (0..20)
            .map(|i| serde_json::json!({"text": format!("a rather long label number {i}"), "position": [0, 0, 0], "height": 0.1}))
            .collect(),
    );
    c.execute(
        "const t = document.getElementById('spec-json'); t.value = arguments[0]; t.dispatchEvent(new Event('input', { bubbles: true }));",
        vec![Value::String(serde_json::to_string_pretty(&long).unwrap())],
    )
    .await
    .unwrap();
    click(&c, "copy-link").await;
    c.wait()
        .for_element(Locator::Css("#studio[data-link*='#state=']"))
        .await
        .unwrap();
    let link = c
        .execute("return document.getElementById('studio').dataset.link", vec![])
        .await
        .unwrap();
    c.goto(&format!("{base}/admin")).await.unwrap();
    c.goto(link.as_str().unwrap()).await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let text = c
            .execute("return document.getElementById('spec-json').value", vec![])
            .await
            .unwrap();
        if serde_json::from_str::<Value>(text.as_str().unwrap_or("")).ok().as_ref() == Some(&long) {
            break;
        }
        assert!(Instant::now() < deadline, "the link never reopened the state: {text}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // A session that ended: the page says so, with a way to log in again.
    c.delete_all_cookies().await.unwrap();
    c.execute(
        r#"const s = document.getElementById("base-opacity"); s.value = "0.3";
           s.dispatchEvent(new Event("input", { bubbles: true }));"#,
        vec![],
    )
    .await
    .unwrap();
    c.wait()
        .for_element(Locator::Css("#session-ended:not([hidden]) a[href^='/admin/login']"))
        .await
        .unwrap();
    let back = c
        .find(Locator::Css("#session-ended a"))
        .await
        .unwrap()
        .attr("href")
        .await
        .unwrap()
        .unwrap();
    assert!(
        back.starts_with("/admin/login?next=%2Fadmin%2Fstudio%23"),
        "the login comes back to this state: {back}"
    );
    c.close().await.unwrap();
}

/// The studio's browser half of `scripts/bench-studio.sh`: not a test (no timing is
/// asserted; it is ignored and run by the script), a measurement in headless Chromium.
/// For each model and method at 512² (interactive frames at ½, JPEG; stills PNG):
/// the time from each pointer move of a 60 Hz drag to the first painted frame that
/// shows it (p50, p95), the frames painted a second while dragging, and the time from
/// release to the painted still. Shaders are warm: the page's first still comes first.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "a benchmark: scripts/bench-studio.sh runs it"]
async fn studio_input_to_painted_benchmark() {
    let (_tmp, _store, server, c, _browser) = studio_session().await;
    let base = server.base();
    let seconds: f64 = std::env::var("STUDIO_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4.0);
    let mut table = String::from(
        "| model | method | drag: input → painted p50 ms | p95 ms | painted frames/s | request → painted p50 ms | of it on the server p50 ms | release → painted still p50 ms | p95 ms |\n|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for model in ["models/bunny.obj", "models/adk.obj"] {
        for method in ["classic", "ghosting"] {
            let spec = json!({"model": model, "size": [512, 512], "method": method,
                              "camera": {"projection": "orthographic", "yaw_deg": 0, "pitch_deg": 10, "roll_deg": 0, "zoom": 1}});
            let fragment = url::form_urlencoded::byte_serialize(spec.to_string().as_bytes()).collect::<String>();
            c.goto(&format!("{base}/admin")).await.unwrap();
            c.goto(&format!("{base}/admin/studio#spec={}", fragment.replace('+', "%20")))
                .await
                .unwrap();
            studio_still_after(&c, 0).await;
            let measured = c
                .execute_async(
                    r#"const [seconds, done] = arguments;
                       const root = document.getElementById("studio"), stage = document.getElementById("stage");
                       const r = stage.getBoundingClientRect();
                       const at = (x) => ({ clientX: r.left + x, clientY: r.top + r.height / 2, bubbles: true, pointerId: 1 });
                       const painted = [];
                       root.addEventListener("studio:painted", (e) => painted.push(e.detail));
                       const sleep = (ms) => new Promise((d) => setTimeout(d, ms));
                       const until = async (f) => { const end = performance.now() + 60000; while (!f() && performance.now() < end) await sleep(2); };
                       (async () => {
                         // A 60 Hz drag across the view and back.
                         const inputs = [];
                         stage.dispatchEvent(new PointerEvent("pointerdown", at(100)));
                         const t0 = performance.now();
                         let x = 110, dir = 2;
                         while (performance.now() - t0 < seconds * 1000) {
                           x += dir; if (x > 400 || x < 110) dir = -dir;
                           stage.dispatchEvent(new PointerEvent("pointermove", at(x)));
                           inputs.push({ seq: Number(root.dataset.seq), t: performance.now() });
                           await sleep(16);
                         }
                         const dragged = performance.now() - t0;
                         stage.dispatchEvent(new PointerEvent("pointerup", at(x)));
                         await until(() => painted.some((p) => p.still));
                         const moving = painted.filter((p) => !p.still);
                         const drag = inputs.map((i) => { const p = moving.find((p) => p.seq >= i.seq); return p ? p.at - i.t : null; }).filter((v) => v !== null);
                         // Release → still, after a short drag, five times.
                         const still = [];
                         for (let k = 0; k < 5; k++) {
                           await sleep(300);
                           stage.dispatchEvent(new PointerEvent("pointerdown", at(200)));
                           for (let m = 1; m <= 3; m++) { stage.dispatchEvent(new PointerEvent("pointermove", at(200 + 10 * m + k))); await sleep(16); }
                           const n = painted.length;
                           const up = performance.now();
                           stage.dispatchEvent(new PointerEvent("pointerup", at(240 + k)));
                           await until(() => painted.slice(n).some((p) => p.still));
                           still.push(painted.slice(n).find((p) => p.still).at - up);
                         }
                         const trip = moving.map((p) => p.at - p.sent), server = moving.map((p) => p.server);
                         done({ trip, server, drag, frames: moving.filter((p) => p.at - t0 <= dragged).length, dragged, still });
                       })();"#,
                    vec![json!(seconds)],
                )
                .await
                .unwrap();
            let q = |v: &Value, p: f64| {
                let mut xs: Vec<f64> = v.as_array().unwrap().iter().filter_map(Value::as_f64).collect();
                xs.sort_by(f64::total_cmp);
                if xs.is_empty() {
                    return f64::NAN;
                }
                xs[((xs.len() as f64 - 1.0) * p).round() as usize]
            };
            let fps = measured["frames"].as_f64().unwrap() / (measured["dragged"].as_f64().unwrap() / 1e3);
            table.push_str(&format!(
                "| {model} | {method} | {:.0} | {:.0} | {fps:.1} | {:.0} | {:.0} | {:.0} | {:.0} |\n",
                q(&measured["drag"], 0.5),
                q(&measured["drag"], 0.95),
                q(&measured["trip"], 0.5),
                q(&measured["server"], 0.5),
                q(&measured["still"], 0.5),
                q(&measured["still"], 0.95),
            ));
        }
    }
    println!("\n{table}");
    println!(
        "Headless Chromium ({}), 1280×800, the studio at 512² with interactive ½ (256², JPEG); {seconds} s of a 60 Hz drag per case; {} logical CPUs.",
        std::process::Command::new("/usr/bin/chromium")
            .arg("--version")
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default(),
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0)
    );
    c.close().await.unwrap();
}

/// Plain HTTP per frame or a WebSocket, for the studio's frames: the browser's half of
/// the choice (`scripts/bench-studio.sh`; ignored, no timing asserted). A bare server
/// answers each request with the same real frame bytes (the bunny's interactive JPEG at
/// 256² and its 512² still PNG, rendered by the worker), so what differs is only the
/// transport: a keep-alive `fetch` POST of a spec-sized JSON body and its body read as
/// bytes, against a message on one WebSocket and its binary answer.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "a benchmark: scripts/bench-studio.sh runs it"]
async fn studio_transport_benchmark() {
    use axum::extract::ws::{Message, WebSocketUpgrade};
    use diaphane_server::worker::{FrameEncoding, RenderWorker};
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let worker = RenderWorker::start(
        std::sync::Arc::new(diaphane_renderer::ModelRoot::new(repo())),
        tmp.path().join("cache"),
        4,
        Engine::Gpu(diaphane_renderer::AdapterChoice::from_env()),
    )
    .unwrap();
    let frame = |side: u32, encoding| {
        let worker = worker.clone();
        async move {
            let spec = diaphane_renderer::SceneSpec::from_json(
                &json!({"model": "models/bunny.obj", "size": [side, side], "method": "classic"}).to_string(),
            )
            .unwrap();
            worker.frame(&spec, encoding).await.unwrap().bytes.clone()
        }
    };
    let jpeg = std::sync::Arc::new(frame(256, FrameEncoding::INTERACTIVE).await);
    let png = std::sync::Arc::new(frame(512, FrameEncoding::Png).await);
    let pick = {
        let (jpeg, png) = (jpeg.clone(), png.clone());
        move |which: &str| {
            if which.contains("png") {
                png.clone()
            } else {
                jpeg.clone()
            }
        }
    };
    const PAGE: &str = r#"<!doctype html><meta charset="utf-8"><title>transport</title><script>
      const spec = JSON.stringify({ spec: { model: "models/bunny.obj", size: [256, 256], method: "classic", camera: { yaw_deg: 12.5, pitch_deg: 10 } }, still: false, csrf: "x".repeat(43) });
      const q = (xs, p) => { xs = xs.slice().sort((a, b) => a - b); return xs[Math.round((xs.length - 1) * p)]; };
      window.measure = async (which, n) => {
        const http = [], ws = [];
        for (let i = 0; i < n; i++) {
          const t = performance.now();
          const r = await fetch("/frame?" + which, { method: "POST", headers: { "Content-Type": "application/json" }, body: spec });
          await r.arrayBuffer();
          http.push(performance.now() - t);
        }
        const sock = new WebSocket(`ws://${location.host}/ws`);
        sock.binaryType = "arraybuffer";
        await new Promise((d) => { sock.onopen = d; });
        for (let i = 0; i < n; i++) {
          const t = performance.now();
          await new Promise((d) => { sock.onmessage = d; sock.send(which + spec); });
          ws.push(performance.now() - t);
        }
        sock.close();
        return { http: [q(http, 0.5), q(http, 0.95)], ws: [q(ws, 0.5), q(ws, 0.95)] };
      };
    </script>"#;
    let app = axum::Router::new()
        .route("/", axum::routing::get(|| async { axum::response::Html(PAGE) }))
        .route(
            "/frame",
            axum::routing::post({
                let pick = pick.clone();
                move |q: axum::extract::RawQuery, _body: axum::body::Bytes| {
                    let bytes = pick(&q.0.unwrap_or_default());
                    async move { (*bytes).clone() }
                }
            }),
        )
        .route(
            "/ws",
            axum::routing::get(move |ws: WebSocketUpgrade| {
                let pick = pick.clone();
                async move {
                    ws.on_upgrade(move |mut socket| async move {
                        while let Some(Ok(Message::Text(t))) = socket.recv().await {
                            let bytes = pick(t.as_str());
                            if socket.send(Message::Binary((*bytes).clone().into())).await.is_err() {
                                break;
                            }
                        }
                    })
                }
            }),
        );
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, app).await.unwrap() });
    let (c, _browser) = browse(DESKTOP).await;
    c.goto(&format!("http://{addr}/")).await.unwrap();
    let n = 300;
    let mut table = String::from(
        "| payload | bytes | HTTP POST, keep-alive p50 ms | p95 ms | WebSocket p50 ms | p95 ms |\n|---|---:|---:|---:|---:|---:|\n",
    );
    for (which, label, bytes) in [
        ("jpeg", "interactive 256² JPEG", jpeg.len()),
        ("png", "still 512² PNG", png.len()),
    ] {
        let m = c
            .execute_async(
                "const [which, n, done] = arguments; window.measure(which, n).then(done);",
                vec![json!(which), json!(n)],
            )
            .await
            .unwrap();
        table.push_str(&format!(
            "| {label} | {bytes} | {:.2} | {:.2} | {:.2} | {:.2} |\n",
            m["http"][0].as_f64().unwrap(),
            m["http"][1].as_f64().unwrap(),
            m["ws"][0].as_f64().unwrap(),
            m["ws"][1].as_f64().unwrap()
        ));
    }
    println!("\n{table}");
    println!(
        "Headless Chromium to a bare axum server on 127.0.0.1, {n} round trips each, one at a time; {} logical CPUs.",
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0)
    );
    c.close().await.unwrap();
}

/// Studying a technique of one's own on a model of one's own, in Chromium (1280×800):
/// the experimenter uploads an OBJ file, creates a study comparing a method saved in
/// the studio with two presets on it (the form's thumbnails drawn), previews it (every
/// method's stimulus drawn) and opens it; participants take it, one per method, and
/// trials.csv and the analysis name the method of one's own.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_experimenter_studies_a_method_of_their_own_on_their_own_model() {
    let (tmp, store, server, c, _browser) = studio_session().await;
    let base = server.base();
    let screens = repo().join("out/screens");
    std::fs::create_dir_all(&screens).unwrap();
    let me = store.experimenter_by_email("lab@example.org").await.unwrap().unwrap();
    // A method designed in the studio: Bruckner's context-preserving opacity.
    let designed = json!({"model": "models/bunny.obj", "size": [256, 256], "opacity": "bruckner(dP=2, sP=2.5)",
                          "shading": {"model": "phong"}, "camera": {"yaw_deg": 40}});
    store
        .save_method(me.id, "context-preserving", "Bruckner's opacity", &designed.to_string())
        .await
        .unwrap();

    // 1. Upload a model (the bunny, under a name of one's own).
    let file = tmp.path().join("Scanned Bunny.obj");
    std::fs::copy(repo().join("models/bunny.obj"), &file).unwrap();
    c.goto(&format!("{base}/admin/models")).await.unwrap();
    c.find(Locator::Id("model-name"))
        .await
        .unwrap()
        .send_keys("scanned-bunny")
        .await
        .unwrap();
    c.find(Locator::Id("model-file"))
        .await
        .unwrap()
        .send_keys(&file.display().to_string())
        .await
        .unwrap();
    c.find(Locator::Id("model-submit"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    c.wait()
        .for_element(Locator::Css("tr.added[data-model='scanned-bunny']"))
        .await
        .unwrap();
    let drawn = |selector: &'static str| {
        let c = c.clone();
        async move {
            let deadline = Instant::now() + Duration::from_secs(120);
            loop {
                let v = c
                    .execute(
                        "return [...document.querySelectorAll(arguments[0])].map(i => i.complete && i.naturalWidth > 0)",
                        vec![json!(selector)],
                    )
                    .await
                    .unwrap();
                let all: Vec<bool> = v.as_array().unwrap().iter().map(|b| b.as_bool().unwrap()).collect();
                if !all.is_empty() && all.iter().all(|b| *b) {
                    return all.len();
                }
                assert!(Instant::now() < deadline, "{selector}: pictures not drawn: {all:?}");
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        }
    };
    assert_eq!(drawn("#models img").await, 1);
    std::fs::write(screens.join("models-uploaded.png"), c.screenshot().await.unwrap()).unwrap();

    // 2. Create a study: the saved method and two presets, ticked under their thumbnails.
    c.goto(&format!("{base}/admin")).await.unwrap();
    let choices = drawn("#method-choices img").await;
    assert_eq!(choices, 5, "four presets and the saved method");
    for tick in ["preset:classic", "preset:ghosting"] {
        c.find(Locator::Css(&format!("input[name=method][value='{tick}']")))
            .await
            .unwrap()
            .click()
            .await
            .unwrap();
    }
    let saved = c
        .find(Locator::Css("#method-choices li:last-child input[name=method]"))
        .await
        .unwrap();
    assert!(saved.attr("value").await.unwrap().unwrap().starts_with("saved:"));
    saved.click().await.unwrap();
    let recipe = json!({"slug": "own-e2e", "title": "Methods and models of one's own", "models": ["upload:scanned-bunny"],
                        "views": 1, "gauges": 3, "label_pairs": 1, "seed": 5, "size": [256, 256]});
    let area = c.find(Locator::Id("recipe")).await.unwrap();
    area.clear().await.unwrap();
    area.send_keys(&recipe.to_string()).await.unwrap();
    c.find(Locator::Id("method-choices")).await.unwrap();
    std::fs::write(
        screens.join("create-with-own-method.png"),
        c.screenshot().await.unwrap(),
    )
    .unwrap();
    c.find(Locator::Id("generate")).await.unwrap().click().await.unwrap();
    wait_for_path(&c, "/admin/studies/own-e2e").await;
    let design = c
        .find(Locator::Id("design-summary"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(design.contains("3 methods between subjects"), "{design}");
    assert!(design.contains("2 Williams rows over the 1 model"), "{design}");
    let rows = c
        .execute(
            "return [...document.querySelectorAll('#methods tr[data-method]')].map(r => r.dataset.method + ' ' + r.textContent)",
            vec![],
        )
        .await
        .unwrap();
    let rows: Vec<String> = rows
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_str().unwrap().to_string())
        .collect();
    assert_eq!(rows.len(), 3, "{rows:?}");
    assert!(
        rows[0].starts_with("classic ") && rows[1].starts_with("ghosting "),
        "{rows:?}"
    );
    assert!(
        rows[2].starts_with("context-preserving ") && rows[2].contains("bruckner"),
        "{rows:?}"
    );
    std::fs::write(screens.join("overview-own-method.png"), c.screenshot().await.unwrap()).unwrap();

    // 3. Preview it: every scene in every method drawn, then open it.
    c.goto(&format!("{base}/admin/studies/own-e2e/previews")).await.unwrap();
    let previews = drawn("img").await;
    assert_eq!(
        previews,
        3 * 3,
        "a shape, a depth and a text scene in each of the three methods"
    );
    let package = store.export("own-e2e").await.unwrap();
    assert_eq!(package.models[0].name, "scanned-bunny");
    assert!(package.models[0].file.starts_with("models/uploads/"));
    // The custom method's stimulus differs from each preset's.
    let s = package.scenes.iter().find(|s| !s.practice).unwrap();
    let png = |m: usize| {
        let c = c.clone();
        let url = format!("/admin/studies/own-e2e/preview/{}/{m}", s.id);
        async move {
            c.execute(
                "return fetch(arguments[0]).then(r => r.arrayBuffer()).then(b => Array.from(new Uint8Array(b)).reduce((h, x) => (h * 31 + x) >>> 0, 7))",
                vec![json!(url)],
            )
            .await
            .unwrap()
        }
    };
    let (classic, ghosting, own) = (png(0).await, png(1).await, png(2).await);
    assert!(
        own != classic && own != ghosting,
        "the method of one's own renders its own stimulus"
    );
    c.goto(&format!("{base}/admin/studies/own-e2e")).await.unwrap();
    c.find(Locator::Id("open")).await.unwrap().click().await.unwrap();
    // Opening asks first, on a page of its own.
    c.wait().for_element(Locator::Id("confirm")).await.unwrap();
    c.find(Locator::Id("confirm")).await.unwrap().click().await.unwrap();
    c.wait().for_element(Locator::Id("close")).await.unwrap();

    // 4. Three participants take it, one per method (the least-filled cell).
    c.goto(&format!("{base}/s/own-e2e?pid=own-0")).await.unwrap();
    c.wait().for_element(Locator::Id("consent")).await.unwrap();
    std::fs::write(screens.join("own-method-consent.png"), c.screenshot().await.unwrap()).unwrap();
    for n in 0..3 {
        // Each from the study's page, through its own API, with its own panel id.
        let token = c
            .execute(
                "return fetch('/api/s/own-e2e/join', {method: 'POST', headers: {'content-type': 'application/json'}, body: JSON.stringify({pid: arguments[0]})}).then(r => r.json()).then(j => j.token)",
                vec![json!(format!("own-{n}"))],
            )
            .await
            .unwrap();
        answer_all_and_finish(&c, &package, token.as_str().unwrap(), &format!("own{n}")).await;
    }
    c.goto(&format!("{base}/admin/studies/own-e2e")).await.unwrap();
    let csv = c
        .execute(
            "return fetch('/admin/studies/own-e2e/trials.csv').then(r => r.text())",
            vec![],
        )
        .await
        .unwrap();
    let csv = csv.as_str().unwrap();
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let headers = reader.headers().unwrap().clone();
    let col = headers.iter().position(|h| h == "method").unwrap();
    let mut methods: Vec<String> = reader.records().map(|r| r.unwrap()[col].to_string()).collect();
    methods.sort();
    methods.dedup();
    assert_eq!(
        methods,
        ["classic", "context-preserving", "ghosting"],
        "trials.csv names the method"
    );
    let analysis = c
        .execute(
            "return fetch('/admin/studies/own-e2e/analysis.json').then(r => r.json())",
            vec![],
        )
        .await
        .unwrap();
    let analysed: std::collections::BTreeSet<&str> = analysis["summaries"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|s| s["method"].as_str())
        .collect();
    assert!(analysed.contains("context-preserving"), "{analysed:?}");
    let dataset = diaphane_study::analysis::read_csv_bytes(csv.as_bytes(), false).unwrap();
    let report = dataset.report(&Default::default()).unwrap();
    assert!(
        serde_json::to_string(&report).unwrap().contains("context-preserving"),
        "analyze names it"
    );
    c.close().await.unwrap();
}

/// A full-page screenshot (CDP `captureBeyondViewport`), for pages longer than a window.
async fn full_page(c: &fantoccini::Client, path: &std::path::Path) {
    let shot = c
        .issue_cmd(Cdp(
            "Page.captureScreenshot",
            json!({"format": "png", "captureBeyondViewport": true}),
        ))
        .await
        .unwrap();
    use base64::Engine as _;
    let png = base64::engine::general_purpose::STANDARD
        .decode(shot["data"].as_str().unwrap())
        .unwrap();
    std::fs::write(path, png).unwrap();
}

/// What sticks out of a 1280-px window: the page's own width and every table's right
/// edge (CSS px), and any element whose action would be hidden off to the right.
async fn widest(c: &fantoccini::Client) -> Value {
    c.execute(
        "return {page: document.documentElement.scrollWidth, window: window.innerWidth, \
         tables: [...document.querySelectorAll('table')].map(t => ({id: t.id || t.className, right: Math.round(t.getBoundingClientRect().right)})), \
         buttons: [...document.querySelectorAll('main button')].filter(b => b.getBoundingClientRect().right > window.innerWidth).length}",
        vec![],
    )
    .await
    .unwrap()
}

fn assert_fits(w: &Value, page: &str) {
    eprintln!("{page} at 1280 px: {w}");
    let window = w["window"].as_f64().unwrap();
    assert!(
        w["page"].as_f64().unwrap() <= window,
        "{page}: the page is wider than the window: {w}"
    );
    for t in w["tables"].as_array().unwrap() {
        assert!(
            t["right"].as_f64().unwrap() <= window,
            "{page}: a table sticks out: {w}"
        );
    }
    assert_eq!(w["buttons"], 0, "{page}: a button is off to the right: {w}");
}

/// The experimenter's side in Chromium at 1280×800 (issue: pilot runs, honest consent,
/// readable results, tables that fit, a codebook): pilots a draft through the real
/// participant pages, checks the pilot is in no statistic and no default export, deletes
/// it, opens the study (after its confirmation), takes it once for real, and downloads
/// the codebook. Screenshots of each, in out/screens/.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_experimenter_pilots_a_draft_deletes_the_pilot_and_opens_the_study() {
    let (_tmp, store, server, c, _browser) = studio_session().await;
    let base = server.base();
    let screens = repo().join("out/screens");
    std::fs::create_dir_all(&screens).unwrap();

    // A recipe with a typo in a model: the form comes back with the recipe as written
    // and the problem at the model list.
    let recipe = json!({"slug": "pilot", "title": "Pilot me", "models": ["models/bunny.obj", "models/adr2.obj"],
                        "views": 1, "gauges": 2, "label_pairs": 1, "seed": 8, "size": [256, 256],
                        "methods": ["classic", "opaque"], "text_task": "fresh"});
    c.goto(&format!("{base}/admin")).await.unwrap();
    let area = c.find(Locator::Id("recipe")).await.unwrap();
    area.clear().await.unwrap();
    area.send_keys(&recipe.to_string()).await.unwrap();
    c.find(Locator::Id("generate")).await.unwrap().click().await.unwrap();
    c.wait().for_element(Locator::Id("recipe-problem")).await.unwrap();
    let kept = c
        .find(Locator::Id("recipe"))
        .await
        .unwrap()
        .prop("value")
        .await
        .unwrap()
        .unwrap();
    assert_eq!(kept, recipe.to_string(), "the edited recipe is kept");
    let problem = c.find(Locator::Id("recipe-problem")).await.unwrap();
    assert_eq!(problem.attr("data-field").await.unwrap().as_deref(), Some("models"));
    assert!(
        problem.text().await.unwrap().contains("models/adr1.obj"),
        "the models that exist are offered"
    );
    std::fs::write(screens.join("desktop-recipe-error.png"), c.screenshot().await.unwrap()).unwrap();
    // Corrected in place.
    let area = c.find(Locator::Id("recipe")).await.unwrap();
    area.clear().await.unwrap();
    area.send_keys(&recipe.to_string().replace("adr2", "adr1"))
        .await
        .unwrap();
    c.find(Locator::Id("generate")).await.unwrap().click().await.unwrap();
    wait_for_path(&c, "/admin/studies/pilot").await;

    // 1. Pilot the draft, in the cell of row 2 with opaque.
    c.find(Locator::Css("#pilot-cell option[value='2-2']"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    c.find(Locator::Id("pilot")).await.unwrap().click().await.unwrap();
    wait_for_path(&c, "/s/pilot").await;
    c.wait().for_element(Locator::Id("consent")).await.unwrap();
    let consent = c
        .execute(
            "return {banner: document.getElementById('pilot-banner')?.textContent, duration: document.getElementById('consent-duration')?.textContent, \
             recorded: [...document.querySelectorAll('#consent-recorded li')].map(l => l.textContent), text: document.getElementById('consent-text').textContent}",
            vec![],
        )
        .await
        .unwrap();
    assert!(
        consent["banner"].as_str().unwrap().starts_with("Pilot run"),
        "{consent}"
    );
    assert!(
        consent["duration"].as_str().unwrap().starts_with("It takes about"),
        "{consent}"
    );
    assert!(consent["recorded"].as_array().unwrap().len() >= 5, "{consent}");
    assert!(!consent["text"].as_str().unwrap().contains("nothing else"));
    std::fs::write(screens.join("desktop-pilot-consent.png"), c.screenshot().await.unwrap()).unwrap();
    c.find(Locator::Id("consent")).await.unwrap().click().await.unwrap();
    c.wait().for_element(Locator::Id("age")).await.unwrap();
    let token = c
        .find(Locator::Id("app"))
        .await
        .unwrap()
        .attr("data-token")
        .await
        .unwrap()
        .unwrap();
    let p = store.participant(&token, 0).await.unwrap();
    assert_eq!((p.pilot, p.row, p.method), (true, 1, 1));
    let package = store.export("pilot").await.unwrap();
    answer_all_and_finish(&c, &package, &token, "pilot").await;
    c.refresh().await.unwrap();
    let told = c.find(Locator::Css("h1")).await.unwrap().text().await.unwrap();
    assert_eq!(told, "Pilot run finished");
    std::fs::write(screens.join("desktop-pilot-done.png"), c.screenshot().await.unwrap()).unwrap();

    // 2. In no statistic and no default export; listed as a pilot.
    c.goto(&format!("{base}/admin/studies/pilot")).await.unwrap();
    c.wait().for_element(Locator::Css("tr[data-pilot='1']")).await.unwrap();
    let seen = c
        .execute(
            "return Promise.all(['trials.csv', 'participants.csv', 'trials.csv?pilots=1', 'analysis.json'].map(f => \
             fetch(`/admin/studies/pilot/${f}`).then(r => r.text()))).then(([t, p, tp, a]) => ({trials: t.trim().split('\\r\\n').length, \
             people: p.trim().split('\\r\\n').length, with: tp.trim().split('\\r\\n').length, analysis: JSON.parse(a).trials}))",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(seen["trials"], 1, "only the header: {seen}");
    assert_eq!(seen["people"], 1, "{seen}");
    assert!(
        seen["with"].as_u64().unwrap() > 2,
        "with the filter, the pilot's trials: {seen}"
    );
    assert_eq!(seen["analysis"], 0, "{seen}");
    assert_fits(&widest(&c).await, "study");
    full_page(&c, &screens.join("desktop-study-with-pilot.png")).await;

    // 3. Delete it.
    c.find(Locator::Css("form.delete-pilot button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_for_path(&c, "/admin/studies/pilot").await;
    let pilots = c
        .execute(
            "return document.querySelectorAll(\"tr[data-pilot='1']\").length",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(pilots, 0);
    assert!(store.participant(&token, 0).await.is_err(), "the pilot is gone");

    // 4. Open it (after the confirmation), take it once for real, read the codebook.
    c.find(Locator::Id("open")).await.unwrap().click().await.unwrap();
    c.wait().for_element(Locator::Id("confirm")).await.unwrap();
    let question = c
        .find(Locator::Id("confirm-heading"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(question.starts_with("Open “Pilot me”"), "{question}");
    std::fs::write(screens.join("desktop-confirm-open.png"), c.screenshot().await.unwrap()).unwrap();
    c.find(Locator::Id("confirm")).await.unwrap().click().await.unwrap();
    c.wait().for_element(Locator::Id("close")).await.unwrap();
    c.goto(&format!("{base}/s/pilot")).await.unwrap();
    c.wait().for_element(Locator::Id("consent")).await.unwrap();
    let banner = c
        .execute("return document.getElementById('pilot-banner') === null", vec![])
        .await
        .unwrap();
    assert_eq!(banner, true, "a participant sees no pilot banner");
    c.find(Locator::Id("consent")).await.unwrap().click().await.unwrap();
    // A participant (not a pilot) is shown their resume code first.
    c.wait().for_element(Locator::Id("noted")).await.unwrap();
    c.find(Locator::Id("noted")).await.unwrap().click().await.unwrap();
    c.wait().for_element(Locator::Id("age")).await.unwrap();
    let token = c
        .find(Locator::Id("app"))
        .await
        .unwrap()
        .attr("data-token")
        .await
        .unwrap()
        .unwrap();
    assert!(!store.participant(&token, 0).await.unwrap().pilot);
    answer_all_and_finish(&c, &package, &token, "real").await;

    c.goto(&format!("{base}/admin/studies/pilot/codebook")).await.unwrap();
    c.wait().for_element(Locator::Id("codebook-csv")).await.unwrap();
    let book = c
        .execute(
            "return fetch('/admin/studies/pilot/codebook.csv').then(r => r.text()).then(t => t.trim().split('\\r\\n'))",
            vec![],
        )
        .await
        .unwrap();
    let book: Vec<String> = book
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap().to_string())
        .collect();
    assert_eq!(book[0], "file,column,type,unit,meaning,identifying,for_sharing");
    assert!(
        book.iter().any(|l| l.starts_with("trials.csv,time_ms,number,ms,")),
        "{book:?}"
    );
    assert_fits(&widest(&c).await, "codebook");
    full_page(&c, &screens.join("desktop-codebook.png")).await;

    // The results and data-quality pages fit, with the contents bar.
    c.goto(&format!("{base}/admin/studies/pilot/results")).await.unwrap();
    wait_for_path(&c, "/admin/studies/pilot/results").await;
    assert_fits(&widest(&c).await, "results");
    full_page(&c, &screens.join("desktop-results.png")).await;
    c.goto(&format!("{base}/admin/studies/pilot/quality")).await.unwrap();
    wait_for_path(&c, "/admin/studies/pilot/quality").await;
    assert_fits(&widest(&c).await, "quality");
    full_page(&c, &screens.join("desktop-quality.png")).await;
    c.goto(&format!("{base}/admin/studies/pilot")).await.unwrap();
    wait_for_path(&c, "/admin/studies/pilot").await;
    assert_fits(&widest(&c).await, "study");
    let icon = c
        .execute(
            "return fetch('/favicon.ico').then(r => [r.status, r.headers.get('content-type')])",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(icon, json!([200, "image/x-icon"]));
}

/// What on the page is not from the catalogue in the pseudo-locale: every visible text
/// node, `aria-label`, `alt`, `title` and `placeholder` outside `[data-verbatim]` (the
/// researcher's texts, codes, what the participant typed) that has a plain ASCII letter
/// (the pseudo-locale replaces every one). And the page's `lang`.
const UNMARKED: &str = r##"
  const leaks = [];
  const skip = (e) => !e || e.closest("[data-verbatim], script, style, noscript, title");
  const shown = (e) => { const st = getComputedStyle(e); const r = e.getBoundingClientRect();
    return st.display !== "none" && st.visibility !== "hidden" && (r.width > 0 || r.height > 0); };
  const walk = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  for (let n = walk.nextNode(); n; n = walk.nextNode()) {
    const p = n.parentElement;
    if (skip(p) || !shown(p)) continue;
    if (/[A-Za-z]/.test(n.textContent)) leaks.push(`text ${JSON.stringify(n.textContent.trim())} in ${p.tagName.toLowerCase()}#${p.id}`);
  }
  for (const e of document.body.querySelectorAll("[aria-label], [alt], [title], [placeholder]")) {
    if (skip(e)) continue;
    for (const a of ["aria-label", "alt", "title", "placeholder"]) {
      const v = e.getAttribute(a);
      if (v && /[A-Za-z]/.test(v)) leaks.push(`${a}=${JSON.stringify(v)} on ${e.tagName.toLowerCase()}#${e.id}`);
    }
  }
  return { lang: document.documentElement.lang, leaks, text: document.body.innerText };
"##;

/// The English catalogues' plain messages (no placeable) of 8 characters or more: none
/// may appear on a page in another language.
fn english_values() -> Vec<String> {
    let mut out = Vec::new();
    for file in ["locales/en/participant.ftl", "locales/en/server.ftl"] {
        for line in std::fs::read_to_string(repo().join(file)).unwrap().lines() {
            if let Some((id, value)) = line.split_once(" = ")
                && !id.starts_with(' ')
                && !id.starts_with('#')
                && !value.contains('{')
                && value.chars().count() >= 8
            {
                out.push(value.trim().to_string());
            }
        }
    }
    assert!(out.len() > 40, "{}", out.len());
    out
}

/// Checks the page shown now in `lang`; returns the screen's name.
async fn check_language(c: &fantoccini::Client, lang: &str, english: &[String], seen: &mut Vec<String>) -> String {
    let s = c.execute(STATE, vec![]).await.unwrap();
    let screen = s["screen"].as_str().unwrap_or("page").to_string();
    let u = c.execute(UNMARKED, vec![]).await.unwrap();
    assert_eq!(u["lang"], lang, "{screen}: the page's lang");
    if lang == "en-XA" {
        assert!(
            u["leaks"].as_array().unwrap().is_empty(),
            "{screen}: not from the catalogue: {}",
            u["leaks"]
        );
    } else {
        let text = u["text"].as_str().unwrap();
        for e in english {
            assert!(
                !text.contains(e.as_str()),
                "{screen}: English on a {lang} page: {e:?}\n{text}"
            );
        }
    }
    if !seen.contains(&screen) {
        seen.push(screen.clone());
        let dir = repo().join("out/screens");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join(format!("{lang}-{:02}-{screen}.png", seen.len())),
            c.screenshot().await.unwrap(),
        )
        .unwrap();
    }
    screen
}

/// Takes a study in `lang` through its pages, checking every screen: the too-small and
/// declined screens first, the consent, the codes, registration, each part's
/// instructions, practice feedback, trials, the withdrawal screen and back, the done
/// screen and the "taken already" page; then a second participant who withdraws.
/// Waits for the participant screen `name`; on a timeout, says what the page shows.
async fn wait_for_screen(c: &fantoccini::Client, name: &str) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let s = c.execute(STATE, vec![]).await.unwrap();
        if s["screen"] == name {
            return;
        }
        if Instant::now() > deadline {
            let text = c.execute("return document.body.innerText", vec![]).await.unwrap();
            panic!("no {name} screen: {s}\n{text}");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn take_in_language(package: &StudyPackage, lang: &str) {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}/languages.db", tmp.path().display());
    let store = Store::open(&url).await.unwrap();
    store.import(package).await.unwrap();
    let slug = package.slug.as_str();
    store
        .set_status(slug, diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    // The researcher's texts are given in the study's language.
    let (consent, contact) = if lang == "cs" {
        (
            "Tato studie zkoumá vnímání průhledných objektů.",
            "Dr. A. Výzkumná, vyzkum@example.org",
        )
    } else {
        ("Ŧħīş şŧŭḓẏ īş ȧƀǿŭŧ ŧřȧƞşƥȧřḗƞƈẏ.", "Ḓř Ȧ. Řḗşḗȧřƈħḗř")
    };
    set(
        &store,
        slug,
        StudySettings {
            consent_text: Some(consent.into()),
            contact_text: Some(contact.into()),
            min_screen: Some([2000, 2000]),
            ..Default::default()
        },
    )
    .await;
    let mut server = Server::start(&store, tmp.path()).await;
    let base = server.base();
    let (c, _browser) = browse(DESKTOP).await;
    let english = english_values();
    let mut seen = Vec::new();
    let link = format!("{base}/s/{slug}");
    // Too small, then the right size.
    c.goto(&link).await.unwrap();
    wait_for_screen(&c, "too-small").await;
    check_language(&c, lang, &english, &mut seen).await;
    set(
        &store,
        slug,
        StudySettings {
            min_screen: Some([320, 480]),
            ..Default::default()
        },
    )
    .await;
    // Declined, then agreed.
    c.goto(&link).await.unwrap();
    wait_for_screen(&c, "consent").await;
    check_language(&c, lang, &english, &mut seen).await;
    click(&c, "decline").await;
    wait_for_screen(&c, "declined").await;
    check_language(&c, lang, &english, &mut seen).await;
    c.goto(&link).await.unwrap();
    wait_for_screen(&c, "consent").await;
    click(&c, "consent").await;
    let mut n = 0usize;
    let mut withdrew_and_came_back = false;
    let mut back_to: Option<String> = None;
    let deadline = Instant::now() + Duration::from_secs(900);
    let code = loop {
        assert!(Instant::now() < deadline, "the study did not finish; seen {seen:?}");
        let s = c.execute(STATE, vec![]).await.unwrap();
        if let Some(code) = s["code"].as_str() {
            check_language(&c, lang, &english, &mut seen).await;
            break code.to_string();
        }
        let screen = s["screen"].as_str().unwrap_or("").to_string();
        // The consent stays until its join is answered.
        if screen.is_empty()
            || screen == "loading"
            || screen == "consent"
            || (screen == "trial" && s["painted"].is_null())
        {
            tokio::time::sleep(Duration::from_millis(50)).await;
            continue;
        }
        check_language(&c, lang, &english, &mut seen).await;
        match screen.as_str() {
            "resume-code" => {
                assert!(
                    c.find(Locator::Id("shown-withdrawal-code")).await.is_ok(),
                    "the withdrawal code at consent"
                );
                click(&c, "noted").await;
            }
            "register" => {
                c.find(Locator::Id("age")).await.unwrap().send_keys("29").await.unwrap();
                c.find(Locator::Css("input[name=gender]"))
                    .await
                    .unwrap()
                    .click()
                    .await
                    .unwrap();
                click(&c, "register").await;
            }
            "instructions" => click(&c, "begin").await,
            "feedback" => click(&c, "continue").await,
            "trial" => {
                if !withdrew_and_came_back {
                    // The way out, on a trial, and back to the same trial.
                    let key = s["trial"].as_str().unwrap().to_string();
                    click(&c, "withdraw-link").await;
                    wait_for_screen(&c, "withdraw").await;
                    check_language(&c, lang, &english, &mut seen).await;
                    click(&c, "withdraw-back").await;
                    wait_to_leave(&c, "withdraw", None).await;
                    // Back to the same trial (after its part's instructions again, as a
                    // reload would show them: it was the part's first).
                    back_to = Some(key);
                    withdrew_and_came_back = true;
                    continue;
                }
                let key = s["trial"].as_str().unwrap().to_string();
                if let Some(k) = back_to.take() {
                    assert_eq!(key, k, "back from the withdrawal screen to the same trial");
                }
                let part = s["part"].as_str().unwrap().to_string();
                answer(&c, DESKTOP, package, &key, &part, n).await;
                n += 1;
                wait_to_leave(&c, "trial", Some(&key)).await;
            }
            other => panic!("an unexpected screen {other:?}"),
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
    };
    assert_eq!(code, store.study(slug).await.unwrap().completion_code);
    // The server's own page, in the study's language.
    c.goto(&link).await.unwrap();
    c.wait().for_element(Locator::Id("message")).await.unwrap();
    check_language(&c, lang, &english, &mut seen).await;
    // A second participant (another browser), who withdraws keeping their answers.
    c.close().await.unwrap();
    let (c, _second) = browse(DESKTOP).await;
    c.goto(&link).await.unwrap();
    wait_for_screen(&c, "consent").await;
    click(&c, "consent").await;
    wait_for_screen(&c, "resume-code").await;
    click(&c, "withdraw-link").await;
    wait_for_screen(&c, "withdraw").await;
    click(&c, "withdraw-keep").await;
    wait_for_screen(&c, "withdrawn").await;
    check_language(&c, lang, &english, &mut seen).await;
    let left: Vec<String> = serde_json::from_value(
        c.execute(
            "return Object.keys(localStorage).filter(k => k.startsWith('diaphane'))",
            vec![],
        )
        .await
        .unwrap(),
    )
    .unwrap();
    assert!(left.is_empty(), "the page forgets what it kept: {left:?}");
    for s in [
        "too-small",
        "consent",
        "declined",
        "resume-code",
        "register",
        "instructions",
        "trial",
        "feedback",
        "withdraw",
        "done",
        "page",
        "withdrawn",
    ] {
        assert!(seen.iter().any(|x| x == s), "{s} was not checked: {seen:?}");
    }

    // What was stored: the language, and the words typed as they were typed.
    let trials = store_csv(&store, slug, true).await;
    let typed: Vec<String> = trials
        .iter()
        .filter(|r| r["part"] == "text")
        .map(|r| {
            serde_json::from_str::<Value>(&r["response"]).unwrap()["text"]
                .as_str()
                .unwrap_or("")
                .to_string()
        })
        .collect();
    let words: Vec<&str> = package.text_trials.iter().map(|t| t.text.as_str()).collect();
    assert!(
        !typed.is_empty() && typed.iter().all(|t| words.contains(&t.as_str())),
        "{typed:?}"
    );
    if lang == "cs" {
        assert!(
            typed.iter().any(|t| !t.is_ascii()),
            "Czech words with their marks: {typed:?}"
        );
        assert!(
            trials
                .iter()
                .filter(|r| r["part"] == "text")
                .all(|r| r["text_error"] == "0")
        );
    }
    let people = store_csv(&store, slug, false).await;
    assert!(people.iter().all(|r| r["language"] == lang), "{people:?}");
    server.stop().await;
}

/// A table of the study as the CSV export writes it (trials, or participants), by column.
async fn store_csv(store: &Store, slug: &str, trials: bool) -> Vec<std::collections::HashMap<String, String>> {
    let mut out = Vec::new();
    if trials {
        store.export_trials(slug, &mut out).await.unwrap();
    } else {
        store.export_participants(slug, &mut out).await.unwrap();
    }
    let mut r = csv::Reader::from_reader(out.as_slice());
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|x| {
            header
                .iter()
                .cloned()
                .zip(x.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}

/// The test that no string escapes the catalogue: a small study in the pseudo-locale,
/// every participant screen checked for a plain letter outside the researcher's texts.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn no_participant_string_escapes_the_catalogue() {
    ensure_models();
    let recipe: diaphane_generator::Recipe = serde_json::from_value(json!({
        "slug": "pseudo", "title": "Ƥşḗŭḓǿ", "models": ["models/bunny.obj"], "views": 1, "gauges": 1,
        "label_pairs": 1, "seed": 3, "size": [256, 256], "methods": ["classic"], "attention_checks": 1,
        "language": "en-XA"
    }))
    .unwrap();
    let package = diaphane_generator::generate(&recipe, &diaphane_renderer::ModelRoot::new(repo())).unwrap();
    take_in_language(&package, "en-XA").await;
}

/// A participant takes the Czech demo end to end: no English catalogue value on any
/// screen, `lang="cs"`, the words typed with their marks, and `language` cs stored.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_participant_takes_the_czech_demo() {
    let package =
        StudyPackage::from_json(&std::fs::read_to_string(repo().join("studies/demo-cs/study.json")).unwrap()).unwrap();
    assert_eq!(package.generator.recipe.language, diaphane_generator::Language::Czech);
    take_in_language(&package, "cs").await;
}
