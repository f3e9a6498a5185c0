-- What an online study needs to tell a careless or mis-set-up participant from a
-- perceptual effect (sqlite).
-- The study's exclusion rules (JSON, diaphane_study::quality::ExclusionRules; '{}': none)
-- and whether the page asks for fullscreen at the start of each part (0/1).
ALTER TABLE studies ADD COLUMN exclusion_rules TEXT NOT NULL DEFAULT '{}';
ALTER TABLE studies ADD COLUMN fullscreen INTEGER NOT NULL DEFAULT 0 CHECK (fullscreen IN (0, 1));
-- The participant's device as recorded at consent (CSS pixels; NULL for participants
-- who joined before this migration or without a page).
ALTER TABLE participants ADD COLUMN screen_width INTEGER;
ALTER TABLE participants ADD COLUMN screen_height INTEGER;
ALTER TABLE participants ADD COLUMN viewport_width INTEGER;
ALTER TABLE participants ADD COLUMN viewport_height INTEGER;
ALTER TABLE participants ADD COLUMN device_pixel_ratio REAL;
ALTER TABLE participants ADD COLUMN user_agent TEXT;
ALTER TABLE participants ADD COLUMN pointer TEXT;
-- 1 once an experimenter restored the participant: the exclusion rules, applied again,
-- leave them alone (a person's decision outranks a rule).
ALTER TABLE participants ADD COLUMN kept_despite_rules INTEGER NOT NULL DEFAULT 0 CHECK (kept_despite_rules IN (0, 1));
-- Per trial: the stimulus's displayed width (CSS and device pixels), the time the page
-- was hidden or unfocused while the stimulus was shown and how often that happened,
-- how often fullscreen was left, whether the time is invalid (hidden for long enough
-- to spoil it), and whether the trial was an attention check.
ALTER TABLE trials ADD COLUMN stimulus_css_px REAL;
ALTER TABLE trials ADD COLUMN stimulus_device_px REAL;
ALTER TABLE trials ADD COLUMN hidden_ms REAL;
ALTER TABLE trials ADD COLUMN focus_losses INTEGER;
ALTER TABLE trials ADD COLUMN fullscreen_exits INTEGER;
ALTER TABLE trials ADD COLUMN timing_invalid INTEGER CHECK (timing_invalid IN (0, 1));
ALTER TABLE trials ADD COLUMN attention_check INTEGER NOT NULL DEFAULT 0 CHECK (attention_check IN (0, 1));
-- Every device record: the one at consent (trial_key '') and one with each trial at
-- which any of its values had changed (a resize, a rotation, another screen).
CREATE TABLE device_records (
    id INTEGER PRIMARY KEY,
    participant_id INTEGER NOT NULL REFERENCES participants (id) ON DELETE CASCADE,
    trial_key TEXT NOT NULL,
    recorded_at TEXT NOT NULL,
    screen_width INTEGER NOT NULL,
    screen_height INTEGER NOT NULL,
    viewport_width INTEGER NOT NULL,
    viewport_height INTEGER NOT NULL,
    device_pixel_ratio REAL NOT NULL,
    user_agent TEXT NOT NULL,
    pointer TEXT NOT NULL,
    stimulus_css_px REAL,
    stimulus_device_px REAL,
    UNIQUE (participant_id, trial_key)
);
