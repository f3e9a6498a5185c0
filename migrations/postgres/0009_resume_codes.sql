-- A panel id is not a credential (the study link carries it, researchers see it): a
-- participant continues on another browser with the resume code shown at consent
-- (postgres).
-- The code's keyed hash (BLAKE3 over the study and the normalised code, hex); the
-- code itself is never stored. NULL: none issued. A new consent in the same browser
-- issues a new code, which replaces the old.
ALTER TABLE participants ADD COLUMN resume_hash TEXT;
CREATE UNIQUE INDEX participants_by_resume_hash ON participants (study_id, resume_hash);
-- Whether a panel id alone (a link's pid, without Prolific's session proof) resumes its
-- participant in any browser: off (0) by default, since anyone who knows or guesses an
-- id would take over that participation. A lab that hands out ids itself may turn it on.
ALTER TABLE studies ADD COLUMN resume_by_panel_id BIGINT NOT NULL DEFAULT 0;
