#include "http_api.hpp"

#include <algorithm>
#include <cstdlib>
#include <optional>
#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>
#include <map>
#include <regex>
#include <spdlog/spdlog.h>

#include "granpack/errors.hpp"
#include "granpack/input_file.hpp"
#include "granpack/simulation.hpp"
#include "result_codec.hpp"
#include "service.hpp"
#include "sqlite_db.hpp"

// After the engine headers: <resolv.h>, pulled in by httplib.h, defines a macro `_res` that
// collides with a parameter name inside Eigen.
#include <httplib.h>

namespace granpack::service {

using nlohmann::json;

const std::vector<Route>& api_routes() {
  static const std::vector<Route> routes = {
      {"GET", "/v1/health"},
      {"POST", "/v1/sweeps"},
      {"GET", "/v1/sweeps"},
      {"GET", "/v1/sweeps/{id}"},
      {"GET", "/v1/sweeps/{id}/runs"},
      {"GET", "/v1/sweeps/{id}/results"},
      {"POST", "/v1/sweeps/{id}/cancel"},
      {"GET", "/v1/runs/{id}"},
      {"GET", "/v1/runs/{id}/series"},
      {"GET", "/v1/runs/{id}/rdf"},
      {"POST", "/v1/workers/claim"},
      {"POST", "/v1/runs/{id}/heartbeat"},
      {"POST", "/v1/runs/{id}/result"},
      {"POST", "/v1/runs/{id}/fail"},
      {"POST", "/v1/runs/{id}/release"},
  };
  return routes;
}

namespace {

json error_body(const std::string& error, const std::string& field, const std::string& detail) {
  return {{"error", error}, {"field", field}, {"detail", detail}};
}

void send(httplib::Response& res, int status, const json& body) {
  res.status = status;
  // Details may quote what a client sent or a file held, which need not be UTF-8.
  res.set_content(body.dump(-1, ' ', false, json::error_handler_t::replace), "application/json");
}

std::int64_t id_of(const httplib::Request& req) {
  try {
    return std::stoll(req.matches[1].str());
  } catch (const std::exception&) {
    throw NotFound("id", "no such id: " + req.matches[1].str());
  }
}

json body_of(const httplib::Request& req) {
  if (req.body.empty()) throw InputError("", "the request body is empty; a JSON object is expected");
  return parse_json_text(req.body, "", "the body");
}

std::string worker_of(const json& body) {
  if (!body.is_object() || !body.contains("worker") || !body["worker"].is_string() ||
      body["worker"].get<std::string>().empty()) {
    throw InputError("worker", "a non-empty worker name is required");
  }
  return body["worker"].get<std::string>();
}

// Answers and closes the connection after the answer: for a request whose body is not read
// to its end, whose bytes would otherwise be read as the next request. (httplib 0.11 closes a
// connection when a response's content provider fails; this one fails once it has written
// the whole document.)
void send_and_close(httplib::Response& res, int status, const json& body) {
  res.status = status;
  res.set_header("Connection", "close");
  auto text = std::make_shared<std::string>(body.dump(-1, ' ', false, json::error_handler_t::replace));
  res.set_content_provider(text->size(), "application/json",
                           [text](std::size_t offset, std::size_t length, httplib::DataSink& sink) {
                             sink.write(text->data() + offset, length);
                             return false;
                           });
}

json unreadable_body() { return error_body("HTTP 400", "", "the request body could not be read to its end"); }

json too_large(std::size_t limit) {
  return error_body("payload too large", "", "the body exceeds " + std::to_string(limit) + " bytes");
}

// A POST route's body, read through httplib's content reader and kept up to the route's own
// limit: memory stays bounded by the route's limit, not the transport's (the largest of all
// routes'). A longer one is read to its end and dropped: a client that is still sending would
// otherwise meet a closed connection instead of its 413 (Python's http.client does, past a
// few MB). Read this way, a form-encoded body (curl --data's default type) is taken as it is,
// where httplib's own reading stops it at 8 KiB.
httplib::Server::HandlerWithContentReader with_bounded_body(std::size_t limit, httplib::Server::Handler handler) {
  return [limit, handler = std::move(handler)](const httplib::Request& req, httplib::Response& res,
                                               const httplib::ContentReader& read) {
    std::string body;
    bool over = false;
    const bool whole = read([&](const char* data, std::size_t n) {
      if (!over && body.size() + n > limit) {
        over = true;
        std::string().swap(body);
      }
      if (!over) body.append(data, n);
      return true;
    });
    if (whole && over) {
      send(res, 413, too_large(limit));
    } else if (!whole && res.status == 413) {  // past the transport's limit: httplib skipped it
      send_and_close(res, 413, too_large(limit));
    } else if (!whole) {
      send_and_close(res, 400, unreadable_body());
    } else {
      // httplib hands a handler a const Request it owns; the body is ours to fill.
      const_cast<httplib::Request&>(req).body = std::move(body);
      handler(req, res);
    }
  };
}

// A body sent with a method or to a path the API does not have: read to its end and dropped,
// then 404, which the error handler turns into 405 where the path takes other methods.
httplib::Server::HandlerWithContentReader drained_not_found() {
  return [](const httplib::Request&, httplib::Response& res, const httplib::ContentReader& read) {
    if (!read([](const char*, std::size_t) { return true; })) {
      send_and_close(res, 400, unreadable_body());
      return;
    }
    res.status = 404;
  };
}

// Runs a handler and turns the service's exceptions into the API's error documents.
template <class F>
httplib::Server::Handler guarded(const char* what, F&& f) {
  return [what, f = std::forward<F>(f)](const httplib::Request& req, httplib::Response& res) {
    try {
      f(req, res);
    } catch (const NotFound& e) {
      send(res, 404, error_body("not found", e.field(), e.what()));
    } catch (const Conflict& e) {
      send(res, 409, error_body("conflict", e.field(), e.what()));
    } catch (const InputError& e) {
      send(res, 400, error_body(std::string("invalid ") + what, e.field(), e.detail()));
    } catch (const DatabaseError& e) {
      spdlog::error("{} {}: {}", req.method, req.path, e.what());
      send(res, 503, error_body("store unavailable", "", e.what()));
    } catch (const std::exception& e) {
      spdlog::error("{} {}: {}", req.method, req.path, e.what());
      send(res, 500, error_body("internal error", "", e.what()));
    }
  };
}

std::string route_regex(const std::string& path) {
  return std::regex_replace(path, std::regex(R"(\{id\})"), R"((\d+))");
}

}  // namespace

ApiServer::ApiServer(Service& service, HttpOptions options, std::function<json()> health_extra)
    : service_(service),
      options_(std::move(options)),
      health_extra_(std::move(health_extra)),
      server_(std::make_unique<httplib::Server>()),
      started_at_(unix_now()) {
  // The transport takes the largest body any route accepts; POST /v1/sweeps applies its own.
  server_->set_payload_max_length(std::max(options_.max_body_bytes, options_.max_result_bytes));
  server_->set_keep_alive_timeout(2);
  // httplib's default pool is 8 threads (on this many cores): a few large sweeps submitted at
  // once, each waiting for the store's write lock, took them all, and a health check or a
  // worker's heartbeat waited behind them (10 s with 16 submissions of 20 000 runs).
  server_->new_task_queue = [] { return new httplib::ThreadPool(kHttpThreads); };
  install_routes();
}

ApiServer::~ApiServer() { stop(); }

void ApiServer::install_routes() {
  using Handler = std::function<void(const httplib::Request&, httplib::Response&)>;
  std::map<std::string, Handler> handlers;
  const auto on = [&](const std::string& method, const std::string& path, const char* what, auto&& f) {
    handlers[method + " " + path] = guarded(what, std::forward<decltype(f)>(f));
  };

  on("GET", "/v1/health", "request", [this](const httplib::Request&, httplib::Response& res) {
    json doc = {{"status", "ok"},
                {"engine_version", engine_version()},
                {"schema_version", service_.store().schema_version()},
                {"db", service_.store().path()},
                {"uptime_seconds", unix_now() - started_at_},
                {"queue", service_.queue_summary()}};
    if (health_extra_) {
      const json extra = health_extra_();
      for (const auto& item : extra.items()) doc[item.key()] = item.value();
    }
    send(res, 200, doc);
  });
  on("POST", "/v1/sweeps", "sweep", [this](const httplib::Request& req, httplib::Response& res) {
    const json created = service_.submit(body_of(req));
    res.set_header("Location", created["href"].get<std::string>());
    send(res, 201, created);
  });
  on("GET", "/v1/sweeps", "request",
     [this](const httplib::Request&, httplib::Response& res) { send(res, 200, service_.list_sweeps()); });
  on("GET", "/v1/sweeps/{id}", "request", [this](const httplib::Request& req, httplib::Response& res) {
    send(res, 200, service_.sweep_status(id_of(req)));
  });
  on("GET", "/v1/sweeps/{id}/runs", "request", [this](const httplib::Request& req, httplib::Response& res) {
    send(res, 200, service_.sweep_runs(id_of(req)));
  });
  on("GET", "/v1/sweeps/{id}/results", "request", [this](const httplib::Request& req, httplib::Response& res) {
    send(res, 200, service_.sweep_results(id_of(req)));
  });
  on("POST", "/v1/sweeps/{id}/cancel", "request", [this](const httplib::Request& req, httplib::Response& res) {
    send(res, 200, service_.cancel(id_of(req)));
  });
  on("GET", "/v1/runs/{id}", "request", [this](const httplib::Request& req, httplib::Response& res) {
    send(res, 200, service_.run_detail(id_of(req)));
  });
  on("GET", "/v1/runs/{id}/series", "request", [this](const httplib::Request& req, httplib::Response& res) {
    std::optional<int> max_points;
    if (req.has_param("max_points")) {
      const std::string text = req.get_param_value("max_points");
      try {
        std::size_t used = 0;
        const long v = std::stol(text, &used);
        if (used != text.size() || v < 1 || v > 10'000'000) throw std::out_of_range(text);
        max_points = static_cast<int>(v);
      } catch (const std::exception&) {
        throw InputError("max_points", "'" + text + "' is not a whole number from 1 to 10000000");
      }
    }
    send(res, 200, service_.run_series(id_of(req), max_points));
  });
  on("GET", "/v1/runs/{id}/rdf", "request", [this](const httplib::Request& req, httplib::Response& res) {
    send(res, 200, service_.run_rdf(id_of(req)));
  });

  // ---- worker endpoints (design.md §7): remote workers never touch the database.
  on("POST", "/v1/workers/claim", "claim", [this](const httplib::Request& req, httplib::Response& res) {
    const json body = body_of(req);
    const std::string worker = worker_of(body);
    if (worker.rfind("local-", 0) == 0) throw InputError("worker", "names starting with 'local-' belong to the server");
    const std::string host = body.contains("host") && body["host"].is_string() ? body["host"].get<std::string>() : "";
    const auto claimed = service_.claim(worker, host);
    if (!claimed) {
      res.status = 204;
      return;
    }
    send(res, 200,
         {{"run_id", claimed->run_id},
          {"sweep_id", claimed->sweep_id},
          {"seed", claimed->seed},
          {"attempt", claimed->attempt},
          {"scene", json::parse(claimed->scene_json)},
          {"lease_seconds", service_.lease_seconds()},
          {"lease_expires_at", claimed->lease_expires_at}});
  });
  on("POST", "/v1/runs/{id}/heartbeat", "heartbeat", [this](const httplib::Request& req, httplib::Response& res) {
    const json body = body_of(req);
    const std::string worker = worker_of(body);
    std::optional<double> progress;
    if (body.contains("progress") && body["progress"].is_number()) progress = body["progress"].get<double>();
    std::optional<double> eta;
    if (body.contains("eta_seconds") && body["eta_seconds"].is_number()) eta = body["eta_seconds"].get<double>();
    const auto outcome = service_.heartbeat(id_of(req), worker, progress, eta);
    if (outcome == HeartbeatOutcome::NotFound) throw NotFound("id", "no run " + req.matches[1].str());
    const bool go_on = outcome == HeartbeatOutcome::Continue;
    send(res, 200,
         {{"continue", go_on},
          {"lease_seconds", service_.lease_seconds()},
          {"reason", go_on ? "" : "the run is no longer leased to this worker (cancelled, expired or finished)"}});
  });
  on("POST", "/v1/runs/{id}/result", "result", [this](const httplib::Request& req, httplib::Response& res) {
    const json body = body_of(req);
    const std::string worker = worker_of(body);
    if (!body.contains("result")) throw InputError("result", "is required");
    const StoredResult result = stored_result_from_wire(body["result"]);
    const auto outcome = service_.complete(id_of(req), worker, result);
    const char* names[] = {"stored", "already_done", "discarded", "not_found"};
    if (outcome == CompleteOutcome::NotFound) throw NotFound("id", "no run " + req.matches[1].str());
    send(res, 200, {{"outcome", names[static_cast<int>(outcome)]}, {"stored", outcome == CompleteOutcome::Stored}});
  });
  on("POST", "/v1/runs/{id}/fail", "failure report", [this](const httplib::Request& req, httplib::Response& res) {
    const json body = body_of(req);
    const std::string worker = worker_of(body);
    if (!body.contains("error") || !body["error"].is_string()) throw InputError("error", "a string is required");
    const bool retryable = body.contains("retryable") && body["retryable"].is_boolean() && body["retryable"].get<bool>();
    const auto outcome = service_.fail(id_of(req), worker, body["error"].get<std::string>(), retryable);
    const char* names[] = {"requeued", "failed", "ignored", "not_found"};
    if (outcome == FailOutcome::NotFound) throw NotFound("id", "no run " + req.matches[1].str());
    send(res, 200, {{"outcome", names[static_cast<int>(outcome)]}});
  });
  on("POST", "/v1/runs/{id}/release", "release", [this](const httplib::Request& req, httplib::Response& res) {
    const json body = body_of(req);
    const std::string worker = worker_of(body);
    send(res, 200, {{"released", service_.release(id_of(req), worker)}});
  });

  for (const auto& route : api_routes()) {
    auto it = handlers.find(route.method + " " + route.path);
    if (it == handlers.end()) throw std::logic_error("no handler for " + route.method + " " + route.path);
    const std::string pattern = route_regex(route.path);
    const std::regex compiled(pattern);
    route_methods_.emplace_back(compiled, route.method);
    if (route.method == "GET") {
      server_->Get(pattern, it->second);
    } else {
      const std::size_t limit = route.path == "/v1/runs/{id}/result" ? options_.max_result_bytes : options_.max_body_bytes;
      server_->Post(pattern, with_bounded_body(limit, it->second));
      post_limits_.emplace_back(compiled, limit);
      bodiless_posts_.emplace_back(compiled, it->second);
    }
    handlers.erase(it);
  }
  // After the routes: httplib takes the first pattern that matches.
  server_->Post(".*", drained_not_found());
  server_->Put(".*", drained_not_found());
  server_->Patch(".*", drained_not_found());
  server_->Delete(".*", drained_not_found());
  // A client that asks before sending (curl does for bodies over 1 MiB) is told 413 at once,
  // and the connection closed (it may send the body all the same).
  server_->set_expect_100_continue_handler([this](const httplib::Request& req, httplib::Response& res) {
    if (req.method != "POST" || !req.has_header("Content-Length")) return 100;
    for (const auto& [pattern, limit] : post_limits_) {
      if (!std::regex_match(req.path, pattern)) continue;
      if (std::strtoull(req.get_header_value("Content-Length").c_str(), nullptr, 10) <= limit) return 100;
      send_and_close(res, 413, too_large(limit));
      // httplib writes this answer without the length of its body.
      res.set_header("Content-Length", std::to_string(res.content_length_));
      return 413;
    }
    return 100;
  });
  if (!handlers.empty()) throw std::logic_error("handler without a route: " + handlers.begin()->first);

  // A request with neither Content-Length nor Transfer-Encoding has an empty body (RFC 9112
  // §6.3), as `curl -X POST URL` sends it; httplib 0.11 answers such a POST with a bare 400
  // before any route sees it. The pre-routing handler runs before that, so those POSTs are
  // dispatched here, with the empty body.
  // The same for PUT and PATCH, which no route takes: their 404 (the error handler's) rather
  // than that 400.
  server_->set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
    // httplib answers a (well-formed) Range header by cutting the body it is given, with
    // status 200: a document cut short. Every answer here is whole (the series have max_points).
    const_cast<httplib::Request&>(req).ranges.clear();
    // A body that will not be read to its end is refused here, and the connection closed after
    // the answer: its bytes would be read as the next request. httplib reads none for GET,
    // HEAD, OPTIONS and the like, nor for a DELETE without a length; it takes a malformed
    // length for 0; it cannot undo a Content-Encoding (built without zlib); it reads
    // multipart bodies part by part, and stops at one it cannot parse.
    const bool has_length = req.has_header("Content-Length"), chunked = req.has_header("Transfer-Encoding");
    const std::string length = req.get_header_value("Content-Length");
    if (has_length && (req.get_header_value_count("Content-Length") != 1 || length.empty() ||
                       length.find_first_not_of("0123456789") != std::string::npos || length.size() > 18)) {
      send_and_close(res, 400, error_body("HTTP 400", "Content-Length", "'" + length + "' is not a body length"));
      return httplib::Server::HandlerResponse::Handled;
    }
    const bool has_body = chunked || (has_length && std::stoull(length) > 0);
    const bool reads_a_body =
        req.method == "POST" || req.method == "PUT" || req.method == "PATCH" || (req.method == "DELETE" && has_length);
    if (has_body) {
      std::optional<std::pair<int, json>> refusal;
      const std::string encoding = req.get_header_value("Content-Encoding");
      if (!reads_a_body) {
        refusal = {400, error_body("HTTP 400", "", "a " + req.method + " request takes no body here; send it without one")};
      } else if (!encoding.empty() && encoding != "identity") {
        refusal = {415, error_body("unsupported media type", "Content-Encoding",
                                   "'" + encoding + "' is not taken; send the body as it is")};
      } else if (req.is_multipart_form_data()) {
        refusal = {400, error_body("invalid request", "", "multipart form data is not taken; send the JSON document as the body")};
      }
      if (refusal) {
        send_and_close(res, refusal->first, refusal->second);
        return httplib::Server::HandlerResponse::Handled;
      }
    }
    if (!reads_a_body || has_length || chunked) return httplib::Server::HandlerResponse::Unhandled;
    if (req.method == "POST") {
      httplib::Request bodiless = req;
      for (const auto& [pattern, handler] : bodiless_posts_) {
        if (std::regex_match(bodiless.path, bodiless.matches, pattern)) {
          handler(bodiless, res);
          return httplib::Server::HandlerResponse::Handled;
        }
      }
    }
    res.status = 404;
    return httplib::Server::HandlerResponse::Handled;
  });

  // Statuses httplib sets itself (unknown route, body too large) get the API's error shape.
  const httplib::Server::HandlerWithResponse error_handler = [this](const httplib::Request& req,
                                                                     httplib::Response& res) {
    if (!res.body.empty() || res.content_provider_) return httplib::Server::HandlerResponse::Unhandled;
    if (res.status == 413) {
      send(res, 413, too_large(std::max(options_.max_body_bytes, options_.max_result_bytes)));
    } else if (res.status == 404) {
      // A path the API has, asked with another method: 405 with the methods it takes.
      std::string allowed;
      for (const auto& [pattern, method] : route_methods_)
        if (std::regex_match(req.path, pattern) && allowed.find(method) == std::string::npos)
          allowed += (allowed.empty() ? "" : ", ") + method;
      if (!allowed.empty()) {
        send(res, 405, error_body("method not allowed", "method", req.path + " takes " + allowed + ", not " + req.method));
        res.set_header("Allow", allowed);
      } else {
        send(res, 404, error_body("not found", "path", "no route " + req.method + " " + req.path));
      }
    } else {
      send(res, res.status,
           error_body("HTTP " + std::to_string(res.status), "",
                      res.status == 400   ? "the request could not be read (its request line, headers or body)"
                      : res.status == 416 ? "the Range header could not be read; every answer is whole: send the "
                                            "request without one"
                                          : ""));
    }
    return httplib::Server::HandlerResponse::Handled;
  };
  server_->set_error_handler(error_handler);
  server_->set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
    std::string what = "unknown exception";
    try {
      if (ep) std::rethrow_exception(ep);
    } catch (const std::exception& e) {
      what = e.what();
    } catch (...) {
    }
    send(res, 500, error_body("internal error", "", what));
  });
}

