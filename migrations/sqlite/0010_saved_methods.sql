-- Methods of one's own, saved from the studio (sqlite): a name, a description and the
-- scene spec the researcher designed by looking at it (its appearance fields are the
-- method; the model, size and camera are the view it was designed on, kept so that the
-- studio reopens it as it was).
CREATE TABLE saved_methods (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    owner_id INTEGER NOT NULL REFERENCES experimenters (id) ON DELETE CASCADE,
    -- 1–64 lower-case letters, digits and dashes; unique per owner; never a preset's.
    name TEXT NOT NULL,
    description TEXT NOT NULL,
    -- The scene spec as JSON (valid when saved: SceneSpec::from_json).
    spec TEXT NOT NULL,
    created_at TEXT NOT NULL,
    UNIQUE (owner_id, name)
);
