//! A real participant in a real browser (Debian's chromium, driven by chromedriver
//! through WebDriver from Rust): the whole demo study — consent, registration, practice
//! and test trials of every part, a gauge dragged with the mouse, a reload half-way —
//! then every stored row checked against what the browser did and the ground truth.

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use diaphane_generator::{Side, StudyPackage};
use diaphane_renderer::EngineChoice as Engine;
use diaphane_server::http::{AppState, router};
use diaphane_server::store::Store;
use diaphane_server::worker::RenderWorker;
use diaphane_testkit::*;
use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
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
    _profile: tempfile::TempDir,
}

/// The server in-process (GPU worker: lavapipe without a GPU) on a free port, and a
/// WebDriver session of a fresh headless Chromium: the client and the server's base URL.
async fn serve_and_browse(store: &Store, tmp: &std::path::Path) -> (fantoccini::Client, String, Browser) {
    let models = Arc::new(diaphane_renderer::ModelRoot::new(repo()));
    let engine = Engine::Gpu(diaphane_renderer::AdapterChoice::from_env());
    let worker = RenderWorker::start(models.clone(), tmp.join("stimuli"), 64, engine).unwrap();
    let state = AppState::new(store.clone(), models, worker);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    tokio::spawn(async move { axum::serve(listener, router(state)).await.unwrap() });
    let (driver, port) = start_chromedriver();
    let profile = tempfile::tempdir().unwrap();
    let caps = json!({
        "goog:chromeOptions": {
            "binary": "/usr/bin/chromium",
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run",
                format!("--user-data-dir={}", profile.path().display()), "--window-size=1200,1000"
            ]
        }
    });
    let c = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps.as_object().unwrap().clone())
        .connect(&format!("http://127.0.0.1:{port}"))
        .await
        .expect("a WebDriver session");
    (
        c,
        base,
        Browser {
            _driver: driver,
            _profile: profile,
        },
    )
}

fn demo() -> StudyPackage {
    StudyPackage::from_json(&std::fs::read_to_string(repo().join("studies/demo/study.json")).unwrap()).unwrap()
}

/// What the page shows now (polled: the page changes screens by itself).
const STATE: &str = r#"
  const app = document.getElementById("app");
  const code = document.getElementById("completion-code");
  return {
    trial: app && app.dataset.trial || null,
    part: app && app.dataset.part || null,
    consent: !!document.getElementById("consent"),
    register: !!document.getElementById("register"),
    begin: !!document.getElementById("begin"),
    code: code ? code.textContent : null,
  };
"#;

