"""Generated from service/storage/schema.py by `python -m service.storage.schema`: do not edit.
The SQLite DDL of the embedded store, without importing SQLAlchemy at start-up."""

STORE_DDL = """
CREATE TABLE IF NOT EXISTS blocks (
    run_id TEXT NOT NULL,
    idx INTEGER NOT NULL,
    seq_lo INTEGER NOT NULL,
    seq_hi INTEGER NOT NULL,
    frame_lo INTEGER NOT NULL,
    frame_hi INTEGER NOT NULL,
    path TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    bytes INTEGER NOT NULL,
    PRIMARY KEY (run_id, idx)
);
CREATE TABLE IF NOT EXISTS capsules (
    run_id TEXT NOT NULL,
    violation_id INTEGER NOT NULL,
    frame INTEGER NOT NULL,
    first_frame INTEGER NOT NULL,
    steps INTEGER NOT NULL,
    at INTEGER NOT NULL,
    complete INTEGER NOT NULL,
    path TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    bytes INTEGER NOT NULL,
    PRIMARY KEY (run_id, violation_id)
);
CREATE TABLE IF NOT EXISTS checkpoints (
    run_id TEXT NOT NULL,
    frame INTEGER NOT NULL,
    added INTEGER NOT NULL,
    size INTEGER NOT NULL,
    digest TEXT NOT NULL,
    path TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    bytes INTEGER NOT NULL,
    reason TEXT NOT NULL,
    created DOUBLE NOT NULL,
    PRIMARY KEY (run_id, frame)
);
CREATE TABLE IF NOT EXISTS episodes (
    run_id TEXT NOT NULL,
    episode INTEGER NOT NULL,
    first_frame INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    PRIMARY KEY (run_id, episode)
);
CREATE TABLE IF NOT EXISTS metrics (
    run_id TEXT NOT NULL,
    frame INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    episode_return DOUBLE NOT NULL,
    length INTEGER NOT NULL,
    epsilon DOUBLE NOT NULL
);
CREATE INDEX IF NOT EXISTS metrics_run ON metrics (run_id, frame);
CREATE TABLE IF NOT EXISTS quarantine (
    id INTEGER NOT NULL PRIMARY KEY AUTOINCREMENT,
    run_id TEXT NOT NULL,
    frame INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    reason TEXT NOT NULL,
    restore_id INTEGER,
    data BLOB NOT NULL
);
CREATE TABLE IF NOT EXISTS restores (
    id INTEGER NOT NULL PRIMARY KEY AUTOINCREMENT,
    run_id TEXT NOT NULL,
    created DOUBLE NOT NULL,
    reason TEXT NOT NULL,
    violation_id INTEGER,
    mode TEXT NOT NULL,
    target_frame INTEGER NOT NULL,
    checkpoint_frame INTEGER,
    paper_case INTEGER,
    frame_before INTEGER NOT NULL,
    frame_after INTEGER NOT NULL,
    frames_discarded INTEGER NOT NULL,
    quarantined INTEGER NOT NULL,
    weights_source TEXT NOT NULL,
    seconds DOUBLE NOT NULL,
    reseed INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    id TEXT NOT NULL,
    env_id TEXT NOT NULL,
    created DOUBLE NOT NULL,
    config TEXT NOT NULL,
    frame INTEGER DEFAULT 0 NOT NULL,
    pending_reseed INTEGER,
    status TEXT NOT NULL,
    PRIMARY KEY (id)
);
CREATE TABLE IF NOT EXISTS violations (
    id INTEGER NOT NULL PRIMARY KEY AUTOINCREMENT,
    run_id TEXT NOT NULL,
    frame INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    detector TEXT NOT NULL,
    severity DOUBLE,
    message TEXT NOT NULL,
    evidence TEXT NOT NULL,
    action TEXT NOT NULL,
    restore_id INTEGER,
    created DOUBLE NOT NULL
);
CREATE INDEX IF NOT EXISTS violations_run ON violations (run_id, frame);
CREATE TABLE IF NOT EXISTS weights (
    run_id TEXT NOT NULL,
    idx INTEGER NOT NULL,
    path TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    bytes INTEGER NOT NULL,
    PRIMARY KEY (run_id, idx)
);
"""

DAEMON_DDL = """
CREATE TABLE IF NOT EXISTS daemon_runs (
    id TEXT NOT NULL,
    state TEXT NOT NULL,
    error TEXT,
    total_frames INTEGER,
    memory_bytes INTEGER NOT NULL,
    created DOUBLE NOT NULL,
    updated DOUBLE NOT NULL,
    status TEXT DEFAULT '{}' NOT NULL,
    deleted INTEGER DEFAULT 0 NOT NULL,
    PRIMARY KEY (id)
);
CREATE TABLE IF NOT EXISTS samples (
    run_id TEXT NOT NULL,
    frame INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    episode_return DOUBLE,
    loss DOUBLE,
    epsilon DOUBLE NOT NULL,
    fps DOUBLE NOT NULL,
    t DOUBLE NOT NULL
);
CREATE INDEX IF NOT EXISTS samples_run ON samples (run_id, frame);
"""
