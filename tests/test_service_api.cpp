// The /v1 HTTP API of an in-process server: routes against schema/openapi.yaml, error
// documents (400 storing nothing, 404, 409, 413), and remote workers over HTTP.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <tuple>

#include "api_client.hpp"
#include "http_api.hpp"
#include "result_codec.hpp"
#include "server_app.hpp"
#include "service_test_support.hpp"

namespace granpack::service {
namespace {

using nlohmann::json;
using testing::synthetic_result;
using testing::TempDir;
using testing::wait_until;

json small_sweep(int realizations = 1) {
  return {{"name", "api"},
          {"scene", {{"preset", "paper-fast"}, {"n", 100}}},
          {"grid", {{"distributions", {"gaussian"}}, {"epsilon", {"0 aJ", "2 aJ", "4 aJ", "8 aJ"}}, {"realizations", realizations}}},
          {"seed", 3}};
}

RunExecutor synthetic() {
  return [](const Scene& s, std::uint64_t seed, const RunControl&) { return synthetic_result(s, seed); };
}

// Requests written as they go over the wire (as clients other than ApiClient send them),
// one after the other on one connection, each answer read before the next request; the
// answers' statuses and bodies.
std::vector<std::pair<int, json>> raw_http(const std::string& url, const std::vector<std::string>& requests) {
  const int port = std::stoi(url.substr(url.rfind(':') + 1));
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  EXPECT_GE(fd, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address), 0);
  std::vector<std::pair<int, json>> answers;
  std::string pending;
  char buffer[4096];
  const auto receive = [&] {
    const ssize_t got = ::recv(fd, buffer, sizeof buffer, 0);
    if (got > 0) pending.append(buffer, static_cast<std::size_t>(got));
    return got > 0;
  };
  for (const std::string& request : requests) {
    EXPECT_EQ(::send(fd, request.data(), request.size(), 0), static_cast<ssize_t>(request.size()));
    std::size_t body_at;
    while ((body_at = pending.find("\r\n\r\n")) == std::string::npos && receive()) {
    }
    if (pending.rfind("HTTP/1.1 ", 0) != 0 || body_at == std::string::npos) {
      ADD_FAILURE() << "not an HTTP answer: " << pending;
      break;
    }
    const std::size_t length_at = pending.find("Content-Length: ");
    const std::size_t length = length_at < body_at ? std::stoul(pending.substr(length_at + 16)) : 0;
    while (pending.size() < body_at + 4 + length && receive()) {
    }
    answers.emplace_back(std::stoi(pending.substr(9, 3)), json::parse(pending.substr(body_at + 4, length), nullptr, false));
    pending.erase(0, body_at + 4 + length);
  }
  ::close(fd);
  return answers;
}
std::pair<int, json> raw_http(const std::string& url, const std::string& request) {
  const auto answers = raw_http(url, std::vector<std::string>{request});
  return answers.empty() ? std::pair<int, json>{0, json()} : answers.front();
}

struct Server {
  explicit Server(int workers, RunExecutor executor = synthetic(), std::size_t max_body = 1 << 20,
                  std::size_t max_result = 256u << 20)
      : dir("api") {
    ServerOptions o;
    o.db_path = dir.file("api.db");
    o.workers = workers;
    o.http.port = 0;
    o.http.max_body_bytes = max_body;
    o.http.max_result_bytes = max_result;
    o.heartbeat_interval = 0.1;
    o.lease_seconds = 5;
    o.maintenance_interval = 0.1;
    o.executor = std::move(executor);
    app = std::make_unique<ServerApp>(o);
    app->start();
    client = std::make_unique<ApiClient>(app->url(), 10.0);
  }
  ~Server() {
    if (app) app->stop();
  }
  ApiResponse call(const std::string& method, const std::string& path, const std::optional<json>& body = std::nullopt) {
    return client->request(method, path, body);
  }
  bool finished(std::int64_t id) { return !client->get("/v1/sweeps/" + std::to_string(id))["finished_at"].is_null(); }

  TempDir dir;
  std::unique_ptr<ServerApp> app;
  std::unique_ptr<ApiClient> client;
};

// (method, path) pairs under `paths:` in the OpenAPI file: two-space-indented keys starting
// with '/', and four-space-indented HTTP methods below them.
std::set<std::pair<std::string, std::string>> openapi_routes() {
  std::ifstream in(std::string(GRANPACK_SCHEMA_DIR) + "/openapi.yaml");
  EXPECT_TRUE(in.good());
  std::set<std::pair<std::string, std::string>> routes;
  std::string line, path;
  bool in_paths = false;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] != ' ' && line[0] != '#') in_paths = line == "paths:";
    if (!in_paths) continue;
    if (line.rfind("  /", 0) == 0 && line.back() == ':') {
      path = line.substr(2, line.size() - 3);
    } else if (line.rfind("    ", 0) == 0 && line[4] != ' ') {
      const std::string key = line.substr(4, line.find(':') - 4);
      for (const char* method : {"get", "post", "put", "patch", "delete"}) {
        if (key == method) {
          std::string upper = key;
          for (auto& c : upper) c = static_cast<char>(std::toupper(c));
          routes.insert({upper, path});
        }
      }
    }
  }
  return routes;
}

