-- Render jobs for processes that render nothing themselves (serve --render remote):
-- one row per stimulus, taken by `diaphane worker` processes with FOR UPDATE SKIP
-- LOCKED under a lease they renew (sqlite: the table keeps the two schemas in step; a SQLite server renders in
-- its own process). Times are milliseconds since the epoch,
-- compared in SQL.
CREATE TABLE render_jobs (
    hash TEXT PRIMARY KEY,
    spec TEXT NOT NULL,
    -- 0: a participant waits for it; 1: prerendering.
    priority BIGINT NOT NULL,
    state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done', 'failed')),
    worker TEXT,
    lease_until_ms BIGINT,
    -- Times taken by a worker (a worker that died leaves its attempt counted).
    attempts BIGINT NOT NULL,
    -- Times rendered and stored (1 unless a worker died after storing it).
    renders BIGINT NOT NULL,
    error TEXT,
    queued_ms BIGINT NOT NULL,
    updated_ms BIGINT NOT NULL
);
CREATE INDEX render_jobs_queue ON render_jobs (state, priority, queued_ms);
