-- What the participant's page needs to never strand a participant, and what a trial
-- records about why its time does not count (postgres).
-- Why a trial's time is left out of the time statistics (NULL: it counts): a
-- comma-separated list, in this order, of 'hidden' (the page was hidden or unfocused
-- long enough), 'outage' (the study server could not be reached while the stimulus was
-- shown), 'resize' (the window was resized or the phone rotated while it was shown).
-- Other reasons join the same list.
ALTER TABLE trials ADD COLUMN timing_invalid_reason TEXT;
-- The smallest displayed stimulus (CSS pixels, its width) a trial may be shown at, part
-- of the minimum-screen setting: below it the page asks to rotate or enlarge instead.
ALTER TABLE studies ADD COLUMN min_stimulus_px BIGINT NOT NULL DEFAULT 300;
-- Joins one client address may make per 15 minutes (a lab behind one NAT address
-- raises it), and the most participants the study takes (NULL: no cap); beyond either,
-- a join is answered 429 with Retry-After, or "this study is full".
ALTER TABLE studies ADD COLUMN joins_per_address BIGINT NOT NULL DEFAULT 30;
ALTER TABLE studies ADD COLUMN max_participants BIGINT;
-- When the participant withdrew from the page (a failure they could not get past, or
-- their own choice); NULL: they did not.
ALTER TABLE participants ADD COLUMN withdrawn_at TEXT;
-- What a participant's page reported it could not get past: a stimulus that kept
-- failing, an error in the page. The reference is shown to the participant and logged,
-- so that the two can be matched.
CREATE TABLE page_problems (
    id BIGSERIAL PRIMARY KEY,
    study_id BIGINT NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    participant_id BIGINT REFERENCES participants (id) ON DELETE CASCADE,
    reference TEXT NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('stimulus', 'error', 'network')),
    detail TEXT NOT NULL,
    trial_key TEXT NOT NULL,
    created_at TEXT NOT NULL
);
CREATE INDEX page_problems_by_study ON page_problems (study_id, id);