TEST(ServiceApi, RoutesAgreeWithTheOpenApiDescription) {
  const auto documented = openapi_routes();
  std::set<std::pair<std::string, std::string>> served;
  for (const auto& r : api_routes()) served.insert({r.method, r.path});
  EXPECT_EQ(documented, served);
  EXPECT_GE(served.size(), 14u);

  // Each route is answered by a handler, not by the unknown-route fallback.
  Server server(0);
  for (const auto& [method, path] : served) {
    std::string concrete = path;
    if (const auto at = concrete.find("{id}"); at != std::string::npos) concrete.replace(at, 4, "987654");
    const ApiResponse r = server.call(method, concrete, method == "POST" ? std::optional<json>(json::object()) : std::nullopt);
    EXPECT_FALSE(r.status == 404 && r.body.value("field", "") == "path") << method << " " << path;
    EXPECT_TRUE(r.status < 500) << method << " " << path << ": " << r.status;
  }
  const ApiResponse unknown = server.call("GET", "/v1/nothing-here");
  EXPECT_EQ(unknown.status, 404);
  EXPECT_EQ(unknown.body["field"], "path");
}

TEST(ServiceApi, BadSweepsAre400WithFieldAndStoreNothing) {
  Server server(0);
  json wrong_eps = small_sweep();
  wrong_eps["grid"]["epsilon"][2] = "4 parsec";
  json no_grid = small_sweep();
  no_grid.erase("grid");
  json bad_scene = small_sweep();
  bad_scene["scene"]["n"] = "many";
  const std::vector<std::pair<std::string, std::string>> bodies = {
      {wrong_eps.dump(), "grid.epsilon[2]"},
      {no_grid.dump(), "grid"},
      {bad_scene.dump(), "scene.n"},
      {"[1, 2]", ""},
  };
  for (const auto& [body, field] : bodies) {
    const ApiResponse r = server.call("POST", "/v1/sweeps", json::parse(body));
    EXPECT_EQ(r.status, 400) << body;
    EXPECT_EQ(r.body["field"], field) << r.body.dump();
    EXPECT_EQ(r.body["error"], "invalid sweep");
    EXPECT_FALSE(r.body["detail"].get<std::string>().empty());
  }
  // A JSON value that is not an object.
  {
    ApiClient raw(server.app->url());
    try {
      raw.post("/v1/sweeps", json("not an object"));
      ADD_FAILURE() << "accepted a string";
    } catch (const ApiError& e) {
      EXPECT_EQ(e.status(), 400);
    }
  }
  // A number JSON cannot hold in a double.
  {
    const std::string body = R"({"name": "x", "preset": "paper-fast", "grid": {"epsilon": [1e400]}})";
    const auto [status, answer] = raw_http(server.app->url(), "POST /v1/sweeps HTTP/1.1\r\nHost: x\r\nContent-Type: "
                                                             "application/json\r\nConnection: close\r\nContent-Length: " +
                                                                 std::to_string(body.size()) + "\r\n\r\n" + body);
    EXPECT_EQ(status, 400) << answer.dump();
    EXPECT_EQ(answer["error"], "invalid sweep");
  }
  // 64 levels of nesting are read; 65 are not.
  for (const int levels : {64, 65}) {
    std::string body;
    for (int k = 0; k < levels; ++k) body += "{\"a\":";
    body += "1";
    body.append(static_cast<std::size_t>(levels), '}');
    const auto [status, answer] = raw_http(server.app->url(), "POST /v1/sweeps HTTP/1.1\r\nHost: x\r\nContent-Type: "
                                                             "application/json\r\nConnection: close\r\nContent-Length: " +
                                                                 std::to_string(body.size()) + "\r\n\r\n" + body);
    EXPECT_EQ(status, 400) << levels;  // no sweep either way
    EXPECT_EQ(answer.value("detail", std::string()).find("deeper than 64 levels") != std::string::npos, levels > 64)
        << levels << ": " << answer.dump();
  }
  // Nesting deeper than 64 levels: refused, whether it would fit the stack or (90 000
  // levels, ~540 KB, under the size limit) overflow it where the document is copied.
  for (const int depth : {100, 90000}) {
    std::string scene;
    for (int k = 0; k < depth; ++k) scene += "{\"a\":";
    scene += "1";
    scene.append(static_cast<std::size_t>(depth), '}');
    const std::string body =
        "{\"scene\":" + scene + R"(,"grid":{"distributions":["gaussian"],"epsilon":[0],"realizations":1}})";
    const auto [status, answer] = raw_http(server.app->url(), "POST /v1/sweeps HTTP/1.1\r\nHost: x\r\nContent-Type: "
                                                             "application/json\r\nConnection: close\r\nContent-Length: " +
                                                                 std::to_string(body.size()) + "\r\n\r\n" + body);
    EXPECT_EQ(status, 400) << depth;
    EXPECT_NE(answer.value("detail", std::string()).find("deeper than 64 levels"), std::string::npos) << answer.dump();
  }
  // A Range header does not cut a document short.
  {
    const auto [whole, health] =
        raw_http(server.app->url(), "GET /v1/health HTTP/1.1\r\nHost: x\r\nRange: bytes=0-10\r\nConnection: close\r\n\r\n");
    EXPECT_EQ(whole, 200);
    EXPECT_EQ(health["status"], "ok") << "the whole document, parsed";
    // One httplib cannot read is refused before any route: the answer says what to do.
    const auto [refused, why] =
        raw_http(server.app->url(), "GET /v1/health HTTP/1.1\r\nHost: x\r\nRange: bytes=abc\r\nConnection: close\r\n\r\n");
    EXPECT_EQ(refused, 416);
    EXPECT_NE(why.value("detail", std::string()).find("without one"), std::string::npos) << why.dump();
  }
  EXPECT_TRUE(server.client->get("/v1/sweeps")["sweeps"].empty()) << "nothing was stored";
  EXPECT_EQ(server.client->get("/v1/health")["queue"]["queued"], 0);
}

