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
use diaphane_server::http::AppState;
use diaphane_server::store::{Store, StudySettings};
use diaphane_server::worker::RenderWorker;
use diaphane_testkit::*;
use fantoccini::actions::{
    InputSource, KeyAction, KeyActions, MOUSE_BUTTON_LEFT, MouseActions, PointerAction, TouchActions,
};
use fantoccini::{ClientBuilder, Locator};
use serde_json::{Value, json};

mod experimenter;
mod harness;
mod page;
mod participant;

// Explicit: the test kit's glob has a Browser too, and an explicit import wins.
use harness::Browser;
use harness::*;
use page::*;
use participant::*;
