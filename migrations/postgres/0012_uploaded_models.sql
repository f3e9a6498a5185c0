-- Models of one's own (postgres): OBJ files experimenters upload through the dashboard or
-- `diaphane models add`. The file is stored content-addressed under the model root as
-- `models/uploads/<blake3>.obj`; the name given here is metadata only and never
-- reaches a path. Two uploads of the same bytes share one file.
CREATE TABLE uploaded_models (
    id BIGSERIAL PRIMARY KEY,
    -- Who uploaded it; a model outlives its account while studies use it.
    owner_id BIGINT REFERENCES experimenters (id) ON DELETE SET NULL,
    -- 1–64 of a-z, 0-9, - and _; unique per owner (recipes say `upload:<name>`).
    name TEXT NOT NULL,
    blake3 TEXT NOT NULL,
    bytes BIGINT NOT NULL,
    vertices BIGINT NOT NULL,
    triangles BIGINT NOT NULL,
    meshes BIGINT NOT NULL,
    -- What the loader set aside as unused (JSON list of {what, count, first_line}).
    ignored TEXT NOT NULL,
    created_at TEXT NOT NULL,
    UNIQUE (owner_id, name)
);
CREATE INDEX uploaded_models_by_hash ON uploaded_models (blake3);

-- Which studies use which uploaded model: their members may use it too, and a model a
-- study uses cannot be deleted (no cascade from the model's side).
CREATE TABLE study_uploaded_models (
    study_id BIGINT NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    model_id BIGINT NOT NULL REFERENCES uploaded_models (id),
    PRIMARY KEY (study_id, model_id)
);
CREATE INDEX study_uploaded_models_by_model ON study_uploaded_models (model_id);
