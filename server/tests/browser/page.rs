//! Helpers that act on a page as a person would (keys, clicks, touch drags, turning the
//! phone) and that wait for or measure what it shows.

use super::*;

/// A desktop window of `width` × `height` on a 1280 × 800 screen (CDP's device metrics).
pub(crate) fn desktop_metrics(width: u32, height: u32) -> Value {
    json!({"width": width, "height": height, "deviceScaleFactor": 1, "mobile": false,
           "screenWidth": DESKTOP.width, "screenHeight": DESKTOP.height})
}

/// Presses keys on whatever has the focus (no element targeted: the keyboard alone).
pub(crate) async fn press(c: &fantoccini::Client, keys: &[char]) {
    let mut a = KeyActions::new("keyboard".into());
    for &k in keys {
        a = a.then(KeyAction::Down { value: k }).then(KeyAction::Up { value: k });
    }
    c.perform_actions(a).await.unwrap();
}
pub(crate) const ENTER: char = '\u{E007}';
pub(crate) const TAB: char = '\u{E004}';
pub(crate) const ARROW_LEFT: char = '\u{E012}';
pub(crate) const ARROW_UP: char = '\u{E013}';

/// Waits until the page's screen is no longer `screen` showing `trial` (the page may
/// take a while: the next screen waits for its stimulus), so nothing is done twice.
pub(crate) async fn wait_to_leave(c: &fantoccini::Client, screen: &str, trial: Option<&str>) {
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

pub(crate) async fn click(c: &fantoccini::Client, id: &str) {
    c.find(Locator::Id(id)).await.unwrap().click().await.unwrap();
}

/// A touch drag from `(x, y)` (CSS pixels from `element`'s centre) by `(dx, dy)`.
pub(crate) async fn touch_drag(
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

pub(crate) async fn normal_on_screen(c: &fantoccini::Client) -> Vec<f64> {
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

/// Phone metrics for CDP: `width` × `height`, held upright or sideways.
pub(crate) fn phone_metrics(width: u32, height: u32) -> Value {
    let orientation = if width > height {
        json!({"type": "landscapePrimary", "angle": 90})
    } else {
        json!({"type": "portraitPrimary", "angle": 0})
    };
    json!({"width": width, "height": height, "deviceScaleFactor": 3, "mobile": true,
           "screenWidth": width, "screenHeight": height, "screenOrientation": orientation})
}

/// Waits until the trial screen shows `layout` (`stack`, `side` or `small`).
pub(crate) async fn wait_for_layout(c: &fantoccini::Client, layout: &str) -> Value {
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
pub(crate) async fn turn_the_phone(c: &fantoccini::Client, screens: &std::path::Path, key: &str) {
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

/// Waits until the browser is at `path` (a form's post and redirect may take a while:
/// generating a study runs the generator).
pub(crate) async fn wait_for_path(c: &fantoccini::Client, path: &str) {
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
pub(crate) async fn mark_page(c: &fantoccini::Client) {
    c.execute("window.__diaphaneShown = true", vec![]).await.unwrap();
}

/// [`wait_for_path`], and the page marked by [`mark_page`] replaced: the new one is loaded.
pub(crate) async fn wait_for_new_page(c: &fantoccini::Client, path: &str) {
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

/// The window as it is, as a PNG at `path`.
pub(crate) async fn screenshot(c: &fantoccini::Client, path: &std::path::Path) {
    std::fs::write(path, c.screenshot().await.unwrap()).unwrap();
}

/// The participant's token, from the page's `#app` (once they have joined).
pub(crate) async fn token_on_page(c: &fantoccini::Client) -> String {
    let app = c.find(Locator::Id("app")).await.unwrap();
    app.attr("data-token").await.unwrap().expect("the page has a token")
}

/// A full-page screenshot (CDP `captureBeyondViewport`), for pages longer than a window.
pub(crate) async fn full_page(c: &fantoccini::Client, path: &std::path::Path) {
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
pub(crate) async fn widest(c: &fantoccini::Client) -> Value {
    c.execute(
        "return {page: document.documentElement.scrollWidth, window: window.innerWidth, \
         tables: [...document.querySelectorAll('table')].map(t => ({id: t.id || t.className, right: Math.round(t.getBoundingClientRect().right)})), \
         buttons: [...document.querySelectorAll('main button')].filter(b => b.getBoundingClientRect().right > window.innerWidth).length}",
        vec![],
    )
    .await
    .unwrap()
}

pub(crate) fn assert_fits(w: &Value, page: &str) {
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
