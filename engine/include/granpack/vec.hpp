#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>  // cross products
#include <cstddef>
#include <new>
#include <vector>

namespace granpack {

// Allocates arrays of 4 MB and more on 2 MB-aligned blocks marked for transparent huge
// pages (Linux madvise), smaller ones on 64-byte (cache-line) boundaries. A step reads each sphere's partners by
// index, all over the per-sphere arrays: at 1e6 spheres those span ~600 MB, and with 4 KB
// pages such reads can also miss the TLB (glibc's huge-page option took ~7 % off the step
// at 1e6; bench/RESULTS.md).
void* allocate_bulk(std::size_t bytes);
void free_bulk(void* p, std::size_t bytes) noexcept;

template <class T>
struct BulkAllocator {
  using value_type = T;
  BulkAllocator() = default;
  template <class U>
  BulkAllocator(const BulkAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) { return static_cast<T*>(allocate_bulk(n * sizeof(T))); }
  void deallocate(T* p, std::size_t n) noexcept { free_bulk(p, n * sizeof(T)); }
  template <class U>
  bool operator==(const BulkAllocator<U>&) const noexcept {
    return true;
  }
};

// A per-sphere or per-pair array of the engine.
template <class T>
using BulkVector = std::vector<T, BulkAllocator<T>>;

using Vec3 = Eigen::Vector3d;  // 3 doubles, no alignment requirement: safe in std::vector
using Vec3List = BulkVector<Vec3>;

}  // namespace granpack
