#pragma once
// The store's schema migrations. The SQL lives in schema/migrations/NNN_name.sql and is
// embedded here verbatim, so an installed binary needs no schema files at run time;
// test_service_store checks that both copies agree.
#include <string>
#include <vector>

namespace granpack::service {

class Database;

struct Migration {
  int version;           // NNN of the file name; PRAGMA user_version after applying it
  std::string name;      // file name, e.g. "001_init.sql"
  std::string sql;
};

const std::vector<Migration>& migrations();
int latest_schema_version();

// Applies every migration newer than the database's user_version, each in its own
// transaction. Throws when the database is newer than this binary knows.
void apply_migrations(Database& db);

}  // namespace granpack::service
