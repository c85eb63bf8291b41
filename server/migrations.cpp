#include "migrations.hpp"

#include <string>

#include "sqlite_db.hpp"

namespace granpack::service {

const std::vector<Migration>& migrations() {
  static const std::vector<Migration> all = {
      {1, "001_init.sql", R"SQL(-- granpack store, version 1. Times are Unix seconds (REAL). Seeds are unsigned 64-bit values
-- stored in SQLite's signed INTEGER by two's complement.

CREATE TABLE sweeps (
  id           INTEGER PRIMARY KEY AUTOINCREMENT,
  name         TEXT    NOT NULL,
  spec_json    TEXT    NOT NULL,              -- the sweep as submitted, defaults filled in
  sweep_seed   INTEGER NOT NULL,
  cancelled    INTEGER NOT NULL DEFAULT 0 CHECK (cancelled IN (0, 1)),
  created_at   REAL    NOT NULL,
  finished_at  REAL                           -- set when no run is queued or running
);

CREATE TABLE runs (
  id                INTEGER PRIMARY KEY AUTOINCREMENT,
  sweep_id          INTEGER NOT NULL REFERENCES sweeps(id),
  distribution      TEXT    NOT NULL,
  distribution_index INTEGER NOT NULL,
  epsilon           REAL    NOT NULL,         -- [J]
  epsilon_index     INTEGER NOT NULL,
  realization       INTEGER NOT NULL,
  seed              INTEGER NOT NULL,
  scene_json        TEXT    NOT NULL,         -- canonical scene of this run
  param_hash        TEXT    NOT NULL,         -- SHA-256 of (scene, seed, engine version)
  state             TEXT    NOT NULL DEFAULT 'queued'
                    CHECK (state IN ('queued', 'running', 'done', 'failed', 'cancelled')),
  attempts          INTEGER NOT NULL DEFAULT 0,
  max_attempts      INTEGER NOT NULL CHECK (max_attempts >= 1),
  lease_owner       TEXT,
  lease_expires_at  REAL,
  progress          REAL    NOT NULL DEFAULT 0,   -- fraction done of the current attempt
  eta_seconds       REAL,
  last_error        TEXT,
  reused_from       INTEGER REFERENCES runs(id),  -- done without running: same parameters as that run
  worker            TEXT,                     -- last lease owner
  host              TEXT,                     -- host of the last lease owner
  queued_at         REAL    NOT NULL,
  started_at        REAL,
  finished_at       REAL,
  UNIQUE (sweep_id, distribution_index, epsilon_index, realization)
);
CREATE INDEX runs_by_state ON runs(state, id);
CREATE INDEX runs_by_sweep ON runs(sweep_id, state);
CREATE INDEX runs_by_hash ON runs(param_hash, state);

-- One row per run that was computed (reused runs point at the run that holds theirs).
CREATE TABLE results (
  run_id                  INTEGER PRIMARY KEY REFERENCES runs(id),
  engine_version          TEXT    NOT NULL,
  host                    TEXT    NOT NULL,
  worker                  TEXT    NOT NULL,
  phi_initial             REAL    NOT NULL,
  phi_initial_box         REAL    NOT NULL,
  phi_final               REAL    NOT NULL,
  z_final                 REAL    NOT NULL,
  ke_final_translational  REAL    NOT NULL,  -- [J] per particle
  ke_final_rotational     REAL    NOT NULL,  -- [J] per particle
  sim_time                REAL    NOT NULL,  -- [s]
  settled                 INTEGER NOT NULL,
  steps                   INTEGER NOT NULL,
  dt                      REAL    NOT NULL,  -- [s]
  wall_seconds            REAL    NOT NULL,
  us_per_particle_step    REAL    NOT NULL,
  radii_json              TEXT    NOT NULL,  -- realized radius statistics [m]
  limits_json             TEXT    NOT NULL,  -- stability limits [s]
  stored_at               REAL    NOT NULL
);

CREATE TABLE series (
  run_id                 INTEGER NOT NULL REFERENCES results(run_id),
  idx                    INTEGER NOT NULL,
  time                   REAL    NOT NULL,  -- [s]
  packing_fraction       REAL    NOT NULL,
  coordination_number    REAL    NOT NULL,
  ke_translational       REAL    NOT NULL,  -- [J] per particle
  ke_rotational          REAL    NOT NULL,  -- [J] per particle
  PRIMARY KEY (run_id, idx)
) WITHOUT ROWID;

CREATE TABLE rdf (
  run_id   INTEGER NOT NULL REFERENCES results(run_id),
  idx      INTEGER NOT NULL,
  r        REAL    NOT NULL,  -- shell centre [m]
  g_paper  REAL    NOT NULL,  -- eqs. 14-15, sums to 1 over the shells
  g_ideal  REAL    NOT NULL,  -- ideal-gas normalised g(r)
  PRIMARY KEY (run_id, idx)
) WITHOUT ROWID;

-- phi(eps) = phi_max - A exp(B eps) per distribution of a finished sweep.
CREATE TABLE fits (
  sweep_id          INTEGER NOT NULL REFERENCES sweeps(id),
  distribution      TEXT    NOT NULL,
  distribution_index INTEGER NOT NULL,
  ok                INTEGER NOT NULL,
  message           TEXT    NOT NULL,
  points            INTEGER NOT NULL,
  distinct_epsilon  INTEGER NOT NULL,
  weighted          INTEGER NOT NULL,
  phi_max           REAL, phi_max_err REAL,
  a                 REAL, a_err       REAL,
  b                 REAL, b_err       REAL,  -- [1/J]
  r_squared         REAL,
  chi2_per_dof      REAL,
  computed_at       REAL    NOT NULL,
  PRIMARY KEY (sweep_id, distribution_index)
);
)SQL"},
  };
  return all;
}

int latest_schema_version() { return migrations().back().version; }

void apply_migrations(Database& db) {
  int current = 0;
  {
    auto query = db.prepare("PRAGMA user_version");
    if (query.step()) current = static_cast<int>(query.column_int(0));
  }
  if (current > latest_schema_version()) {
    throw DatabaseError("database " + db.path() + " has schema version " + std::to_string(current) +
                            ", newer than this granpack knows (" + std::to_string(latest_schema_version()) + ")",
                        0);
  }
  db.exec("PRAGMA journal_mode = WAL");  // persistent: every later connection has it
  for (const auto& migration : migrations()) {
    if (migration.version <= current) continue;
    WriteTransaction transaction(db);
    db.exec(migration.sql);
    db.exec("PRAGMA user_version = " + std::to_string(migration.version));
    transaction.commit();
  }
}

}  // namespace granpack::service
