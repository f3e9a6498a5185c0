-- Studies imported from study packages, and their scenes (Postgres).
-- The same columns as migrations/sqlite/0001_studies.sql: timestamps as RFC 3339 text,
-- flags as integers 0/1, so that both read the same through sqlx's Any driver.
CREATE TABLE studies (
    id BIGSERIAL PRIMARY KEY,
    slug TEXT NOT NULL UNIQUE,
    title TEXT NOT NULL,
    package TEXT NOT NULL,
    package_blake3 TEXT NOT NULL,
    status TEXT NOT NULL DEFAULT 'draft' CHECK (status IN ('draft', 'open', 'closed')),
    -- The design: rows of the Latin square over the models, and the methods.
    design_rows BIGINT NOT NULL,
    design_methods BIGINT NOT NULL,
    -- A participant counts toward their cell while finished, or while started and seen
    -- within this many seconds; after that the cell is free for the next one.
    active_timeout_s BIGINT NOT NULL DEFAULT 1800,
    consent_text TEXT NOT NULL,
    -- Shown on the done page (Prolific's completion code), or a URL to redirect to.
    completion_code TEXT NOT NULL,
    redirect_url TEXT,
    created_at TEXT NOT NULL
);

CREATE TABLE scenes (
    study_id BIGINT NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    scene_id TEXT NOT NULL,
    position BIGINT NOT NULL,
    task TEXT NOT NULL CHECK (task IN ('shape', 'depth')),
    practice BIGINT NOT NULL CHECK (practice IN (0, 1)),
    model TEXT NOT NULL,
    spec TEXT NOT NULL,
    truth TEXT NOT NULL,
    PRIMARY KEY (study_id, scene_id)
);
