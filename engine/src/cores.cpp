#include "granpack/cores.hpp"

#include <algorithm>
#include <charconv>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>
#if defined(__linux__)
#include <sched.h>
#endif

namespace granpack {

namespace {

std::string_view trimmed(std::string_view s) {
  const auto blank = [](char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; };
  while (!s.empty() && blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && blank(s.back())) s.remove_suffix(1);
  return s;
}

// The whole of `s` as an integer, or nothing.
std::optional<long long> whole_integer(std::string_view s) {
  s = trimmed(s);
  long long value = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  if (ec != std::errc() || end != s.data() + s.size() || s.empty()) return std::nullopt;
  return value;
}

std::optional<std::string> file_text(const std::filesystem::path& p) {
  std::ifstream in(p);
  if (!in) return std::nullopt;
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return std::nullopt;
  return text.str();
}

std::optional<int> tighter(std::optional<int> a, std::optional<int> b) {
  if (!a) return b;
  if (!b) return a;
  return std::min(*a, *b);
}

// `dir` and each folder above it up to `top`, the quota read by `read` at each.
template <class Read>
std::optional<int> tightest_up_to(const std::filesystem::path& top, std::filesystem::path dir, Read read) {
  std::optional<int> best;
  for (;;) {
    best = tighter(best, read(dir));
    if (dir == top || !dir.has_relative_path() || dir.parent_path() == dir) break;
    const std::filesystem::path up = dir.parent_path();
    if (up.native().size() < top.native().size()) break;
    dir = up;
  }
  return best;
}

// "/a/b" of a /proc/self/cgroup line, joined under `base` (a leading / would replace it).
std::filesystem::path under(const std::filesystem::path& base, std::string_view cgroup_path) {
  while (!cgroup_path.empty() && cgroup_path.front() == '/') cgroup_path.remove_prefix(1);
  return cgroup_path.empty() ? base : base / std::filesystem::path(std::string(cgroup_path)).lexically_normal();
}

}  // namespace

int quota_cores(long long quota, long long period) {
  if (quota <= 0 || period <= 0) return 1;
  return static_cast<int>(std::max<long long>(1, (quota + period - 1) / period));
}

std::optional<int> cores_of_cpu_max(std::string_view text) {
  text = trimmed(text);
  const std::size_t gap = text.find(' ');
  if (gap == std::string_view::npos) return std::nullopt;
  const std::string_view quota = text.substr(0, gap);
  if (quota == "max") return std::nullopt;
  const auto q = whole_integer(quota), p = whole_integer(text.substr(gap + 1));
  if (!q || !p || *q <= 0 || *p <= 0) return std::nullopt;
  return quota_cores(*q, *p);
}

std::optional<int> cores_of_cfs_quota(std::string_view quota, std::string_view period) {
  const auto q = whole_integer(quota), p = whole_integer(period);
  if (!q || !p || *q <= 0 || *p <= 0) return std::nullopt;  // -1: no quota
  return quota_cores(*q, *p);
}

std::optional<int> cgroup_quota_cores(const std::filesystem::path& root, std::string_view proc_self_cgroup) {
  std::optional<int> best;
  std::istringstream lines{std::string(proc_self_cgroup)};
  std::string line;
  while (std::getline(lines, line)) {
    // hierarchy-ID:controllers:path; v2's line is "0::path".
    const std::size_t a = line.find(':'), b = a == std::string::npos ? a : line.find(':', a + 1);
    if (b == std::string::npos) continue;
    const std::string_view controllers = std::string_view(line).substr(a + 1, b - a - 1);
    const std::string_view path = std::string_view(line).substr(b + 1);
    if (line.compare(0, a, "0") == 0 && controllers.empty()) {
      best = tighter(best, tightest_up_to(root, under(root, path), [](const std::filesystem::path& d) {
                       const auto text = file_text(d / "cpu.max");
                       return text ? cores_of_cpu_max(*text) : std::nullopt;
                     }));
      continue;
    }
    bool has_cpu = false;
    std::string_view rest = controllers;
    while (!rest.empty()) {
      const std::size_t comma = rest.find(',');
      has_cpu = has_cpu || rest.substr(0, comma) == "cpu";
      rest = comma == std::string_view::npos ? std::string_view() : rest.substr(comma + 1);
    }
    if (!has_cpu) continue;
    for (const char* mount : {"cpu", "cpu,cpuacct", "cpuacct,cpu"}) {
      const std::filesystem::path top = root / mount;
      best = tighter(best, tightest_up_to(top, under(top, path), [](const std::filesystem::path& d) {
                       const auto q = file_text(d / "cpu.cfs_quota_us"), p = file_text(d / "cpu.cfs_period_us");
                       return q && p ? cores_of_cfs_quota(*q, *p) : std::nullopt;
                     }));
    }
  }
  return best;
}

int usable_cores() {
  int cores = 0;
#if defined(__linux__)
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) == 0) cores = CPU_COUNT(&set);
#endif
  if (cores <= 0) cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
#if defined(__linux__)
  if (const auto self = file_text("/proc/self/cgroup"))
    if (const auto quota = cgroup_quota_cores("/sys/fs/cgroup", *self)) cores = std::min(cores, *quota);
#endif
  return cores;
}

}  // namespace granpack
