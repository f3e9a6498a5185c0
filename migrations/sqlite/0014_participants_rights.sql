-- Participants' rights: withdrawal codes, erasure tombstones, consent versions,
-- retention of identifiers, and the study's language (sqlite).
--
-- The withdrawal code, shown from consent on, kept only as its hash (as the resume
-- code is): with it a participant asks for erasure without revealing anything else.
ALTER TABLE participants ADD COLUMN withdrawal_hash TEXT;
-- 1 when a participant who withdrew chose to keep the answers they gave (then
-- withdrawn_at is set too); their rows stay, and a fixed rule keeps them out of the
-- statistics. One who chose deletion leaves no row, only a tombstone.
ALTER TABLE participants ADD COLUMN withdrawal_kept INTEGER NOT NULL DEFAULT 0 CHECK (withdrawal_kept IN (0, 1));
-- Which consent the participant agreed to: the hash of everything its screen showed
-- (consent_versions). NULL for those who joined before versions were kept.
ALTER TABLE participants ADD COLUMN consent_version TEXT;
CREATE INDEX participants_by_withdrawal ON participants (withdrawal_hash);
-- Withdrawals recorded before this version (0008's, from the problem screen) kept
-- their answers.
UPDATE participants SET withdrawal_kept = 1 WHERE withdrawn_at IS NOT NULL;

-- What an erasure leaves: who the participant was in the design (their number and
-- cell), when, by whom and why; no answer and no identifier. Participant numbers are
-- the participants table's ids, which are never reused (AUTOINCREMENT / BIGSERIAL).
CREATE TABLE erasures (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    study_id INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    participant INTEGER NOT NULL,
    row_index INTEGER NOT NULL,
    method_index INTEGER NOT NULL,
    reason TEXT NOT NULL CHECK (reason IN ('participant-request', 'withdrawn', 'ethics', 'other')),
    -- The account's email, 'participant' (their own withdrawal with deletion) or
    -- 'command line'.
    erased_by TEXT NOT NULL,
    erased_at TEXT NOT NULL,
    UNIQUE (study_id, participant)
);

-- Every consent screen someone agreed to, one copy per version: the version is the
-- BLAKE3 hash (64 bits, hex) of these four fields (server/src/consent.rs), so that the record shows what
-- each participant read even after the text was edited.
CREATE TABLE consent_versions (
    study_id INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    version TEXT NOT NULL,
    language TEXT NOT NULL,
    consent_text TEXT NOT NULL,
    -- The generated "what is recorded" list and rights, one item per line.
    recorded TEXT NOT NULL,
    contact_text TEXT NOT NULL,
    -- The day (YYYY-MM-DD) someone first agreed: no time, which with a tombstone
    -- could date an erased participant's join.
    first_consent_at TEXT NOT NULL,
    PRIMARY KEY (study_id, version)
);

-- Retention: the identifiers (panel ids, join keys, user agents) of every participant
-- are erased this many days after the study closes; NULL: kept until erased by hand.
ALTER TABLE studies ADD COLUMN retention_days INTEGER CHECK (retention_days IS NULL OR retention_days >= 0);
-- When the study was last closed (RFC 3339), and when retention erased its identifiers.
ALTER TABLE studies ADD COLUMN closed_at TEXT;
ALTER TABLE studies ADD COLUMN identifiers_erased_at TEXT;
-- A study closed before this version counts its retention from the upgrade.
UPDATE studies SET closed_at = strftime('%Y-%m-%dT%H:%M:%SZ', 'now') WHERE status = 'closed';
