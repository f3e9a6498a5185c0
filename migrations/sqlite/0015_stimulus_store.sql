-- The shared stimulus store's table (sqlite). A SQLite server keeps the file store
-- (`--stimulus-store file://…`); the table is here so that both dialects keep one
-- schema.
CREATE TABLE stored_stimuli (
    hash TEXT PRIMARY KEY,
    png BLOB NOT NULL,
    -- How it was rendered (the worker's StimulusManifest, JSON).
    manifest TEXT NOT NULL,
    bytes INTEGER NOT NULL,
    stored_at TEXT NOT NULL
);
