-- What the participant's page needs from a study, and what a trial records about how it
-- was shown (postgres).
-- The researcher's contact, shown on the consent screen (empty: none given).
ALTER TABLE studies ADD COLUMN contact_text TEXT NOT NULL DEFAULT '';
-- The smallest screen (CSS pixels, either orientation) the study may be taken on; a
-- smaller one is told so before consent.
ALTER TABLE studies ADD COLUMN min_screen_width BIGINT NOT NULL DEFAULT 320;
ALTER TABLE studies ADD COLUMN min_screen_height BIGINT NOT NULL DEFAULT 480;
-- Why an experimenter excluded the participant (NULL while not excluded).
ALTER TABLE participants ADD COLUMN exclusion_reason TEXT;
-- The trial's 1-based place in the participant's session, the gauge's seeded starting
-- orientation (shape trials), and whether a text trial was answered "I can't read it".
ALTER TABLE trials ADD COLUMN position BIGINT;
ALTER TABLE trials ADD COLUMN gauge_initial_slant_deg DOUBLE PRECISION;
ALTER TABLE trials ADD COLUMN gauge_initial_tilt_deg DOUBLE PRECISION;
ALTER TABLE trials ADD COLUMN text_unreadable BIGINT CHECK (text_unreadable IN (0, 1));
