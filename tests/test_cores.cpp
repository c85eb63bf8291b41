// The CPUs a process can keep busy: its affinity mask, narrowed by a cgroup CPU quota. The
// quota is read from cgroup trees built here, for v2 and v1, as a container or a systemd
// slice would set them.
#include <sched.h>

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

// cgroup v2: the process's own cgroup and every one above it may set a quota; the tightest
// counts. A container with its own cgroup namespace sees its cgroup as "/".
TEST(Cores, V2TakesTheTightestQuotaOnThePath) {
  TempDir d("cores-v2");
  const auto root = d.path();
  write(root / "cpu.max", "max 100000\n");
  write(root / "batch.slice" / "cpu.max", "300000 100000\n");
  write(root / "batch.slice" / "job-7" / "cpu.max", "max 100000\n");
  write(root / "batch.slice" / "job-7" / "task" / "cpu.max", "max 100000\n");
  write(root / "other" / "cpu.max", "100000 100000\n");  // not on the path
  EXPECT_EQ(cgroup_quota_cores(root, "0::/batch.slice/job-7/task\n"), 3);
  write(root / "batch.slice" / "job-7" / "cpu.max", "150000 100000\n");
  EXPECT_EQ(cgroup_quota_cores(root, "0::/batch.slice/job-7/task\n"), 2);
  EXPECT_EQ(cgroup_quota_cores(root, "0::/\n"), std::nullopt);
  write(root / "cpu.max", "100000 100000\n");
  EXPECT_EQ(cgroup_quota_cores(root, "0::/\n"), 1);
}

TEST(Cores, NoQuotaFileOrALostPathGivesNothing) {
  TempDir d("cores-none");
  EXPECT_EQ(cgroup_quota_cores(d.path(), "0::/a/b\n"), std::nullopt);
  EXPECT_EQ(cgroup_quota_cores(d.path(), ""), std::nullopt);
  EXPECT_EQ(cgroup_quota_cores(d.path(), "garbage\n"), std::nullopt);
  write(d.path() / "a" / "cpu.max", "200000 100000\n");
  // The process's cgroup is not there (a path from outside a container), its parent is.
  EXPECT_EQ(cgroup_quota_cores(d.path(), "0::/a/gone\n"), 2);
}

// cgroup v1: the cpu controller's own hierarchy, mounted as cpu,cpuacct on most systems.
TEST(Cores, V1ReadsTheCpuControllersQuota) {
  TempDir d("cores-v1");
  const auto root = d.path();
  const auto cpu = root / "cpu,cpuacct";
  write(cpu / "cpu.cfs_quota_us", "-1\n");
  write(cpu / "cpu.cfs_period_us", "100000\n");
  write(cpu / "docker" / "abc" / "cpu.cfs_quota_us", "200000\n");
  write(cpu / "docker" / "abc" / "cpu.cfs_period_us", "100000\n");
  const std::string self = "12:memory:/docker/abc\n4:cpu,cpuacct:/docker/abc\n1:name=systemd:/docker/abc\n";
  EXPECT_EQ(cgroup_quota_cores(root, self), 2);
  EXPECT_EQ(cgroup_quota_cores(root, "12:memory:/docker/abc\n"), std::nullopt);  // no cpu line
  write(cpu / "docker" / "abc" / "cpu.cfs_quota_us", "-1\n");
  EXPECT_EQ(cgroup_quota_cores(root, self), std::nullopt);
}

TEST(Cores, UsableCoresAreAtMostTheAffinityMask) {
  cpu_set_t all;
  ASSERT_EQ(sched_getaffinity(0, sizeof all, &all), 0);
  const int cores = usable_cores();
  EXPECT_GE(cores, 1);
  EXPECT_LE(cores, CPU_COUNT(&all));
}

}  // namespace
}  // namespace granpack
