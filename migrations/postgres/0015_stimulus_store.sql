-- The shared stimulus store (`--stimulus-store postgres`): every rendered PNG under
-- its content hash, written once, read by every server process on this database
-- (postgres).
CREATE TABLE stored_stimuli (
    hash TEXT PRIMARY KEY,
    png BYTEA NOT NULL,
    -- How it was rendered (the worker's StimulusManifest, JSON).
    manifest TEXT NOT NULL,
    bytes BIGINT NOT NULL,
    stored_at TEXT NOT NULL
);