/// Clicks the button `id` and waits until its screen has gone (the page may take a
/// while: the next screen waits for its stimulus), so that no button is pressed twice.
async fn click_and_wait(c: &fantoccini::Client, id: &str) {
    c.find(Locator::Id(id)).await.unwrap().click().await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while c
        .execute(&format!("return !!document.getElementById('{id}')"), vec![])
        .await
        .unwrap()
        == true
    {
        assert!(Instant::now() < deadline, "the page did not move on from #{id}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Answers the trial on screen like a participant: drags the gauge (from just beside it,
/// so that the needle tilts toward the pointer), picks a side, or types the label.
async fn answer(
    c: &fantoccini::Client,
    package: &StudyPackage,
    key: &str,
    part: &str,
    n: usize,
) -> Result<Value, fantoccini::error::CmdError> {
    let mut parts = key.splitn(3, ':');
    let (_, id) = (parts.next(), parts.next().unwrap_or_default());
    Ok(match part {
        "shape" => {
            let i: usize = parts.next().and_then(|x| x.parse().ok()).unwrap_or(0);
            let scene = package.scenes.iter().find(|s| s.id == id).expect("a planned scene");
            let g = &scene.truth.gauges[i];
            let [w, h] = scene.spec.size;
            let canvas = c.find(Locator::Id("gauge")).await?;
            // WebDriver offsets are from the element's centre.
            let (x, y) = (g.x as f64 + 0.5 - w as f64 / 2.0, g.y as f64 + 0.5 - h as f64 / 2.0);
            let drag = MouseActions::new("mouse".into())
                .then(PointerAction::MoveToElement {
                    element: canvas.clone(),
                    duration: None,
                    x: x + 6.0,
                    y: y - 4.0,
                })
                .then(PointerAction::Down {
                    button: MOUSE_BUTTON_LEFT,
                })
                .then(PointerAction::MoveBy {
                    duration: Some(Duration::from_millis(50)),
                    x: 10.0 + (n % 7) as f64 * 4.0,
                    y: -8.0 + (n % 5) as f64 * 5.0,
                })
                .then(PointerAction::Up {
                    button: MOUSE_BUTTON_LEFT,
                });
            c.perform_actions(drag).await?;
            let normal: Value =
                serde_json::from_str(&canvas.attr("data-normal").await?.unwrap_or_default()).unwrap_or(Value::Null);
            c.find(Locator::Id("confirm")).await?.click().await?;
            json!({ "normal": normal })
        }
        "depth" => {
            let choice = if n.is_multiple_of(2) { "left" } else { "right" };
            c.find(Locator::Id(choice)).await?.click().await?;
            json!({ "choice": choice })
        }
        _ => {
            let t = package
                .text_trials
                .iter()
                .find(|t| format!("text:{}", t.id) == key)
                .expect("a planned text trial");
            c.find(Locator::Id("typed")).await?.send_keys(&t.text).await?;
            c.find(Locator::Id("confirm")).await?.click().await?;
            json!({ "text": t.text })
        }
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_participant_completes_the_demo_study_in_chromium() {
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
    let (c, base, _browser) = serve_and_browse(&store, tmp.path()).await;

    c.goto(&format!(
        "{base}/s/demo?PROLIFIC_PID=e2e-participant-0001&STUDY_ID=demo&SESSION_ID=s1"
    ))
    .await
    .unwrap();
    let mut handled: Vec<(String, Value)> = Vec::new();
    let mut reloaded = false;
    let deadline = Instant::now() + Duration::from_secs(600);
    let code = loop {
        assert!(
            Instant::now() < deadline,
            "the study did not finish in time; handled {}",
            handled.len()
        );
        let s = c.execute(STATE, vec![]).await.unwrap();
        if let Some(code) = s["code"].as_str() {
            break code.to_string();
        }
        if s["consent"] == true {
            click_and_wait(&c, "consent").await;
        } else if s["register"] == true {
            let age = c.find(Locator::Id("age")).await.unwrap();
            age.clear().await.unwrap();
            age.send_keys("34").await.unwrap();
            c.find(Locator::Css("input[name=gender][value=female]"))
                .await
                .unwrap()
                .click()
                .await
                .unwrap();
            click_and_wait(&c, "register").await;
        } else if s["begin"] == true {
            click_and_wait(&c, "begin").await;
        } else if let Some(key) = s["trial"].as_str()
            && !handled.iter().any(|(k, _)| k == key)
        {
            let n = handled.len();
            // A screen can change under a command (the page moves on by itself): such a
            // trial is simply tried again on the next poll, unless the page has moved past it.
            let response = match answer(&c, &package, key, s["part"].as_str().unwrap(), n).await {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("{key}: {e}; polling again");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            };
            handled.push((key.to_string(), response));
            // Half-way through the depth trials, the participant reloads the page.
            if !reloaded && handled.iter().filter(|(k, _)| k.starts_with("depth:")).count() == 6 {
                tokio::time::sleep(Duration::from_millis(300)).await;
                c.refresh().await.unwrap();
                reloaded = true;
            }
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert!(reloaded);
    c.close().await.unwrap();

    // Every trial stored once, as the browser answered it, scored from the truth.
    let pool = sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
    let participant: (String, String, i64, String) = sqlx::query_as(
        "SELECT p.state, p.gender, p.age, s.completion_code FROM participants p JOIN studies s ON s.id = p.study_id \
         WHERE p.external_id = 'e2e-participant-0001'",
    )
    .fetch_one(&pool)
    .await
    .unwrap();
    assert_eq!(participant, ("finished".into(), "female".into(), 34, code.clone()));
    let rows: Vec<(String, String, f64, Option<f64>, Option<i64>, Option<i64>, Option<f64>)> = sqlx::query_as(
        "SELECT trial_key, response, time_ms, angle_error_deg, depth_error, text_error, abs_slant_error_deg \
         FROM trials ORDER BY id",
    )
    .fetch_all(&pool)
    .await
    .unwrap();
    assert_eq!(rows.len(), handled.len(), "one row per trial answered");
    assert_eq!(rows.len(), 2 + 16 + 1 + 16 + 1 + 4, "the whole demo plan");
    for (key, response, time_ms, angle, depth, text, abs_slant) in &rows {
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
            }
            "depth" => {
                let closer = package.scenes.iter().find(|s| s.id == id).unwrap().closer.unwrap();
                let chose_left = stored["choice"] == "left";
                assert_eq!(stored["choice"], sent["choice"]);
                assert_eq!(*depth, Some(i64::from(chose_left != (closer == Side::Left))), "{key}");
            }
            _ => assert_eq!(*text, Some(0), "{key}: typed correctly"),
        }
    }
    pool.close().await;
    store.close().await;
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
    let (c, base, _browser) = serve_and_browse(&store, tmp.path()).await;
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
    assert_eq!(text("status").await, "draft");
    c.find(Locator::Id("open")).await.unwrap().click().await.unwrap();
    c.wait().for_element(Locator::Id("close")).await.unwrap();
    assert_eq!(text("status").await, "open");

    // Markup in the consent text and in a panel's participant id stays text.
    store
        .update_settings(
            "e2e",
            &diaphane_server::store::StudySettings {
                consent_text: Some(CONSENT.into()),
                ..Default::default()
            },
        )
        .await
        .unwrap();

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
    let token = c
        .find(Locator::Id("app"))
        .await
        .unwrap()
        .attr("data-token")
        .await
        .unwrap()
        .unwrap();
    let progress = c
        .execute(
            "return fetch(`/api/p/${arguments[0]}`).then(r => r.json())",
            vec![json!(token)],
        )
        .await
        .unwrap();
    let package = store.export("e2e").await.unwrap();
    let answers: Vec<Value> = progress["trials"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(n, t)| {
            let key = t["key"].as_str().unwrap();
            let mut a = right_answer(&package, key);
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
            body["idempotency_key"] = json!(format!("e2e-{n:04}-0123456789abcdef"));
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
            "return {xss: window.__xss === undefined ? null : window.__xss, id: document.querySelector('#participant-list tbody td:nth-child(2)').textContent, svg: document.querySelectorAll('main svg').length}",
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
    c.find(Locator::Id("logout")).await.unwrap().click().await.unwrap();
    wait_for_path(&c, "/admin/login").await;
    c.close().await.unwrap();
    store.close().await;
}
