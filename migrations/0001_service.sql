-- The map service's store: uploaded maps, their processed versions, the job
-- queue, per-version results (trees, rows, graph nodes and edges), API keys
-- and idempotency records. Large blobs live in the data folder; rows here
-- hold their paths relative to it.

CREATE TABLE maps (
    id              TEXT PRIMARY KEY NOT NULL,          -- UUID
    name            TEXT NOT NULL,
    sha256          TEXT NOT NULL UNIQUE,               -- same content, same map
    size_bytes      INTEGER NOT NULL,
    format          TEXT NOT NULL,                      -- pcd | las | ply
    blob_path       TEXT NOT NULL,                      -- relative to the data folder
    metadata        TEXT NOT NULL DEFAULT '{}',         -- JSON object from the uploader
    current_version INTEGER,                            -- NULL until the first version commits
    created_at      TEXT NOT NULL
);

CREATE TABLE map_versions (
    map_id      TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
    version     INTEGER NOT NULL,
    job_id      TEXT NOT NULL,
    etag        TEXT NOT NULL,                          -- strong validator of this version
    detector    TEXT NOT NULL,
    params      TEXT NOT NULL,                          -- JSON
    result_dir  TEXT NOT NULL,                          -- relative to the data folder
    graph       TEXT NOT NULL,                          -- the navigation graph, JSON
    report      TEXT NOT NULL,                          -- JSON: timings and counts
    created_at  TEXT NOT NULL,
    PRIMARY KEY (map_id, version)
);

CREATE TABLE jobs (
    seq              INTEGER PRIMARY KEY AUTOINCREMENT, -- claim order
    id               TEXT NOT NULL UNIQUE,              -- UUID
    map_id           TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    params           TEXT NOT NULL,                     -- JSON: pipeline parameters
    trees            TEXT,                              -- JSON: user-supplied trees, if any
    stage            TEXT,
    progress         REAL NOT NULL DEFAULT 0,           -- 0..1 within the whole run
    timings          TEXT NOT NULL DEFAULT '[]',        -- JSON: [{stage, seconds}]
    error            TEXT,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    attempts         INTEGER NOT NULL DEFAULT 0,
    version          INTEGER,                           -- the map version it produced
    created_at       TEXT NOT NULL,
    started_at       TEXT,
    finished_at      TEXT
);
CREATE INDEX jobs_by_state ON jobs (state, seq);
CREATE INDEX jobs_by_map ON jobs (map_id, seq);

CREATE TABLE trees (
    map_id         TEXT NOT NULL,
    version        INTEGER NOT NULL,
    tree_id        INTEGER NOT NULL,
    x              REAL NOT NULL,
    y              REAL NOT NULL,
    z              REAL NOT NULL,
    min_x          REAL NOT NULL,
    min_y          REAL NOT NULL,
    min_z          REAL NOT NULL,
    max_x          REAL NOT NULL,
    max_y          REAL NOT NULL,
    max_z          REAL NOT NULL,
    score          REAL NOT NULL,
    height         REAL NOT NULL,
    crown_diameter REAL NOT NULL,
    row_id         INTEGER,                             -- the row it belongs to, if any
    PRIMARY KEY (map_id, version, tree_id),
    FOREIGN KEY (map_id, version) REFERENCES map_versions(map_id, version) ON DELETE CASCADE
);

CREATE TABLE tree_rows (
    map_id  TEXT NOT NULL,
    version INTEGER NOT NULL,
    row_id  INTEGER NOT NULL,
    data    TEXT NOT NULL,                              -- JSON record of the row
    PRIMARY KEY (map_id, version, row_id),
    FOREIGN KEY (map_id, version) REFERENCES map_versions(map_id, version) ON DELETE CASCADE
);

CREATE TABLE graph_nodes (
    map_id  TEXT NOT NULL,
    version INTEGER NOT NULL,
    node_id INTEGER NOT NULL,
    x       REAL NOT NULL,
    y       REAL NOT NULL,
    data    TEXT NOT NULL,                              -- JSON record of the node
    PRIMARY KEY (map_id, version, node_id),
    FOREIGN KEY (map_id, version) REFERENCES map_versions(map_id, version) ON DELETE CASCADE
);

CREATE TABLE graph_edges (
    map_id    TEXT NOT NULL,
    version   INTEGER NOT NULL,
    edge_id   INTEGER NOT NULL,
    from_node INTEGER NOT NULL,
    to_node   INTEGER NOT NULL,
    data      TEXT NOT NULL,                            -- JSON record of the edge
    PRIMARY KEY (map_id, version, edge_id),
    FOREIGN KEY (map_id, version) REFERENCES map_versions(map_id, version) ON DELETE CASCADE
);

CREATE TABLE api_keys (
    id         TEXT PRIMARY KEY NOT NULL,               -- UUID, shown in logs instead of the key
    hash       TEXT NOT NULL UNIQUE,                    -- hex SHA-256 of the key; the key itself is never stored
    role       TEXT NOT NULL CHECK (role IN ('manager', 'robot', 'dashboard')),
    label      TEXT NOT NULL DEFAULT '',
    created_at TEXT NOT NULL
);

CREATE TABLE idempotency_keys (
    key        TEXT PRIMARY KEY NOT NULL,
    sha256     TEXT NOT NULL,
    map_id     TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
    job_id     TEXT NOT NULL,
    created_at TEXT NOT NULL
);
