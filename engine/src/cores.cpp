#include "granpack/cores.hpp"

#include <algorithm>
#include <charconv>
#include <climits>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>
#if defined(__linux__)
#include <sched.h>
#include <unistd.h>
#endif

namespace granpack {

namespace {

namespace fs = std::filesystem;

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
  if (s.empty() || ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return value;
}

std::optional<std::string> file_text(const fs::path& p) {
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

std::vector<std::string_view> split(std::string_view s, char by) {
  std::vector<std::string_view> parts;
  for (;;) {
    const std::size_t at = s.find(by);
    parts.push_back(s.substr(0, at));
    if (at == std::string_view::npos) return parts;
    s.remove_prefix(at + 1);
  }
}

// mountinfo writes a space, tab, newline or backslash in a path as \ and three octal digits.
std::string unescaped(std::string_view s) {
  std::string out;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const auto octal = [&](std::size_t at, char top) { return s[at] >= '0' && s[at] <= top; };
    if (s[k] == '\\' && k + 3 < s.size() && octal(k + 1, '3') && octal(k + 2, '7') && octal(k + 3, '7')) {
      out += static_cast<char>((s[k + 1] - '0') * 64 + (s[k + 2] - '0') * 8 + (s[k + 3] - '0'));
      k += 3;
    } else {
      out += s[k];
    }
  }
  return out;
}

struct CgroupMount {
  bool v2 = false;
  std::string root;  // the hierarchy's cgroup shown at the mount point
  fs::path point;
};

std::vector<CgroupMount> cpu_cgroup_mounts(std::string_view mountinfo) {
  std::vector<CgroupMount> mounts;
  for (std::string_view line : split(mountinfo, '\n')) {
    // ID parent major:minor root point options [optional fields] - type source super-options
    const std::vector<std::string_view> f = split(trimmed(line), ' ');
    const auto dash = std::find(f.begin(), f.end(), "-");
    if (f.size() < 5 || dash == f.end() || f.end() - dash < 2) continue;
    const std::string_view type = dash[1];
    CgroupMount m;
    if (type == "cgroup2") {
      m.v2 = true;
    } else if (type == "cgroup") {
      if (f.end() - dash < 4) continue;
      const std::vector<std::string_view> options = split(dash[3], ',');
      if (std::find(options.begin(), options.end(), "cpu") == options.end()) continue;
    } else {
      continue;
    }
    m.root = unescaped(f[3]);
    m.point = fs::path(unescaped(f[4]));
    mounts.push_back(std::move(m));
  }
  return mounts;
}

// The folder of cgroup `path` under a mount whose root is `root`, relative to the mount
// point: nothing when `path` is not `root` or below it (a cgroup outside the namespace shows
// as /../…), or names `..` itself.
std::optional<fs::path> below_root(const std::string& root, std::string_view path) {
  const std::vector<std::string_view> parts = split(path, '/');
  if (std::find(parts.begin(), parts.end(), "..") != parts.end()) return std::nullopt;
  std::string_view rest = path;
  if (root != "/") {
    if (rest.substr(0, root.size()) != root) return std::nullopt;
    rest.remove_prefix(root.size());
    if (!rest.empty() && rest.front() != '/') return std::nullopt;  // /docker/abc is not below /docker/a
  }
  while (!rest.empty() && rest.front() == '/') rest.remove_prefix(1);
  return fs::path(std::string(rest));
}

// The tightest quota `read` finds in `point / relative` and each folder above it up to `point`.
template <class Read>
std::optional<int> tightest_up_to_mount(const fs::path& point, fs::path relative, Read read) {
  std::optional<int> best;
  for (;;) {
    best = tighter(best, read(relative.empty() ? point : point / relative));
    if (relative.empty()) return best;
    relative = relative.parent_path();
  }
}

std::optional<int> cpu_max_in(const fs::path& dir) {
  const auto text = file_text(dir / "cpu.max");
  return text ? cores_of_cpu_max(*text) : std::nullopt;
}

std::optional<int> cfs_quota_in(const fs::path& dir) {
  const auto quota = file_text(dir / "cpu.cfs_quota_us"), period = file_text(dir / "cpu.cfs_period_us");
  return quota && period ? cores_of_cfs_quota(*quota, *period) : std::nullopt;
}

}  // namespace

int quota_cores(long long quota, long long period) {
  if (quota <= 0 || period <= 0) return 1;
  const long long whole = quota / period + (quota % period != 0 ? 1 : 0);
  return static_cast<int>(std::clamp<long long>(whole, 1, INT_MAX));
}

std::optional<int> cores_of_cpu_max(std::string_view text) {
  const std::vector<std::string_view> f = split(trimmed(text), ' ');
  if (f.size() != 2 || f[0] == "max") return std::nullopt;
  const auto q = whole_integer(f[0]), p = whole_integer(f[1]);
  if (!q || !p || *q <= 0 || *p <= 0) return std::nullopt;
  return quota_cores(*q, *p);
}

std::optional<int> cores_of_cfs_quota(std::string_view quota, std::string_view period) {
  const auto q = whole_integer(quota), p = whole_integer(period);
  if (!q || !p || *q <= 0 || *p <= 0) return std::nullopt;  // -1: no quota
  return quota_cores(*q, *p);
}

std::optional<int> cgroup_quota_cores(std::string_view mountinfo, std::string_view proc_self_cgroup) {
  const std::vector<CgroupMount> mounts = cpu_cgroup_mounts(mountinfo);
  std::optional<int> best;
  for (std::string_view line : split(proc_self_cgroup, '\n')) {
    // hierarchy-ID:controllers:path; v2's is "0::path".
    const std::size_t a = line.find(':'), b = a == std::string_view::npos ? a : line.find(':', a + 1);
    if (b == std::string_view::npos) continue;
    const std::string_view id = line.substr(0, a), controllers = line.substr(a + 1, b - a - 1);
    const std::string_view path = trimmed(line.substr(b + 1));
    const bool v2 = id == "0" && controllers.empty();
    if (!v2) {
      const std::vector<std::string_view> names = split(controllers, ',');
      if (std::find(names.begin(), names.end(), "cpu") == names.end()) continue;
    }
    for (const CgroupMount& m : mounts) {
      if (m.v2 != v2) continue;
      const std::optional<fs::path> relative = below_root(m.root, path);
      if (!relative) continue;
      best = tighter(best, v2 ? tightest_up_to_mount(m.point, *relative, cpu_max_in)
                              : tightest_up_to_mount(m.point, *relative, cfs_quota_in));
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
  const auto mountinfo = file_text("/proc/self/mountinfo"), self = file_text("/proc/self/cgroup");
  if (mountinfo && self)
    if (const auto quota = cgroup_quota_cores(*mountinfo, *self); quota && *quota >= 1) cores = std::min(cores, *quota);
#endif
  return cores;
}

std::size_t usable_cache_bytes(long long reported) {
  if (reported <= 0) return kUnlistedCacheCap;
  return std::min(static_cast<std::size_t>(reported), kUnlistedCacheCap);
}

std::size_t last_level_cache_bytes() {
  std::size_t best = 0;
  for (int index = 0; index < 8; ++index) {
    const std::string dir = "/sys/devices/system/cpu/cpu0/cache/index" + std::to_string(index);
    int level = 0;
    if (!(std::ifstream(dir + "/level") >> level) || level < 3) continue;
    std::ifstream in(dir + "/size");
    std::size_t value = 0;
    char unit = 0;
    if (!(in >> value)) continue;
    in >> unit;
    const std::size_t scale = unit == 'K' ? std::size_t{1} << 10 : unit == 'M' ? std::size_t{1} << 20 : 1;
    best = std::max(best, value * scale);
  }
  if (best > 0) return best;
  long long reported = 0;
#if defined(_SC_LEVEL3_CACHE_SIZE) && defined(_SC_LEVEL2_CACHE_SIZE)
  reported = sysconf(_SC_LEVEL3_CACHE_SIZE);
  if (reported <= 0) reported = sysconf(_SC_LEVEL2_CACHE_SIZE);
#endif
  return usable_cache_bytes(reported);
}

}  // namespace granpack
