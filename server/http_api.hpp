#pragma once
// The HTTP/JSON API under /v1 (schema/openapi.yaml). Routes only: every document comes from
// the service. Errors are {"error", "field", "detail"} with 400 (bad input), 404 (no such
// id or route), 409 (wrong state), 413 (body too large), 500/503.
#include <cstddef>
#include <functional>
#include <memory>
#include <regex>
#include <string>
#include <utility>
#include <vector>
#include <nlohmann/json.hpp>

namespace httplib {
class Server;
struct Request;
struct Response;
}

namespace granpack::service {

class Service;

struct Route {
  std::string method;  // "GET", "POST"
  std::string path;    // OpenAPI template, e.g. "/v1/runs/{id}/series"
};
// Every route the server answers; a test checks it against schema/openapi.yaml.
const std::vector<Route>& api_routes();

// Connections served at once: reads and heartbeats go on while submissions wait for the store.
inline constexpr std::size_t kHttpThreads = 32;

struct HttpOptions {
  std::string host = "127.0.0.1";
  int port = 8750;  // 0: any free port
  std::size_t max_body_bytes = 1 << 20;        // a sweep; larger: 413
  std::size_t max_result_bytes = 256u << 20;   // a worker's result (series of long runs)
};

class ApiServer {
 public:
  // `health_extra` adds fields to GET /v1/health (worker counts and the like).
  ApiServer(Service& service, HttpOptions options, std::function<nlohmann::json()> health_extra = {});
  ~ApiServer();
  ApiServer(const ApiServer&) = delete;
  ApiServer& operator=(const ApiServer&) = delete;

  int bind();     // the port bound; throws std::runtime_error when the address is not available
  // Throws what bind() would when `options` names a port that cannot be bound now (tried and
  // let go at once), so that a server can find out before it opens anything else.
  static void check_address(const HttpOptions& options);
  void listen();  // serves until stop()
  void stop();
  int port() const { return port_; }
  bool running() const;

 private:
  void install_routes();

  Service& service_;
  HttpOptions options_;
  std::function<nlohmann::json()> health_extra_;
  std::unique_ptr<httplib::Server> server_;
  // The POST routes, for requests that come without a body length (install_routes).
  std::vector<std::pair<std::regex, std::function<void(const httplib::Request&, httplib::Response&)>>> bodiless_posts_;
  std::vector<std::pair<std::regex, std::size_t>> post_limits_;  // each POST route's body limit
  std::vector<std::pair<std::regex, std::string>> route_methods_;  // each route's path pattern and method
  int port_ = 0;
  double started_at_ = 0;
};

}  // namespace granpack::service
