-- What an online study needs to tell a careless or mis-set-up participant from a
-- perceptual effect (postgres).
-- The study's exclusion rules (JSON, diaphane_study::quality::ExclusionRules; '{}': none)
-- and whether the page asks for fullscreen at the start of each part (0/1).
ALTER TABLE studies ADD COLUMN exclusion_rules TEXT NOT NULL DEFAULT '{}';
ALTER TABLE studies ADD COLUMN fullscreen BIGINT NOT NULL DEFAULT 0 CHECK (fullscreen IN (0, 1));
-- The participant's device as recorded at consent (CSS pixels; NULL for participants
-- who joined before this migration or without a page).
ALTER TABLE participants ADD COLUMN screen_width BIGINT;
ALTER TABLE participants ADD COLUMN screen_height BIGINT;
ALTER TABLE participants ADD COLUMN viewport_width BIGINT;
ALTER TABLE participants ADD COLUMN viewport_height BIGINT;
ALTER TABLE participants ADD COLUMN device_pixel_ratio DOUBLE PRECISION;
ALTER TABLE participants ADD COLUMN user_agent TEXT;
ALTER TABLE participants ADD COLUMN pointer TEXT;
-- 1 once an experimenter restored the participant: the exclusion rules, applied again,
-- leave them alone (a person's decision outranks a rule).
ALTER TABLE participants ADD COLUMN kept_despite_rules BIGINT NOT NULL DEFAULT 0 CHECK (kept_despite_rules IN (0, 1));
-- Per trial: the stimulus's displayed width (CSS and device pixels), the time the page
-- was hidden or unfocused while the stimulus was shown and how often that happened,
-- how often fullscreen was left, whether the time is invalid (hidden for long enough
-- to spoil it), and whether the trial was an attention check.
ALTER TABLE trials ADD COLUMN stimulus_css_px DOUBLE PRECISION;
ALTER TABLE trials ADD COLUMN stimulus_device_px DOUBLE PRECISION;
ALTER TABLE trials ADD COLUMN hidden_ms DOUBLE PRECISION;
ALTER TABLE trials ADD COLUMN focus_losses BIGINT;
ALTER TABLE trials ADD COLUMN fullscreen_exits BIGINT;
ALTER TABLE trials ADD COLUMN timing_invalid BIGINT CHECK (timing_invalid IN (0, 1));
ALTER TABLE trials ADD COLUMN attention_check BIGINT NOT NULL DEFAULT 0 CHECK (attention_check IN (0, 1));
-- Every device record: the one at consent (trial_key '') and one with each trial at
-- which any of its values had changed (a resize, a rotation, another screen).
CREATE TABLE device_records (
    id BIGSERIAL PRIMARY KEY,
    participant_id BIGINT NOT NULL REFERENCES participants (id) ON DELETE CASCADE,
    trial_key TEXT NOT NULL,
    recorded_at TEXT NOT NULL,
    screen_width BIGINT NOT NULL,
    screen_height BIGINT NOT NULL,
    viewport_width BIGINT NOT NULL,
    viewport_height BIGINT NOT NULL,
    device_pixel_ratio DOUBLE PRECISION NOT NULL,
    user_agent TEXT NOT NULL,
    pointer TEXT NOT NULL,
    stimulus_css_px DOUBLE PRECISION,
    stimulus_device_px DOUBLE PRECISION,
    UNIQUE (participant_id, trial_key)
);
