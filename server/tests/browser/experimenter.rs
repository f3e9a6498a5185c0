//! The experimenter's scenarios: creating, opening, watching and excluding; the studio;
//! a method of one's own on one's own model; pilot runs.

use super::*;

/// Markup where people type text: it must show as text everywhere (and the CSP would
/// block it anyway; these checks do not rely on that).
pub(crate) const TITLE: &str = "End <img src=x onerror=\"window.__xss=1\"> to <b>end</b>";
pub(crate) const CONSENT: &str = "<script>window.__xss=2</script><img src=x onerror=\"window.__xss=3\">I agree.";

// An experimenter in a real browser: logs in, generates a study from a recipe, opens
// it, and sees a participant's result appear in the monitor and the statistics.
both_backends!(
    an_experimenter_creates_opens_and_watches_a_study_in_chromium_sqlite,
    an_experimenter_creates_opens_and_watches_a_study_in_chromium_postgres,
    experimenter
);

pub(crate) async fn experimenter(url: &str) {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(url).await.unwrap();
    let hash = diaphane_server::auth::hash_password("a long enough passphrase").unwrap();
    store
        .create_experimenter("lead@example.org", &hash, false)
        .await
        .unwrap();
    let server = start_server(&store, tmp.path()).await;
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
    click(&c, "login").await;
    c.wait().for_element(Locator::Id("login-error")).await.unwrap();
    assert!(text("login-error").await.contains("wrong"));
    c.find(Locator::Id("password"))
        .await
        .unwrap()
        .send_keys("a long enough passphrase")
        .await
        .unwrap();
    click(&c, "login").await;
    wait_for_path(&c, "/admin").await;
    assert_eq!(text("who").await, "lead@example.org");

    // Generate a draft from a recipe, then open it.
    let recipe = json!({"slug": "e2e", "title": TITLE, "models": ["models/bunny.obj"], "views": 1,
                        "gauges": 3, "label_pairs": 1, "seed": 5, "size": [256, 256], "methods": ["ghosting", "classic"]});
    let area = c.find(Locator::Id("recipe")).await.unwrap();
    area.clear().await.unwrap();
    area.send_keys(&recipe.to_string()).await.unwrap();
    click(&c, "generate").await;
    wait_for_path(&c, "/admin/studies/e2e").await;
    assert_eq!(text("study-title").await, TITLE, "markup in a title is text");
    assert_eq!(
        c.title().await.unwrap(),
        format!("{TITLE} · Diaphane dashboard"),
        "nothing else in the tab's title"
    );
    assert_eq!(text("status").await, "draft");
    click(&c, "open").await;
    // Opening asks first, on a page of its own.
    c.wait().for_element(Locator::Id("confirm")).await.unwrap();
    click(&c, "confirm").await;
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
    let token = token_on_page(&c).await;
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
    click(&c, "save-rules").await;
    wait_for_new_page(&c, "/admin/studies/e2e/quality").await;
    assert!(
        text("saved-rules")
            .await
            .contains("median trial time below 10000000 ms")
    );
    mark_page(&c).await;
    click(&c, "apply-rules").await;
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

    click(&c, "logout").await;
    wait_for_path(&c, "/admin/login").await;
    c.close().await.unwrap();
    drop(server);
    store.close().await;
}

/// Logs `email` into the dashboard at `base` in Chromium.
pub(crate) async fn log_in(c: &fantoccini::Client, base: &str, email: &str, password: &str) {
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
    click(c, "login").await;
    wait_for_path(c, "/admin").await;
}

