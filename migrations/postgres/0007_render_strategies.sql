-- The layer strategy measured cheaper per adapter and kind of per-layer scene (model,
-- size, layer budget), by `study prerender`, so that no participant's request waits for
-- a measurement and a restarted server keeps what it learnt (postgres).
CREATE TABLE render_strategies (
    adapter TEXT NOT NULL,
    model_hash TEXT NOT NULL,
    width BIGINT NOT NULL,
    height BIGINT NOT NULL,
    budget BIGINT NOT NULL,
    strategy TEXT NOT NULL CHECK (strategy IN ('fragment-list', 'depth-peeling')),
    -- NULL: fragment lists did not fit the scene.
    lists_ms DOUBLE PRECISION,
    peeling_ms DOUBLE PRECISION NOT NULL,
    measured_at TEXT NOT NULL,
    PRIMARY KEY (adapter, model_hash, width, height, budget)
);
