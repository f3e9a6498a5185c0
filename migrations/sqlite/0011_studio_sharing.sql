-- Sharing from the studio (sqlite).
--
-- A saved method shared with a study: every member of that study (owner or member)
-- may open it in the studio and, with the custom-methods work, use it as a condition.
-- Only the method's owner shares or stops sharing it, and only with a study they are
-- on; the share goes with the method or the study.
CREATE TABLE saved_method_shares (
    method_id INTEGER NOT NULL REFERENCES saved_methods (id) ON DELETE CASCADE,
    study_id INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    shared_at TEXT NOT NULL,
    PRIMARY KEY (method_id, study_id)
);
CREATE INDEX saved_method_shares_by_study ON saved_method_shares (study_id);

-- A studio state too long for a link's fragment, kept under its content's hash (32
-- hex digits of BLAKE3 over the spec's text): the link is `/admin/studio#state={id}`.
-- Any logged-in experimenter with the link opens it (it holds a view, no data);
-- saving the same spec twice gives the same id.
CREATE TABLE studio_states (
    id TEXT PRIMARY KEY,
    -- Who kept it first (the same spec kept by another has the same id); a state
    -- outlives its account, since others may hold links to it.
    owner_id INTEGER REFERENCES experimenters (id) ON DELETE SET NULL,
    spec TEXT NOT NULL,
    created_at TEXT NOT NULL
);
CREATE INDEX studio_states_by_owner ON studio_states (owner_id);