/// The studio's current frame: its SHA-256 (as the page shows it, hex), how many frames
/// the page has shown, and whether the last is a still.
pub(crate) async fn studio_frame(c: &fantoccini::Client) -> (String, u64, bool) {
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
pub(crate) async fn studio_still_after(c: &fantoccini::Client, after: u64) -> String {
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

pub(crate) async fn studio_spec(c: &fantoccini::Client) -> Value {
    let text = c
        .execute("return document.getElementById('spec-json').value", vec![])
        .await
        .unwrap();
    serde_json::from_str(text.as_str().unwrap()).unwrap()
}

/// An experimenter logged in to a fresh server (SQLite) in Chromium at 1280×800: the
/// studio's test and its benchmark start here.
pub(crate) async fn studio_session() -> (tempfile::TempDir, Store, Server, fantoccini::Client, Browser) {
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
    let server = start_server(&store, tmp.path()).await;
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
pub(crate) async fn an_experimenter_designs_a_cue_combination_in_the_studio() {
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
    screenshot(&c, &screens.join("studio-turned.png")).await;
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
    screenshot(&c, &screens.join("studio-invalid.png")).await;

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
    screenshot(&c, &screens.join("studio-saved.png")).await;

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
    screenshot(&c, &screens.join("studio-accuracy.png")).await;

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
    screenshot(&c, &screens.join("studio-label.png")).await;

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
    screenshot(&c, &screens.join("studio-meshes.png")).await;

    // The 2.5D export downloads (its contents are checked in server/tests/it/admin.rs).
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
pub(crate) async fn studio_input_to_painted_benchmark() {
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
pub(crate) async fn studio_transport_benchmark() {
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
pub(crate) async fn an_experimenter_studies_a_method_of_their_own_on_their_own_model() {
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
    screenshot(&c, &screens.join("models-uploaded.png")).await;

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
    click(&c, "generate").await;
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
    screenshot(&c, &screens.join("overview-own-method.png")).await;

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
    click(&c, "open").await;
    // Opening asks first, on a page of its own.
    c.wait().for_element(Locator::Id("confirm")).await.unwrap();
    click(&c, "confirm").await;
    c.wait().for_element(Locator::Id("close")).await.unwrap();

    // 4. Three participants take it, one per method (the least-filled cell).
    c.goto(&format!("{base}/s/own-e2e?pid=own-0")).await.unwrap();
    c.wait().for_element(Locator::Id("consent")).await.unwrap();
    screenshot(&c, &screens.join("own-method-consent.png")).await;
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

/// The experimenter's side in Chromium at 1280×800 (issue: pilot runs, honest consent,
/// readable results, tables that fit, a codebook): pilots a draft through the real
/// participant pages, checks the pilot is in no statistic and no default export, deletes
/// it, opens the study (after its confirmation), takes it once for real, and downloads
/// the codebook. Screenshots of each, in out/screens/.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
pub(crate) async fn an_experimenter_pilots_a_draft_deletes_the_pilot_and_opens_the_study() {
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
    click(&c, "generate").await;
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
    screenshot(&c, &screens.join("desktop-recipe-error.png")).await;
    // Corrected in place.
    let area = c.find(Locator::Id("recipe")).await.unwrap();
    area.clear().await.unwrap();
    area.send_keys(&recipe.to_string().replace("adr2", "adr1"))
        .await
        .unwrap();
    click(&c, "generate").await;
    wait_for_path(&c, "/admin/studies/pilot").await;

    // 1. Pilot the draft, in the cell of row 2 with opaque.
    c.find(Locator::Css("#pilot-cell option[value='2-2']"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    click(&c, "pilot").await;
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
    screenshot(&c, &screens.join("desktop-pilot-consent.png")).await;
    click(&c, "consent").await;
    c.wait().for_element(Locator::Id("age")).await.unwrap();
    let token = token_on_page(&c).await;
    let p = store.participant(&token, 0).await.unwrap();
    assert_eq!((p.pilot, p.row, p.method), (true, 1, 1));
    let package = store.export("pilot").await.unwrap();
    answer_all_and_finish(&c, &package, &token, "pilot").await;
    c.refresh().await.unwrap();
    let told = c.find(Locator::Css("h1")).await.unwrap().text().await.unwrap();
    assert_eq!(told, "Pilot run finished");
    screenshot(&c, &screens.join("desktop-pilot-done.png")).await;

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
    click(&c, "open").await;
    c.wait().for_element(Locator::Id("confirm")).await.unwrap();
    let question = c
        .find(Locator::Id("confirm-heading"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(question.starts_with("Open “Pilot me”"), "{question}");
    screenshot(&c, &screens.join("desktop-confirm-open.png")).await;
    click(&c, "confirm").await;
    c.wait().for_element(Locator::Id("close")).await.unwrap();
    c.goto(&format!("{base}/s/pilot")).await.unwrap();
    c.wait().for_element(Locator::Id("consent")).await.unwrap();
    let banner = c
        .execute("return document.getElementById('pilot-banner') === null", vec![])
        .await
        .unwrap();
    assert_eq!(banner, true, "a participant sees no pilot banner");
    click(&c, "consent").await;
    // A participant (not a pilot) is shown their resume code first.
    c.wait().for_element(Locator::Id("noted")).await.unwrap();
    click(&c, "noted").await;
    c.wait().for_element(Locator::Id("age")).await.unwrap();
    let token = token_on_page(&c).await;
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
