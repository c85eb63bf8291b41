#pragma once
// What the machine gives a run: its last-level cache, and how many CPUs this process can keep
// busy (the worker pool's default worker count and its cap on a run's threads, and `granpack
// run`'s warning). More of a run's threads than these make
// the threads wait for each other's time slices at every meeting, several a step.
#include <cstddef>
#include <optional>
#include <string_view>

namespace granpack {

// The CPUs this process may run on: its affinity mask (which a Slurm task or a cpuset
// narrows), or the machine's count where the mask cannot be read; fewer where a cgroup CPU
// quota allows fewer (`docker --cpus`, a Kubernetes CPU limit, systemd's CPUQuota=): such a
// process has the host's CPUs in its mask but gets only the quota's time on them.
int usable_cores();

// The whole CPUs a quota of `quota` µs every `period` µs keeps busy: quota / period rounded
// up (1.5 CPUs' time is two threads' worth of work on two CPUs), from 1 to INT_MAX.
int quota_cores(long long quota, long long period);

// A cgroup v2 `cpu.max` ("150000 100000", or "max 100000" for none): its quota_cores, or
// nothing where there is no quota or the text is not one.
std::optional<int> cores_of_cpu_max(std::string_view text);

// The same for cgroup v1's `cpu.cfs_quota_us` (-1: none) and `cpu.cfs_period_us`.
std::optional<int> cores_of_cfs_quota(std::string_view quota, std::string_view period);

// The tightest CPU quota on this process's cgroup and the cgroups above it that its mounts
// show: `mountinfo` is /proc/self/mountinfo's text (where each cgroup hierarchy is mounted,
// and which of its cgroups is the mount's root), `proc_self_cgroup` /proc/self/cgroup's (the
// process's cgroup in each hierarchy). cgroup v2 reads `cpu.max`; v1 the hierarchy with the
// cpu controller, `cpu.cfs_quota_us` and `cpu.cfs_period_us`. Nothing when no level has a
// quota, or the process's cgroup is not below a mount's root (outside its cgroup namespace).
std::optional<int> cgroup_quota_cores(std::string_view mountinfo, std::string_view proc_self_cgroup);

// The last-level cache one core works in, which decides where a step's software prefetch and
// streaming stores start (simulation.cpp): the largest level-3 (or higher) cache the kernel
// lists for CPU 0 (sysfs, one instance: lscpu -C's ONE-SIZE), else usable_cache_bytes of what
// the C library reports.
std::size_t last_level_cache_bytes();

// A cache size from the C library (`reported`: its L3, else its L2; 0 or less: none) when the
// kernel lists none. The C library reads CPUID, which a hypervisor may fill with the whole
// socket's L3: 320 and 480 MB on virtual machines with 32 MiB ones listed in sysfs, and 508 MiB
// on an AMD EPYC one that lists none, where the state outgrew a quarter of that only past ~3e5
// spheres and the 1e5-sphere step, without its prefetch and streaming, was 1.17× dearer than
// with them from 32 MiB (bench/RESULTS.md). A core of AMD's Zen 3–5 works in its CCD's 32 MiB L3.
// So the figure is taken as at most kUnlistedCacheCap; none gives the cap.
inline constexpr std::size_t kUnlistedCacheCap = std::size_t{32} << 20;
std::size_t usable_cache_bytes(long long reported);

}  // namespace granpack
