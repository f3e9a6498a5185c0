-- What the participant's page needs from a study, and what a trial records about how it
-- was shown (sqlite).
-- The researcher's contact, shown on the consent screen (empty: none given).
ALTER TABLE studies ADD COLUMN contact_text TEXT NOT NULL DEFAULT '';
-- The smallest screen (CSS pixels, either orientation) the study may be taken on; a
-- smaller one is told so before consent.
ALTER TABLE studies ADD COLUMN min_screen_width INTEGER NOT NULL DEFAULT 320;
ALTER TABLE studies ADD COLUMN min_screen_height INTEGER NOT NULL DEFAULT 480;
-- Why an experimenter excluded the participant (NULL while not excluded).
ALTER TABLE participants ADD COLUMN exclusion_reason TEXT;
-- The trial's 1-based place in the participant's session, the gauge's seeded starting
-- orientation (shape trials), and whether a text trial was answered "I can't read it".
ALTER TABLE trials ADD COLUMN position INTEGER;
ALTER TABLE trials ADD COLUMN gauge_initial_slant_deg REAL;
ALTER TABLE trials ADD COLUMN gauge_initial_tilt_deg REAL;
ALTER TABLE trials ADD COLUMN text_unreadable INTEGER CHECK (text_unreadable IN (0, 1));
-- The page's key for one browser's consent (random, in its localStorage): a consent
-- posted twice resumes the participant it created. Unique per study; NULL for
-- participants who joined otherwise (NULLs are distinct in a unique index).
ALTER TABLE participants ADD COLUMN join_key TEXT;
CREATE UNIQUE INDEX participants_by_join_key ON participants (study_id, join_key);