namespace {

std::string cannot_listen(const HttpOptions& options) {
  return "cannot listen on " + options.host + ":" + std::to_string(options.port) +
         " (in use, or not an address of this machine)";
}

}  // namespace

void ApiServer::check_address(const HttpOptions& options) {
  if (options.port == 0) return;
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  if (::getaddrinfo(options.host.c_str(), std::to_string(options.port).c_str(), &hints, &found) != 0 || !found)
    throw std::runtime_error(cannot_listen(options));
  bool bound = false;
  for (addrinfo* a = found; a && !bound; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype, a->ai_protocol);
    if (fd < 0) continue;
    int yes = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);  // as bind() sets it
    bound = ::bind(fd, a->ai_addr, a->ai_addrlen) == 0 && ::listen(fd, 1) == 0;
    ::close(fd);
  }
  ::freeaddrinfo(found);
  if (!bound) throw std::runtime_error(cannot_listen(options));
}

int ApiServer::bind() {
  // httplib's default sets SO_REUSEPORT, with which a second server binds the same port and
  // the kernel splits the connections between the two. SO_REUSEADDR alone still lets a
  // restarted server bind at once past the old connections' TIME_WAIT.
  server_->set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  if (options_.port == 0) {
    port_ = server_->bind_to_any_port(options_.host);
    if (port_ < 0) throw std::runtime_error("cannot bind " + options_.host + " to any port");
  } else {
    if (!server_->bind_to_port(options_.host, options_.port)) throw std::runtime_error(cannot_listen(options_));
    port_ = options_.port;
  }
  return port_;
}

void ApiServer::listen() { server_->listen_after_bind(); }

bool ApiServer::running() const { return server_ && server_->is_running(); }

void ApiServer::stop() {
  if (server_) server_->stop();
}

}  // namespace granpack::service
