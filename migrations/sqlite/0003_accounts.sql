-- Experimenters, their login sessions and their roles on studies (SQLite).
CREATE TABLE experimenters (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    -- Lower-cased and trimmed when stored: one account per address.
    email TEXT NOT NULL UNIQUE,
    -- Argon2id PHC string ($argon2id$v=19$m=…,t=…,p=…$salt$hash).
    password_hash TEXT NOT NULL,
    -- An administrator sees and manages every study and creates accounts.
    is_admin INTEGER NOT NULL DEFAULT 0 CHECK (is_admin IN (0, 1)),
    created_at TEXT NOT NULL
);

CREATE TABLE sessions (
    -- blake3 of the cookie's 128 random bits: a copy of the database logs no one in.
    token_hash TEXT PRIMARY KEY,
    experimenter_id INTEGER NOT NULL REFERENCES experimenters (id) ON DELETE CASCADE,
    -- The synchroniser token every state-changing form of this session carries.
    csrf_token TEXT NOT NULL,
    created_at TEXT NOT NULL,
    -- Unix seconds.
    expires_at INTEGER NOT NULL
);
CREATE INDEX sessions_by_experimenter ON sessions (experimenter_id);

CREATE TABLE study_members (
    study_id INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    experimenter_id INTEGER NOT NULL REFERENCES experimenters (id) ON DELETE CASCADE,
    -- An owner changes the study and its members; a member watches and downloads.
    role TEXT NOT NULL CHECK (role IN ('owner', 'member')),
    PRIMARY KEY (study_id, experimenter_id)
);
