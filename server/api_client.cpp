#include "api_client.hpp"

#include <cstdlib>
#include <optional>
#include <utility>
#include <httplib.h>

namespace granpack::service {

using nlohmann::json;

namespace {

std::string normalise_url(std::string url) {
  while (!url.empty() && url.back() == '/' && !(url.size() >= 3 && url.compare(url.size() - 3, 3, "://") == 0))
    url.pop_back();
  if (url.find("://") == std::string::npos) url = std::string("http://").append(url);
  // The port's colon: after an IPv6 address's closing bracket ([::1]:8750).
  const auto host_start = url.find("://") + 3;
  const auto after_host = url.compare(host_start, 1, "[") == 0 ? url.find(']', host_start) : host_start;
  if (after_host != std::string::npos && url.find(':', after_host) == std::string::npos)
    url.append(":").append(std::to_string(kDefaultPort));
  return url;
}

// What is wrong with a normalised address as a server's (http://HOST:PORT or https://...,
// nothing after), or "" when nothing is: a path, an empty host or a port out of range would
// otherwise read as a server that cannot be reached.
// A normalised address's host (as written, an IPv6 one in brackets) and port text.
std::pair<std::string, std::string> host_and_port(const std::string& url) {
  const std::string rest = url.substr(url.find("://") + 3);
  const auto colon = rest.rfind(':');
  return {rest.substr(0, colon), rest.substr(colon + 1)};
}

std::string address_problem(const std::string& url) {
  if (url.rfind("http://", 0) != 0 && url.rfind("https://", 0) != 0) return "an http:// address is expected";
  const auto [host, port] = host_and_port(url);
  if (host.empty()) return "it names no host";
  if (host.find('/') != std::string::npos || port.find('/') != std::string::npos)
    return "give the server's address alone, without a path: the API's paths are added to it";
  if (port.empty() || port.size() > 5 || port.find_first_not_of("0123456789") != std::string::npos ||
      std::stoi(port) < 1 || std::stoi(port) > 65535)
    return "its port is not a number from 1 to 65535";
  return "";
}

}  // namespace

std::string default_server_url() {
  if (const char* env = std::getenv("GRANPACK_SERVER"); env && *env) return normalise_url(env);
  return "http://127.0.0.1:" + std::to_string(kDefaultPort);
}

ApiClient::ApiClient(std::string base_url, double timeout_seconds)
    : url_(normalise_url(std::move(base_url))), timeout_seconds_(timeout_seconds) {}

ApiResponse ApiClient::request(const std::string& method, const std::string& path, const std::optional<json>& body) {
  // A fresh connection per request keeps the client safe to share between threads.
  if (const std::string why = address_problem(url_); !why.empty())
    throw ApiError(ApiError::Kind::BadAddress, 0, "", "", "not a usable server address: " + url_ + " (" + why + ")");
  std::optional<httplib::Client> made;
  try {
    if (url_.rfind("http://", 0) == 0) {
      // By host and port: httplib's own reading of a URL takes an IPv6 address in brackets
      // only when it is all digits ([::1], not [fd00::2]).
      auto [host, port] = host_and_port(url_);
      if (host.size() > 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
      made.emplace(host, std::stoi(port));
    } else {
      made.emplace(url_);
    }
  } catch (const std::exception&) {  // a scheme cpp-httplib does not speak throws here
    made.reset();
  }
  if (!made || !made->is_valid()) {
    throw ApiError(ApiError::Kind::BadAddress, 0, "", "",
                   "not a usable server address: " + url_ + " (an http:// address is expected)");
  }
  httplib::Client& client = *made;
  const auto seconds = static_cast<time_t>(timeout_seconds_);
  const auto micros = static_cast<time_t>((timeout_seconds_ - static_cast<double>(seconds)) * 1e6);
  client.set_connection_timeout(seconds < 5 ? seconds : 5, seconds < 5 ? micros : 0);
  client.set_read_timeout(seconds, micros);
  client.set_write_timeout(seconds, micros);

  httplib::Result result{nullptr, httplib::Error::Unknown};
  if (method == "GET") {
    result = client.Get(path);
  } else if (method == "POST") {
    result = client.Post(path, body ? body->dump() : std::string("{}"), "application/json");
  } else {
    throw std::invalid_argument("unsupported method " + method);
  }
  if (!result) {
    std::string why;
    switch (result.error()) {
      case httplib::Error::Connection: why = "connection refused or host unreachable"; break;
      case httplib::Error::ConnectionTimeout: why = "timed out connecting"; break;
      case httplib::Error::Read: why = "the connection closed without an answer"; break;
      case httplib::Error::Write: why = "the connection closed while sending"; break;
      default: why = httplib::to_string(result.error()); break;
    }
    throw ApiError(ApiError::Kind::Unreachable, 0, "", why, "cannot reach the granpack server at " + url_ + " (" + why + ")");
  }
  ApiResponse response;
  response.status = result->status;
  if (!result->body.empty()) {
    try {
      response.body = json::parse(result->body);
    } catch (const json::parse_error&) {
      throw ApiError(ApiError::Kind::BadResponse, result->status, "", result->body.substr(0, 200),
                     url_ + path + " answered " + std::to_string(result->status) + " with a body that is not JSON");
    }
  }
  return response;
}

namespace {

json checked(const ApiResponse& response, const std::string& path) {
  if (response.status < 400) return response.body;
  std::string error = "HTTP " + std::to_string(response.status);
  std::string field, detail;
  if (response.body.is_object()) {
    if (response.body.contains("error") && response.body["error"].is_string()) error = response.body["error"];
    if (response.body.contains("field") && response.body["field"].is_string()) field = response.body["field"];
    if (response.body.contains("detail") && response.body["detail"].is_string()) detail = response.body["detail"];
  }
  // "no sweep 5" says it all for a 404; other errors name what was wrong and where.
  std::string message;
  if (response.status == 404 && !detail.empty()) {
    message = detail;
  } else {
    message = error;
    if (!field.empty()) message += ": " + field;
    if (!detail.empty()) message += ": " + detail;
  }
  (void)path;
  throw ApiError(ApiError::Kind::Http, response.status, field, detail, message);
}

}  // namespace

json ApiClient::get(const std::string& path) { return checked(request("GET", path, std::nullopt), path); }

json ApiClient::post(const std::string& path, const json& body) { return checked(request("POST", path, body), path); }

}  // namespace granpack::service
