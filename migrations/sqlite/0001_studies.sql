-- Studies imported from study packages, and their scenes (SQLite).
-- Timestamps are RFC 3339 text in UTC; flags are integers 0/1: the same columns read
-- the same through sqlx's Any driver on SQLite and Postgres.
CREATE TABLE studies (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    slug TEXT NOT NULL UNIQUE,
    title TEXT NOT NULL,
    -- study.json as imported, canonical bytes (what `diaphane study export` writes back).
    package TEXT NOT NULL,
    package_blake3 TEXT NOT NULL,
    status TEXT NOT NULL DEFAULT 'draft' CHECK (status IN ('draft', 'open', 'closed')),
    -- The design: rows of the Latin square over the models, and the methods.
    design_rows INTEGER NOT NULL,
    design_methods INTEGER NOT NULL,
    -- A participant counts toward their cell while finished, or while started and seen
    -- within this many seconds; after that the cell is free for the next one.
    active_timeout_s INTEGER NOT NULL DEFAULT 1800,
    consent_text TEXT NOT NULL,
    -- Shown on the done page (Prolific's completion code), or a URL to redirect to.
    completion_code TEXT NOT NULL,
    redirect_url TEXT,
    created_at TEXT NOT NULL
);

CREATE TABLE scenes (
    study_id INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    scene_id TEXT NOT NULL,
    position INTEGER NOT NULL,
    task TEXT NOT NULL CHECK (task IN ('shape', 'depth')),
    practice INTEGER NOT NULL CHECK (practice IN (0, 1)),
    model TEXT NOT NULL,
    spec TEXT NOT NULL,
    truth TEXT NOT NULL,
    PRIMARY KEY (study_id, scene_id)
);
