// The CPUs a process can keep busy: its affinity mask, narrowed by a cgroup CPU quota. The
// quota is read from cgroup trees built here, for v2 and v1, as a container or a systemd
// slice would set them.
#include <sched.h>
#include <sys/wait.h>
#include <unistd.h>

#include <climits>
#include <fstream>

#include <gtest/gtest.h>

#include "granpack/cores.hpp"
#include "service_test_support.hpp"

namespace granpack {
namespace {

using service::testing::TempDir;

void write(const std::filesystem::path& p, const std::string& text) {
  std::filesystem::create_directories(p.parent_path());
  std::ofstream(p) << text;
}

// A cgroup v1 folder's quota (µs, -1: none) over a period of 100 ms.
void write_cfs(const std::filesystem::path& dir, long long quota) {
  write(dir / "cpu.cfs_quota_us", std::to_string(quota) + "\n");
  write(dir / "cpu.cfs_period_us", "100000\n");
}

TEST(Cores, AQuotaRoundsUpToWholeCpus) {
  EXPECT_EQ(quota_cores(200000, 100000), 2);
  EXPECT_EQ(quota_cores(150000, 100000), 2);  // --cpus 1.5
  EXPECT_EQ(quota_cores(100001, 100000), 2);
  EXPECT_EQ(quota_cores(50000, 100000), 1);  // half a CPU still runs one thread
  EXPECT_EQ(quota_cores(1000, 1000000), 1);
}

TEST(Cores, CpuMaxTextGivesTheQuotaOrNothing) {
  EXPECT_EQ(cores_of_cpu_max("400000 100000\n"), 4);
  EXPECT_EQ(cores_of_cpu_max("250000 100000"), 3);
  EXPECT_EQ(cores_of_cpu_max("max 100000\n"), std::nullopt);
  for (const char* bad : {"", "\n", "100000", "x 100000", "100000 0", "-1 100000", "1e5 100000", "200000 100000x"})
    EXPECT_EQ(cores_of_cpu_max(bad), std::nullopt) << "'" << bad << "'";
  EXPECT_EQ(cores_of_cfs_quota("300000\n", "100000\n"), 3);
  EXPECT_EQ(cores_of_cfs_quota("-1\n", "100000\n"), std::nullopt);
  EXPECT_EQ(cores_of_cfs_quota("", "100000"), std::nullopt);
}

// A mountinfo line for a cgroup hierarchy mounted at `point` showing cgroup `root` there.
std::string mount_line(const std::filesystem::path& point, const std::string& root, bool v2,
                       const std::string& options = "cpu,cpuacct") {
  std::string escaped;
  for (char c : point.string()) escaped += c == ' ' ? std::string("\\040") : std::string(1, c);
  return "41 36 0:36 " + root + " " + escaped + " rw,nosuid,nodev,noexec,relatime shared:7 - " +
         (v2 ? "cgroup2 cgroup2 rw,nsdelegate" : "cgroup cgroup rw," + options) + "\n";
}

const std::string kOtherMounts = "26 32 0:24 / /proc rw,relatime - proc proc rw\n"
                                 "36 27 0:32 / /sys/fs/cgroup rw,relatime - tmpfs tmpfs rw,mode=755\n";

// cgroup v2: the process's own cgroup and every one above it may set a quota; the tightest
// counts. A container with its own cgroup namespace sees its cgroup as "/".
TEST(Cores, V2TakesTheTightestQuotaOnThePath) {
  TempDir d("cores-v2");
  const auto root = d.path() / "cgroup";
  const std::string mounts = kOtherMounts + mount_line(root, "/", true);
  write(root / "cpu.max", "max 100000\n");
  write(root / "batch.slice" / "cpu.max", "300000 100000\n");
  write(root / "batch.slice" / "job-7" / "cpu.max", "max 100000\n");
  write(root / "batch.slice" / "job-7" / "task" / "cpu.max", "max 100000\n");
  write(root / "other" / "cpu.max", "100000 100000\n");  // not on the path
  EXPECT_EQ(cgroup_quota_cores(mounts, "0::/batch.slice/job-7/task\n"), 3);
  write(root / "batch.slice" / "job-7" / "cpu.max", "150000 100000\n");
  EXPECT_EQ(cgroup_quota_cores(mounts, "0::/batch.slice/job-7/task\n"), 2);
  EXPECT_EQ(cgroup_quota_cores(mounts, "0::/\n"), std::nullopt);
  write(root / "cpu.max", "100000 100000\n");
  EXPECT_EQ(cgroup_quota_cores(mounts, "0::/\n"), 1);
  // The same hierarchy on a mount point with a space in it.
  const auto spaced = d.path() / "my cgroup";
  write(spaced / "a" / "cpu.max", "200000 100000\n");
  EXPECT_EQ(cgroup_quota_cores(kOtherMounts + mount_line(spaced, "/", true), "0::/a\n"), 2);
}

TEST(Cores, NoQuotaFileOrALostPathGivesNothing) {
  TempDir d("cores-none");
  const auto root = d.path() / "cgroup";
  const std::string mounts = mount_line(root, "/", true);
  EXPECT_EQ(cgroup_quota_cores(mounts, "0::/a/b\n"), std::nullopt);
  EXPECT_EQ(cgroup_quota_cores(mounts, ""), std::nullopt);
  EXPECT_EQ(cgroup_quota_cores(mounts, "garbage\n"), std::nullopt);
  EXPECT_EQ(cgroup_quota_cores("", "0::/a\n"), std::nullopt);  // no cgroup mounted
  write(root / "a" / "cpu.max", "200000 100000\n");
  EXPECT_EQ(cgroup_quota_cores(mounts, "0::/a/gone\n"), 2);  // the cgroup's folder is not there, its parent is
  // Outside the cgroup namespace the path climbs out of the mount's root: nothing is known of
  // that cgroup, and the folders above the mount point are not cgroups at all.
  write(root.parent_path() / "cpu.max", "100000 100000\n");
  write(root / "x" / "cpu.max", "100000 100000\n");
  EXPECT_EQ(cgroup_quota_cores(mounts, "0::/../x\n"), std::nullopt);
  EXPECT_EQ(cgroup_quota_cores(mounts, "0::/a/../x\n"), std::nullopt);
}

// cgroup v1: the hierarchy with the cpu controller, under whatever name it is mounted.
TEST(Cores, V1ReadsTheCpuControllersQuota) {
  TempDir d("cores-v1");
  const auto cpu = d.path() / "cpu,cpuacct";
  write_cfs(cpu, -1);
  write_cfs(cpu / "docker", 400000);
  write_cfs(cpu / "docker" / "abc", -1);
  const std::string self = "12:memory:/docker/abc\n4:cpu,cpuacct:/docker/abc\n1:name=systemd:/docker/abc\n";
  for (const char* options : {"cpu,cpuacct", "cpuacct,cpu", "cpu", "cpu,cpuacct,cpuset"})
    EXPECT_EQ(cgroup_quota_cores(kOtherMounts + mount_line(cpu, "/", false, options), self), 4) << options;
  const std::string mounts = kOtherMounts + mount_line(cpu, "/", false);
  EXPECT_EQ(cgroup_quota_cores(mounts, "12:memory:/docker/abc\n"), std::nullopt);  // no cpu line
  EXPECT_EQ(cgroup_quota_cores(kOtherMounts + mount_line(cpu, "/", false, "cpuacct"), self), std::nullopt);
  EXPECT_EQ(cgroup_quota_cores(kOtherMounts + mount_line(cpu, "/", true), self), std::nullopt);  // v1 line, v2 mount
  write_cfs(cpu / "docker" / "abc", 150000);
  EXPECT_EQ(cgroup_quota_cores(mounts, self), 2);
}

// Docker on cgroup v1 without a cgroup namespace: the container sees its own cgroup mounted
// at /sys/fs/cgroup/cpu (the mount's root is /docker/abc) while /proc/self/cgroup names the
// host's path, which may go further down.
TEST(Cores, AMountOfACgroupBelowTheRootIsFollowedDown) {
  TempDir d("cores-docker");
  const auto point = d.path() / "cpu";
  write_cfs(point, 400000);
  write_cfs(point / "sub", 100000);
  const std::string mounts = kOtherMounts + mount_line(point, "/docker/abc", false);
  EXPECT_EQ(cgroup_quota_cores(mounts, "3:cpu,cpuacct:/docker/abc\n"), 4);
  EXPECT_EQ(cgroup_quota_cores(mounts, "3:cpu,cpuacct:/docker/abc/sub\n"), 1);
  EXPECT_EQ(cgroup_quota_cores(mounts, "3:cpu,cpuacct:/docker/abcd\n"), std::nullopt);  // not below /docker/abc
  EXPECT_EQ(cgroup_quota_cores(mounts, "3:cpu,cpuacct:/other\n"), std::nullopt);
}

// A hybrid host: v1 hierarchies and the v2 one at /sys/fs/cgroup/unified.
TEST(Cores, AHybridHostsV2MountIsReadWhereItIs) {
  TempDir d("cores-hybrid");
  const auto unified = d.path() / "unified";
  write(unified / "x" / "cpu.max", "100000 100000\n");
  const std::string mounts = kOtherMounts + mount_line(d.path() / "cpu", "/", false) + mount_line(unified, "/", true);
  EXPECT_EQ(cgroup_quota_cores(mounts, "1:cpu:/\n0::/x\n"), 1);
}

// Quotas the kernel takes, up to ~1.8e13 µs on a 1 ms period, are far more CPUs than an int.
TEST(Cores, AHugeQuotaIsManyCpusNeverNoneOrNegative) {
  EXPECT_EQ(quota_cores(3'000'000'000'000, 1000), INT_MAX);
  EXPECT_EQ(quota_cores(LLONG_MAX, 100000), INT_MAX);
  EXPECT_EQ(quota_cores(LLONG_MAX, LLONG_MAX), 1);
  EXPECT_EQ(cores_of_cpu_max("4294967296000 1000"), INT_MAX);
  EXPECT_EQ(cores_of_cpu_max("99999999999999999999 100000"), std::nullopt);  // not a 64-bit number
}

TEST(Cores, UsableCoresAreAtMostTheAffinityMask) {
  cpu_set_t all;
  ASSERT_EQ(sched_getaffinity(0, sizeof all, &all), 0);
  const int cores = usable_cores();
  EXPECT_GE(cores, 1);
  EXPECT_LE(cores, CPU_COUNT(&all));
}

// The whole path on this machine's own cgroups, where it may make one (root, cgroup v1's cpu
// controller at /sys/fs/cgroup/cpu): a child process moves itself into a cgroup of one CPU's
// quota and counts its cores there.
TEST(Cores, AProcessInACgroupWithAQuotaCountsTheQuota) {
  const std::filesystem::path cpu = "/sys/fs/cgroup/cpu";
  if (::geteuid() != 0 || !std::filesystem::exists(cpu / "cpu.cfs_quota_us"))
    GTEST_SKIP() << "needs root and cgroup v1's cpu controller at " << cpu;
  cpu_set_t all;
  ASSERT_EQ(sched_getaffinity(0, sizeof all, &all), 0);
  if (CPU_COUNT(&all) < 2 || usable_cores() < 2) GTEST_SKIP() << "one usable CPU: a quota of one changes nothing";
  const std::filesystem::path group = cpu / ("granpack-test-" + std::to_string(::getpid()));
  std::error_code ec;
  if (!std::filesystem::create_directory(group, ec)) GTEST_SKIP() << "cannot make " << group << ": " << ec.message();
  std::ofstream(group / "cpu.cfs_period_us") << 100000;
  std::ofstream(group / "cpu.cfs_quota_us") << 100000;
  std::string quota;
  std::ifstream(group / "cpu.cfs_quota_us") >> quota;
  constexpr int kNotMoved = 200;  // the child could not join the cgroup (a container's limits)
  const pid_t child = quota == "100000" ? ::fork() : -1;
  if (child == 0) {
    std::ofstream(group / "cgroup.procs") << ::getpid();
    std::ifstream self("/proc/self/cgroup");
    const std::string text((std::istreambuf_iterator<char>(self)), std::istreambuf_iterator<char>());
    if (text.find(group.filename().string()) == std::string::npos) ::_exit(kNotMoved);
    ::_exit(std::min(usable_cores(), 100));
  }
  int status = 0;
  const bool waited = child > 0 && ::waitpid(child, &status, 0) == child;
  std::filesystem::remove(group, ec);  // empty again once the child has exited
  if (child < 0) GTEST_SKIP() << "the quota did not take: '" << quota << "'";
  ASSERT_TRUE(waited);
  ASSERT_TRUE(WIFEXITED(status));
  if (WEXITSTATUS(status) == kNotMoved) GTEST_SKIP() << "a process cannot join " << group << " here";
  EXPECT_EQ(WEXITSTATUS(status), 1);
  EXPECT_GE(usable_cores(), 2) << "this process was not in the cgroup";
}

TEST(Cores, AnUnlistedCacheIsAtMostTheCap) {
  // The C library's figure when the kernel lists no cache: what it says up to the cap (a
  // hypervisor's CPUID may give the socket's 508 MiB), the cap where it says nothing.
  EXPECT_EQ(usable_cache_bytes(1LL << 20), std::size_t{1} << 20);
  EXPECT_EQ(usable_cache_bytes(static_cast<long long>(kUnlistedCacheCap)), kUnlistedCacheCap);
  EXPECT_EQ(usable_cache_bytes(532676608), kUnlistedCacheCap);
  EXPECT_EQ(usable_cache_bytes(0), kUnlistedCacheCap);
  EXPECT_EQ(usable_cache_bytes(-1), kUnlistedCacheCap);
}

TEST(Cores, AMachineThatListsNoCacheGetsTheCapAtMost) {
  // The kernel lists no level-3 cache on some virtual machines (nothing under cpu0/cache): the
  // figure then comes from the C library and is capped. Where it lists one, that one is used.
  bool listed = false;
  for (int index = 0; index < 8; ++index) {
    int level = 0;
    std::ifstream in("/sys/devices/system/cpu/cpu0/cache/index" + std::to_string(index) + "/level");
    if (in >> level && level >= 3) listed = true;
  }
  if (listed) GTEST_SKIP() << "this machine's kernel lists its last-level cache";
  const std::size_t bytes = last_level_cache_bytes();
  EXPECT_GT(bytes, std::size_t{0});
  EXPECT_LE(bytes, kUnlistedCacheCap);
}

}  // namespace
}  // namespace granpack
