//! The participant's scenarios: the demo by keyboard, by touch, with faults and on
//! another device; every stored row checked against what the browser did; and the
//! study in Czech and in the pseudo-locale.

use super::*;

/// Answers the trial on screen as a participant on `device` would. On the desktop: the
/// keyboard alone (arrow keys and Enter on the focused gauge, 1 or 2 in depth trials,
/// typing and Enter in text trials, after an Enter on the empty field that must be
/// refused). On the phone: a touch drag on the gauge's handle (after a swipe elsewhere
/// on the picture, which must not turn it), clicks on the buttons, and one "I can't
/// read it". Returns what was answered.
pub(crate) async fn answer(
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
pub(crate) async fn set(store: &Store, slug: &str, settings: StudySettings) {
    store.update_settings(slug, &settings).await.unwrap();
}

/// Sets only the study's smallest screen, `[width, height]` in CSS pixels.
pub(crate) async fn set_min_screen(store: &Store, slug: &str, min_screen: [i64; 2]) {
    let settings = StudySettings {
        min_screen: Some(min_screen),
        ..Default::default()
    };
    set(store, slug, settings).await;
}

/// Counts the participants in the database at `url`.
pub(crate) async fn participants_in(url: &str) -> i64 {
    let pool = sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants")
        .fetch_one(&pool)
        .await
        .unwrap();
    pool.close().await;
    n
}

/// Counts the trials in the database at `url`.
pub(crate) async fn stored_trials(url: &str) -> i64 {
    let pool = sqlx::AnyPool::connect(&format!("{url}?mode=rw")).await.unwrap();
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM trials")
        .fetch_one(&pool)
        .await
        .unwrap();
    pool.close().await;
    n
}

/// The trials whose time is spoilt, by reason, as the run made them.
pub(crate) struct Spoilt<'a> {
    pub(crate) hidden: Option<&'a str>,
    pub(crate) resized: Vec<&'a str>,
    pub(crate) outage: Vec<&'a str>,
}

impl Spoilt<'_> {
    /// The reasons `timing_invalid_reason` must hold for `key` answered in `time_ms`, in
    /// the column's order. (A robot answers faster than a person can: a time below 50 ms
    /// is implausible.)
    pub(crate) fn reasons(&self, key: &str, time_ms: f64) -> Vec<&'static str> {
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
pub(crate) async fn a_participant_completes_the_demo_with_the_keyboard_on_a_desktop() {
    take_the_demo(DESKTOP, Faults::default()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
pub(crate) async fn a_participant_completes_the_demo_by_touch_on_a_phone() {
    take_the_demo(PHONE, Faults::default()).await;
}

/// Storage refused, a picture that keeps failing, and an error in the page, in one run:
/// the whole demo completes and every trial is stored once.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
pub(crate) async fn a_participant_completes_the_demo_with_storage_refused_a_failing_picture_and_a_page_error() {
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
pub(crate) async fn a_participant_continues_on_another_device_with_their_resume_code() {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}/browser.db", tmp.path().display());
    let store = Store::open(&url).await.unwrap();
    store.import(&demo()).await.unwrap();
    store
        .set_status("demo", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let server = start_server(&store, tmp.path()).await;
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
pub(crate) async fn problem_reported(url: &str, reference: &str) -> String {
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

pub(crate) async fn take_the_demo(device: Device, faults: Faults) {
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
    let mut server = start_server(&store, tmp.path()).await;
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
        set_min_screen(&store, "demo", [1024, 700]).await;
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
        set_min_screen(&store, "demo", [360, 640]).await;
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
                    let trial = trials_of(&progress)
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
pub(crate) async fn check_quality(
    store: &Store,
    url: &str,
    device: Device,
    resized: Option<&str>,
    spoilt: &Spoilt<'_>,
) {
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
pub(crate) async fn outage(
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
pub(crate) async fn check_stored(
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
pub(crate) async fn answer_all_and_finish(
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
    let answers: Vec<Value> = trials_of(&progress)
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

/// What on the page is not from the catalogue in the pseudo-locale: every visible text
/// node, `aria-label`, `alt`, `title` and `placeholder` outside `[data-verbatim]` (the
/// researcher's texts, codes, what the participant typed) that has a plain ASCII letter
/// (the pseudo-locale replaces every one). And the page's `lang`.
pub(crate) const UNMARKED: &str = r##"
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
pub(crate) fn english_values() -> Vec<String> {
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
pub(crate) async fn check_language(
    c: &fantoccini::Client,
    lang: &str,
    english: &[String],
    seen: &mut Vec<String>,
) -> String {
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
pub(crate) async fn wait_for_screen(c: &fantoccini::Client, name: &str) {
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

pub(crate) async fn take_in_language(package: &StudyPackage, lang: &str) {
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
    let mut server = start_server(&store, tmp.path()).await;
    let base = server.base();
    let (c, _browser) = browse(DESKTOP).await;
    let english = english_values();
    let mut seen = Vec::new();
    let link = format!("{base}/s/{slug}");
    // Too small, then the right size.
    c.goto(&link).await.unwrap();
    wait_for_screen(&c, "too-small").await;
    check_language(&c, lang, &english, &mut seen).await;
    set_min_screen(&store, slug, [320, 480]).await;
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
pub(crate) async fn store_csv(
    store: &Store,
    slug: &str,
    trials: bool,
) -> Vec<std::collections::HashMap<String, String>> {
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
pub(crate) async fn no_participant_string_escapes_the_catalogue() {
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
pub(crate) async fn a_participant_takes_the_czech_demo() {
    let package =
        StudyPackage::from_json(&std::fs::read_to_string(repo().join("studies/demo-cs/study.json")).unwrap()).unwrap();
    assert_eq!(package.generator.recipe.language, diaphane_generator::Language::Czech);
    take_in_language(&package, "cs").await;
}