// An address of a scheme cpp-httplib does not speak is a bad address (no retry), not a crash.
// So are one with a path, with no host or with a port out of range, which read as a server
// that cannot be reached; an IPv6 address in brackets gets the default port.
TEST(ServiceApi, AServerAddressOfAnotherSchemeIsABadAddress) {
  for (const auto& [url, says] : std::vector<std::pair<std::string, std::string>>{
           {"ftp://127.0.0.1:1", "an http:// address is expected"},
           {"http://127.0.0.1:8750/v1", "without a path"},
           {"", "it names no host"},
           {"http://", "it names no host"},
           {"http://127.0.0.1:99999", "its port is not a number from 1 to 65535"},
           {"http://127.0.0.1:0", "its port is not a number from 1 to 65535"}}) {
    ApiClient client(url, 1.0);
    try {
      client.get("/v1/health");
      ADD_FAILURE() << url << ": no error";
    } catch (const ApiError& e) {
      EXPECT_EQ(e.kind(), ApiError::Kind::BadAddress) << url;
      EXPECT_NE(std::string(e.what()).find("not a usable server address"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(ApiClient("http://[::1]", 1.0).url(), "http://[::1]:" + std::to_string(kDefaultPort));
  EXPECT_EQ(ApiClient("127.0.0.1/", 1.0).url(), "http://127.0.0.1:" + std::to_string(kDefaultPort));
  // An IPv6 address with letters in it is reached (httplib's own URL reading takes only
  // digits in brackets): the IPv4-mapped form of the server's address.
  Server server(0);
  const std::string url = server.app->url();
  ApiClient mapped("http://[::ffff:127.0.0.1]:" + url.substr(url.rfind(':') + 1), 5.0);
  EXPECT_EQ(mapped.get("/v1/health")["status"], "ok");
}

// `curl -X POST URL` sends neither Content-Length nor Transfer-Encoding: the body is empty.
TEST(ServiceApi, APostWithoutABodyLengthHasAnEmptyBody) {
  Server server(0);
  const std::int64_t id = server.client->post("/v1/sweeps", small_sweep())["id"];
  const auto bare = [&](const std::string& path) {
    return raw_http(server.app->url(), "POST " + path + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  };
  const auto [status, answer] = bare("/v1/sweeps/" + std::to_string(id) + "/cancel");
  EXPECT_EQ(status, 200) << answer.dump();
  EXPECT_EQ(answer["cancelled_runs"], 4);
  EXPECT_EQ(server.client->get("/v1/sweeps/" + std::to_string(id))["state"], "cancelled");
  const auto [empty_status, empty] = bare("/v1/sweeps");
  EXPECT_EQ(empty_status, 400);
  EXPECT_EQ(empty["error"], "invalid sweep");
  EXPECT_NE(empty["detail"].get<std::string>().find("empty"), std::string::npos) << empty.dump();
  const auto [missing_status, missing] = bare("/v1/nothing");
  EXPECT_EQ(missing_status, 404);
  EXPECT_EQ(missing["field"], "path");
  const auto [put_status, put] =
      raw_http(server.app->url(), "PUT /v1/sweeps/1/cancel HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(put_status, 405);  // the path takes POST
  EXPECT_EQ(put["error"], "method not allowed");
  // The connection stays usable after such a request.
  const auto answers = raw_http(server.app->url(), {"POST /v1/sweeps/" + std::to_string(id) + "/cancel HTTP/1.1\r\nHost: x\r\n\r\n",
                                                    "GET /v1/health HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"});
  ASSERT_EQ(answers.size(), 2u);
  EXPECT_EQ(answers[0].first, 200);
  EXPECT_EQ(answers[0].second["state"], "cancelled");
  EXPECT_EQ(answers[1].first, 200);
  EXPECT_EQ(answers[1].second["status"], "ok");
}

// What curl --data sends unless told otherwise: the body is still the JSON document, read
// as such at any length up to the route's limit (httplib's own reading stops such a body at
// 8 KiB).
TEST(ServiceApi, AFormEncodedBodyIsReadAsJsonAtAnyLengthUnderTheLimit) {
  Server server(0);
  const std::string body = small_sweep().dump() + std::string(9000, ' ');  // JSON may end in blanks
  ASSERT_GT(body.size(), 8192u);
  ASSERT_LT(body.size(), std::size_t{1} << 20) << "under the API's own limit";
  const auto [status, answer] =
      raw_http(server.app->url(), "POST /v1/sweeps HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-www-form-urlencoded"
                                  "\r\nConnection: close\r\nContent-Length: " +
                                      std::to_string(body.size()) + "\r\n\r\n" + body);
  EXPECT_EQ(status, 201) << answer.dump();
  EXPECT_EQ(server.client->get("/v1/sweeps")["sweeps"].size(), 1u);
}

// Sends `request` on a connection of its own and reads until the server closes it (5 s at
// most): the first answer's status and body, and whether the server closed the connection.
struct ClosingAnswer {
  int status = 0;
  json body;
  bool closed = false;
};
ClosingAnswer answer_and_close(const std::string& url, const std::string& request) {
  const int port = std::stoi(url.substr(url.rfind(':') + 1));
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ClosingAnswer out;
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0) return out;
  timeval patience{5, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &patience, sizeof patience);
  ::send(fd, request.data(), request.size(), MSG_NOSIGNAL);
  std::string got;
  char buffer[4096];
  ssize_t n = 0;
  while ((n = ::recv(fd, buffer, sizeof buffer, 0)) > 0) got.append(buffer, static_cast<std::size_t>(n));
  out.closed = n == 0;
  ::close(fd);
  const std::size_t body_at = got.find("\r\n\r\n");
  if (got.rfind("HTTP/1.1 ", 0) != 0 || body_at == std::string::npos) return out;
  out.status = std::stoi(got.substr(9, 3));
  out.body = json::parse(got.substr(body_at + 4), nullptr, false);
  return out;
}

// A body the API does not take is never left on the connection, where its bytes would be
// read as the next request. Read to its end and dropped, the connection kept: another method,
// an unknown path, a body over the limit (a client still sending it reads its 413). Not read
// (httplib reads none for a GET or a DELETE without a length, takes a malformed length for 0,
// cannot undo a Content-Encoding, stops at multipart it cannot parse), or announced over the
// limit with Expect: answered, and the connection closed. Each body carries a
// request past its first 4 KiB (past what httplib drops with its read buffer) that would
// cancel the sweep if it were run.
TEST(ServiceApi, ABodyTheApiDoesNotTakeIsNeverReadAsTheNextRequest) {
  Server server(0, synthetic(), 16384);
  const std::int64_t id = server.client->post("/v1/sweeps", small_sweep())["id"];
  const std::string smuggled = "POST /v1/sweeps/" + std::to_string(id) + "/cancel HTTP/1.1\r\nHost: x\r\n\r\n";
  const auto body_of_size = [&](std::size_t size) {
    std::string body(size, ' ');
    body.replace(5000, smuggled.size(), smuggled);
    return body;
  };
  const auto head = [](const std::string& line, const std::string& headers, std::size_t length) {
    return line + " HTTP/1.1\r\nHost: x\r\n" + headers + "Content-Length: " + std::to_string(length) + "\r\n\r\n";
  };
  const std::string small = body_of_size(9000), large = body_of_size(20000);
  const std::string json_type = "Content-Type: application/json\r\n";
  const std::string health = "GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n";

  // Drained: the health check after it on the same connection is answered as itself.
  for (const auto& [what, request, status] : std::vector<std::tuple<std::string, std::string, int>>{
           {"a PUT", head("PUT /v1/sweeps", json_type, small.size()) + small, 405},
           {"an unknown path", head("POST /v1/nowhere", json_type, small.size()) + small, 404},
           {"over the limit", head("POST /v1/sweeps", json_type, large.size()) + large, 413}}) {
    const auto answers = raw_http(server.app->url(), {request, health});
    ASSERT_EQ(answers.size(), 2u) << what;
    EXPECT_EQ(answers[0].first, status) << what << ": " << answers[0].second.dump();
    EXPECT_EQ(answers[1].first, 200) << what << ": the health check after it";
  }
  // Refused and closed: nothing after the answer is read.
  std::string chunked = "DELETE /v1/sweeps/1 HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n";
  chunked += "2328\r\n" + small + "\r\n0\r\n\r\n";  // 0x2328 = 9000
  for (const auto& [what, request, status, says] :
       std::vector<std::tuple<std::string, std::string, int, std::string>>{
           {"a GET with a body", head("GET /v1/health", "", small.size()) + small, 400, "takes no body"},
           {"a chunked DELETE", chunked, 400, "takes no body"},
           {"a length that is no number", "POST /v1/sweeps HTTP/1.1\r\nHost: x\r\nContent-Length: abc\r\n\r\n" + small,
            400, "is not a body length"},
           {"gzip", head("POST /v1/sweeps", json_type + "Content-Encoding: gzip\r\n", small.size()) + small, 415,
            "'gzip' is not taken"},
           {"multipart", head("POST /v1/sweeps", "Content-Type: multipart/form-data; boundary=b\r\n", small.size()) + small,
            400, "multipart"},
           {"multipart without a boundary", head("POST /v1/sweeps", "Content-Type: multipart/form-data\r\n", small.size()) + small,
            400, "multipart"},
           // Only the head: a server that waited for the body would leave this without an answer.
           {"a GiB announced with Expect", head("POST /v1/sweeps", json_type + "Expect: 100-continue\r\n", std::size_t{1} << 30),
            413, "exceeds 16384 bytes"},
           {"over the limit, announced with Expect (and sent all the same)",
            head("POST /v1/sweeps", json_type + "Expect: 100-continue\r\n", large.size()) + large, 413,
            "exceeds 16384 bytes"}}) {
    const ClosingAnswer a = answer_and_close(server.app->url(), request + health);
    EXPECT_EQ(a.status, status) << what << ": " << a.body.dump();
    EXPECT_TRUE(a.closed) << what << ": the connection was kept";
    EXPECT_NE(a.body.value("detail", std::string()).find(says), std::string::npos) << what << ": " << a.body.dump();
  }
  EXPECT_EQ(server.client->get("/v1/sweeps/" + std::to_string(id))["state"], "queued") << "no leftover body was run";
  EXPECT_EQ(server.client->get("/v1/sweeps")["sweeps"].size(), 1u) << "nothing else was stored";
}

TEST(ServiceApi, OversizedBodyIs413AndStoresNothing) {
  Server server(0, synthetic(), 4096);
  json big = small_sweep();
  big["name"] = std::string(5000, 'x');
  const ApiResponse r = server.call("POST", "/v1/sweeps", big);
  EXPECT_EQ(r.status, 413);
  EXPECT_EQ(r.body["error"], "payload too large");
  EXPECT_TRUE(r.body.contains("field"));
  EXPECT_TRUE(r.body.contains("detail"));
  EXPECT_TRUE(server.client->get("/v1/sweeps")["sweeps"].empty());
  EXPECT_EQ(server.call("POST", "/v1/sweeps", small_sweep()).status, 201) << "a small body still goes through";
  // A body of megabytes, past what a socket's buffers hold: the client still reads the 413.
  Server default_limit(0);
  json huge = small_sweep();
  huge["name"] = std::string(3 << 20, 'x');
  const ApiResponse refused = default_limit.call("POST", "/v1/sweeps", huge);
  EXPECT_EQ(refused.status, 413) << refused.body.dump();
  EXPECT_EQ(default_limit.call("POST", "/v1/sweeps", small_sweep()).status, 201);
}

TEST(ServiceApi, ResultsLargerThanTheSweepLimitAreAccepted) {
  Server server(0);
  server.client->post("/v1/sweeps", small_sweep());
  const ApiResponse claimed = server.call("POST", "/v1/workers/claim", json{{"worker", "w"}});
  ASSERT_EQ(claimed.status, 200);
  Scene scene;
  // 40 000 samples, a paper-length run sampled every microsecond: several MiB of JSON.
  const json result = to_wire(stored_result_from(synthetic_result(scene, 1, 40000), "h", "w"));
  ASSERT_GT(result.dump().size(), std::size_t{1} << 20);
  const std::string run = "/v1/runs/" + std::to_string(claimed.body["run_id"].get<std::int64_t>());
  const ApiResponse posted = server.call("POST", run + "/result", json{{"worker", "w"}, {"result", result}});
  EXPECT_EQ(posted.status, 200) << posted.body.dump();
  EXPECT_EQ(server.client->get(run + "/series")["total_points"], 40000);
}

TEST(ServiceApi, UnknownIdsAre404AndUnfinishedRunsAre409) {
  Server server(0);
  for (const char* path : {"/v1/sweeps/77", "/v1/sweeps/77/results", "/v1/sweeps/77/runs", "/v1/runs/77",
                           "/v1/runs/77/series", "/v1/runs/77/rdf"}) {
    const ApiResponse r = server.call("GET", path);
    EXPECT_EQ(r.status, 404) << path;
    EXPECT_EQ(r.body["field"], "id") << path;
  }
  EXPECT_EQ(server.call("POST", "/v1/sweeps/77/cancel", json::object()).status, 404);
  // A path the API has, asked with a method it does not take there: 405 saying which it takes.
  const ApiResponse wrong_method = server.call("GET", "/v1/sweeps/77/cancel");
  EXPECT_EQ(wrong_method.status, 405) << wrong_method.body.dump();
  EXPECT_EQ(wrong_method.body["field"], "method");
  EXPECT_NE(wrong_method.body["detail"].get<std::string>().find("takes POST, not GET"), std::string::npos)
      << wrong_method.body.dump();
  const auto [put_status, put_answer] =
      raw_http(server.app->url(), "PUT /v1/sweeps HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(put_status, 405) << put_answer.dump();
  const int head = raw_http(server.app->url(), "HEAD /v1/workers/claim HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").first;
  EXPECT_EQ(head, 405) << "a HEAD of a route that takes POST";
  EXPECT_EQ(server.call("GET", "/v1/nothing").status, 404);
  const std::int64_t id = server.client->post("/v1/sweeps", small_sweep())["id"];
  const std::int64_t run = server.client->get("/v1/sweeps/" + std::to_string(id) + "/runs")["runs"][0]["id"];
  const ApiResponse series = server.call("GET", "/v1/runs/" + std::to_string(run) + "/series");
  EXPECT_EQ(series.status, 409) << "a queued run has no series yet";
  EXPECT_EQ(server.call("GET", "/v1/runs/" + std::to_string(run) + "/series?max_points=abc").status, 400);
}

TEST(ServiceApi, TheRdfOfARunWithoutOneIs404SayingWhy) {
  Server server(1);
  json sweep = small_sweep();
  sweep["scene"]["outputs"] = {{"rdf", false}};
  const std::int64_t id = server.client->post("/v1/sweeps", sweep)["id"];
  ASSERT_TRUE(wait_until([&] { return server.finished(id); }, 20.0));
  const std::int64_t run = server.client->get("/v1/sweeps/" + std::to_string(id) + "/runs")["runs"][0]["id"];
  const ApiResponse rdf = server.call("GET", "/v1/runs/" + std::to_string(run) + "/rdf");
  EXPECT_EQ(rdf.status, 404) << rdf.body.dump();
  EXPECT_EQ(rdf.body["field"], "id");
  EXPECT_NE(rdf.body["detail"].get<std::string>().find("outputs.rdf is false"), std::string::npos) << rdf.body.dump();
  EXPECT_EQ(server.call("GET", "/v1/runs/" + std::to_string(run) + "/series").status, 200);
}

TEST(ServiceApi, SweepThroughHttpWithLocalWorkers) {
  Server server(2);
  const ApiResponse created = server.call("POST", "/v1/sweeps", small_sweep(2));
  ASSERT_EQ(created.status, 201);
  const std::int64_t id = created.body["id"];
  EXPECT_EQ(created.body["runs"], 8);
  ASSERT_TRUE(wait_until([&] { return server.finished(id); }, 20.0));
  const json status = server.client->get("/v1/sweeps/" + std::to_string(id));
  EXPECT_EQ(status["state"], "done");
  EXPECT_EQ(status["counts"]["done"], 8);
  const json results = server.client->get("/v1/sweeps/" + std::to_string(id) + "/results");
  ASSERT_EQ(results["cells"].size(), 4u);
  EXPECT_EQ(results["cells"][0]["n"], 2);
  ASSERT_EQ(results["fits"].size(), 1u);
  EXPECT_TRUE(results["fits"][0]["ok"].get<bool>()) << results["fits"][0].dump();
  const json list = server.client->get("/v1/sweeps");
  ASSERT_EQ(list["sweeps"].size(), 1u);
  EXPECT_EQ(list["sweeps"][0]["state"], "done");
  const std::int64_t run = server.client->get("/v1/sweeps/" + std::to_string(id) + "/runs")["runs"][0]["id"];
  const json series = server.client->get("/v1/runs/" + std::to_string(run) + "/series?max_points=5");
  EXPECT_EQ(series["points"], 5);
  EXPECT_EQ(series["phi"].size(), 5u);
  const json rdf = server.client->get("/v1/runs/" + std::to_string(run) + "/rdf");
  EXPECT_EQ(rdf["g_paper"].size(), 150u);
  const json health = server.client->get("/v1/health");
  EXPECT_EQ(health["status"], "ok");
  EXPECT_EQ(health["workers"], 2);
  EXPECT_EQ(health["engine_version"], engine_version());
}

TEST(ServiceApi, RemoteWorkersClaimRenewAndHandInOverHttp) {
  Server server(0);  // no local workers: only the remote pool below does work
  const std::int64_t id = server.client->post("/v1/sweeps", small_sweep())["id"];
  HttpQueue queue(server.app->url());
  WorkerPool remote(queue, synthetic(), WorkerPoolOptions{2, "remote-test", 0.1, 0.05});
  remote.start();
  ASSERT_TRUE(wait_until([&] { return server.finished(id); }, 20.0));
  remote.stop();
  EXPECT_EQ(remote.completed(), 4);
  const json runs = server.client->get("/v1/sweeps/" + std::to_string(id) + "/runs")["runs"];
  for (const auto& r : runs) {
    EXPECT_EQ(r["state"], "done");
    EXPECT_EQ(r["worker"].get<std::string>().rfind("remote-test-", 0), 0u) << r.dump();
  }
  // Handing the same result in again changes nothing.
  const std::int64_t run = runs[0]["id"];
  const json detail = server.client->get("/v1/runs/" + std::to_string(run));
  Scene scene;
  scene.cohesion.epsilon = 0;
  const json again = to_wire(stored_result_from(synthetic_result(scene, 1), "h", "remote-test-0"));
  const ApiResponse repeat =
      server.call("POST", "/v1/runs/" + std::to_string(run) + "/result", json{{"worker", "remote-test-0"}, {"result", again}});
  EXPECT_EQ(repeat.status, 200);
  EXPECT_EQ(repeat.body["outcome"], "already_done");
  EXPECT_EQ(server.client->get("/v1/runs/" + std::to_string(run))["result"], detail["result"]);
}

// A one-run sweep computed by one remote worker running `executor`: the run, which is
// expected to fail at its first attempt, and its last error.
std::string last_error_of_a_failed_remote_run(Server& server, const RunExecutor& executor) {
  json sweep = small_sweep();
  sweep["grid"]["epsilon"] = {"0 aJ"};
  const std::int64_t id = server.client->post("/v1/sweeps", sweep)["id"];
  HttpQueue queue(server.app->url());
  WorkerPool remote(queue, executor, WorkerPoolOptions{1, "remote-refused", 0.1, 0.05});
  remote.start();
  EXPECT_TRUE(wait_until([&] { return server.finished(id); }, 20.0));
  remote.stop();
  const json run = server.client->get("/v1/sweeps/" + std::to_string(id) + "/runs")["runs"][0];
  EXPECT_EQ(run["state"], "failed") << run.dump();
  EXPECT_EQ(run["attempts"], 1) << run.dump();
  const json detail = server.client->get("/v1/runs/" + std::to_string(run["id"].get<std::int64_t>()));
  return detail["last_error"].is_string() ? detail["last_error"].get<std::string>() : std::string();
}

// A result the server refuses fails its run with the server's reason, on a remote worker as
// on a local one: left to its lease, it was computed again (the same seed, the same refused
// result) until its attempts ran out, its last error a lease's expiry.
TEST(ServiceApi, ARemoteWorkersRefusedResultFailsTheRunSayingWhy) {
  Server server(0);
  const std::string error = last_error_of_a_failed_remote_run(server, [](const Scene& s, std::uint64_t seed, const RunControl&) {
    RunResult r = synthetic_result(s, seed);
    r.phi_final = 7.5;
    return r;
  });
  EXPECT_NE(error.find("result refused: result.phi_final: 7.5 is not within [0, 1]"), std::string::npos) << error;
}

// So does one larger than the server takes (413): computed again, it would be as large.
TEST(ServiceApi, ARemoteWorkersResultTooLargeForTheServerFailsTheRun) {
  Server server(0, synthetic(), 2048, 4096);
  const std::string error = last_error_of_a_failed_remote_run(server, synthetic());
  EXPECT_NE(error.find("larger than the server takes (HTTP 413"), std::string::npos) << error;
}

TEST(ServiceApi, WorkerEndpointsCheckTheirInput) {
  Server server(0);
  server.client->post("/v1/sweeps", small_sweep());
  EXPECT_EQ(server.call("POST", "/v1/workers/claim", json{{"worker", "local-impostor"}}).status, 400);
  EXPECT_EQ(server.call("POST", "/v1/workers/claim", json::object()).status, 400);
  const ApiResponse claimed = server.call("POST", "/v1/workers/claim", json{{"worker", "w"}, {"host", "h"}});
  ASSERT_EQ(claimed.status, 200);
  const std::string run = "/v1/runs/" + std::to_string(claimed.body["run_id"].get<std::int64_t>());
  EXPECT_EQ(claimed.body["attempt"], 1);
  EXPECT_TRUE(claimed.body["scene"].is_object());
  const ApiResponse beat = server.call("POST", run + "/heartbeat", json{{"worker", "w"}, {"progress", 0.25}});
  EXPECT_EQ(beat.status, 200);
  EXPECT_TRUE(beat.body["continue"].get<bool>());
  EXPECT_DOUBLE_EQ(server.client->get(run)["progress"].get<double>(), 0.25);
  // Figures out of range are mended or dropped, and the lease is renewed all the same.
  const ApiResponse odd = server.call("POST", run + "/heartbeat", json{{"worker", "w"}, {"progress", 2.0}, {"eta_seconds", -100}});
  EXPECT_EQ(odd.status, 200);
  EXPECT_TRUE(odd.body["continue"].get<bool>());
  EXPECT_DOUBLE_EQ(server.client->get(run)["progress"].get<double>(), 1.0);
  EXPECT_TRUE(server.client->get(run)["eta_seconds"].is_null()) << server.client->get(run).dump();
  // A heartbeat with no usable progress keeps the one reported before.
  EXPECT_EQ(server.call("POST", run + "/heartbeat", json{{"worker", "w"}, {"progress", 0.5}}).status, 200);
  for (const json& beat : {json{{"worker", "w"}}, json{{"worker", "w"}, {"progress", "0.9"}}, json{{"worker", "w"}, {"progress", nullptr}}}) {
    EXPECT_EQ(server.call("POST", run + "/heartbeat", beat).status, 200);
    EXPECT_DOUBLE_EQ(server.client->get(run)["progress"].get<double>(), 0.5) << beat.dump();
  }
  const ApiResponse other = server.call("POST", run + "/heartbeat", json{{"worker", "someone-else"}});
  EXPECT_FALSE(other.body["continue"].get<bool>());
  EXPECT_EQ(server.call("POST", "/v1/runs/999/heartbeat", json{{"worker", "w"}}).status, 404);
  const ApiResponse broken = server.call("POST", run + "/result", json{{"worker", "w"}, {"result", {{"phi_final", 0.6}}}});
  EXPECT_EQ(broken.status, 400);
  EXPECT_EQ(server.client->get(run)["state"], "running") << "a malformed result stores nothing";
  {
    // Figures no run reports are refused naming the field, and store nothing either.
    Scene scene;
    const json good = to_wire(stored_result_from(synthetic_result(scene, 1, 10), "h", "w"));
    auto with = [&](const json::json_pointer& at, const json& value) {
      json r = good;
      r[at] = value;
      return r;
    };
    for (const auto& [bad, field] : std::vector<std::pair<json, std::string>>{
             {with("/phi_final"_json_pointer, 7.5), "result.phi_final"},
             {with("/z_final"_json_pointer, -4), "result.z_final"},
             {with("/dt_s"_json_pointer, 0), "result.dt_s"},
             {with("/steps"_json_pointer, -1), "result.steps"},
             {with("/steps"_json_pointer, std::uint64_t{1} << 63), "result.steps"},
             {with("/wall_seconds"_json_pointer, -1), "result.wall_seconds"},
             {with("/series/phi/3"_json_pointer, -0.1), "result.series.phi[3]"},
             {with("/series/time_s/5"_json_pointer, 0.0), "result.series.time_s[5]"},
             {with("/rdf/g_paper/0"_json_pointer, -1), "result.rdf.g_paper[0]"}}) {
      const ApiResponse refused = server.call("POST", run + "/result", json{{"worker", "w"}, {"result", bad}});
      EXPECT_EQ(refused.status, 400) << field;
      EXPECT_EQ(refused.body["field"], field) << refused.body.dump();
    }
    EXPECT_EQ(server.client->get(run)["state"], "running") << "an impossible result stores nothing";
  }
  const ApiResponse failed = server.call("POST", run + "/fail", json{{"worker", "w"}, {"error", "boom"}, {"retryable", true}});
  EXPECT_EQ(failed.body["outcome"], "requeued");
  EXPECT_EQ(server.client->get(run)["last_error"], "boom");
}

TEST(ServiceApi, CancelOverHttp) {
  Server server(0);
  const std::int64_t id = server.client->post("/v1/sweeps", small_sweep())["id"];
  const json answer = server.client->post("/v1/sweeps/" + std::to_string(id) + "/cancel", json::object());
  EXPECT_EQ(answer["cancelled_runs"], 4);
  EXPECT_EQ(answer["state"], "cancelled");
  EXPECT_EQ(server.call("POST", "/v1/workers/claim", json{{"worker", "w"}}).status, 204);
}

// Requests that hold a connection (here 12 bodies half sent, as a submission waiting for the
// store's write lock holds one) leave connections over for others: a health check is answered
// while they wait. With httplib's default of 8 it waited for the body reads to time out.
TEST(ServiceApi, RequestsThatWaitDoNotHoldUpTheOthers) {
  Server server(0);
  const int port = std::stoi(server.app->url().substr(server.app->url().rfind(':') + 1));
  std::vector<int> held;
  for (int k = 0; k < 12; ++k) {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<std::uint16_t>(port));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address), 0);
    const std::string part = "POST /v1/sweeps HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                             "Content-Length: 1000\r\n\r\n{\"name\": ";
    ASSERT_EQ(::send(fd, part.data(), part.size(), 0), static_cast<ssize_t>(part.size()));
    held.push_back(fd);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // their reads have begun
  const auto started = std::chrono::steady_clock::now();
  ApiClient quick(server.app->url(), 3.0);
  EXPECT_EQ(quick.get("/v1/health")["status"], "ok");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(), 3.0);
  for (int fd : held) ::close(fd);
}

// A second server on a port in use would share its connections with the first (the kernel
// splits them under SO_REUSEPORT), and one on a database in use would take back the first
// one's live runs as if their workers were gone.
TEST(ServiceApi, ASecondServerOnTheSamePortOrDatabaseIsRefused) {
  auto server = std::make_unique<Server>(0);
  const std::string url = server->app->url();
  const int port = std::stoi(url.substr(url.rfind(':') + 1));
  const auto expect_refused = [](ServerApp& second, const std::string& says) {
    try {
      second.start();
      ADD_FAILURE() << "a second server started";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  };
  const auto options = [](const std::string& db, int on_port) {
    ServerOptions o;
    o.db_path = db;
    o.workers = 0;
    o.http.port = on_port;
    return o;
  };
  const std::string listen_error = "cannot listen on 127.0.0.1:" + std::to_string(port);
  {
    // Twice: a start that fails leaves nothing locked, not even for the same object.
    ServerApp same_port(options(server->dir.file("other.db"), port));
    expect_refused(same_port, listen_error);
    expect_refused(same_port, listen_error);
    EXPECT_FALSE(std::filesystem::exists(server->dir.file("other.db"))) << "made by a server that never served";
    EXPECT_FALSE(std::filesystem::exists(server->dir.file("other.db") + "-lock"));
    ServerApp other_port(options(server->dir.file("other.db"), 0));
    EXPECT_GT(other_port.start(), 0);
  }
  const std::string db = server->app->options().db_path;
  ServerApp same_db(options(db, 0));
  expect_refused(same_db, "this process's own server is using " + db);
  // SQLite follows a symbolic link to the same file, and so does the lock.
  const std::string link = server->dir.file("link.db");
  std::filesystem::create_symlink(db, link);
  ServerApp through_link(options(link, 0));
  expect_refused(through_link, "is using " + link);
  // A hard link is a second name no lock file can join: refused by any name while it lasts.
  const std::string hard = server->dir.file("hard.db");
  std::filesystem::create_hard_link(db, hard);
  ServerApp through_hard_link(options(hard, 0));
  expect_refused(through_hard_link, "has 2 hard links");
  std::filesystem::remove(hard);
  EXPECT_EQ(server->client->get("/v1/health")["status"], "ok");
  // SQLite's special names (a database per connection) and what is not a database are
  // refused, and no lock file is made beside them.
  const std::string text = server->dir.file("notes.txt"), folder = server->dir.file("folder");
  std::ofstream(text) << "not a database\n";
  std::filesystem::create_directories(folder);
  const std::string fifo = server->dir.file("fifo.db");  // opening it to look would wait for a writer
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  for (const auto& [path, says] : std::vector<std::pair<std::string, std::string>>{
           {":memory:", "must be a file's path, not ':memory:'"},
           {"", "must be a file's path, not empty"},
           {"file:x.db?mode=memory", "not a URI"},
           {text, "is not an SQLite database"},
           {folder, "is a directory"},
           {fifo, "is not a regular file"},
           {server->dir.file("no-such-folder/x.db"), "its folder " + server->dir.file("no-such-folder") + " does not exist"}}) {
    ServerApp refused(options(path, 0));
    expect_refused(refused, says);
    if (!path.empty() && path[0] == '/') {
      EXPECT_FALSE(std::filesystem::exists(path + "-lock")) << path;
    }
  }

  // Stopped, the first one lets the next start on its database and its port.
  server->app->stop();
  ServerApp next(options(db, port));
  EXPECT_EQ(next.start(), port);
  next.stop();
  EXPECT_GT(through_link.start(), 0);
}

}  // namespace
}  // namespace granpack::service
