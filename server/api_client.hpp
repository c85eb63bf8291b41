#pragma once
// A small client of the /v1 JSON API, used by the CLI and by remote workers.
#include <optional>
#include <stdexcept>
#include <string>
#include <nlohmann/json.hpp>

namespace granpack::service {

class ApiError : public std::runtime_error {
 public:
  // BadAddress: a server URL no request can reach (another scheme): not worth retrying.
  enum class Kind { Unreachable, Http, BadResponse, BadAddress };
  ApiError(Kind kind, int status, std::string field, std::string detail, const std::string& message)
      : std::runtime_error(message), kind_(kind), status_(status), field_(std::move(field)), detail_(std::move(detail)) {}
  Kind kind() const { return kind_; }
  int status() const { return status_; }  // HTTP status; 0 when unreachable
  const std::string& field() const { return field_; }
  const std::string& detail() const { return detail_; }

 private:
  Kind kind_;
  int status_;
  std::string field_, detail_;
};

struct ApiResponse {
  int status = 0;
  nlohmann::json body;  // null for an empty body
};

class ApiClient {
 public:
  // base_url: "http://host:port", "host:port" or "host" (port 8750).
  explicit ApiClient(std::string base_url, double timeout_seconds = 30.0);
  const std::string& url() const { return url_; }

  // Throws ApiError: Unreachable (no connection), Http (status ≥ 400, with the API's
  // error/field/detail), BadResponse (not JSON).
  nlohmann::json get(const std::string& path);
  nlohmann::json post(const std::string& path, const nlohmann::json& body);
  // Any HTTP status comes back; only a missing connection or a non-JSON body throws.
  ApiResponse request(const std::string& method, const std::string& path, const std::optional<nlohmann::json>& body);

 private:
  std::string url_;
  double timeout_seconds_;
};

constexpr int kDefaultPort = 8750;
std::string default_server_url();  // $GRANPACK_SERVER or http://127.0.0.1:8750

}  // namespace granpack::service
