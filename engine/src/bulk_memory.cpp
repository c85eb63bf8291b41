#include <cstdlib>
#include <new>

#include "granpack/vec.hpp"

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace granpack {

namespace {

constexpr std::size_t kHugePage = std::size_t{2} << 20;
constexpr std::size_t kBulkFrom = 2 * kHugePage;  // below this the rounding would waste too much
// Below it, cache-line aligned: the kernels load 32-byte rows (x y z R), which must not
// straddle two lines.
constexpr std::align_val_t kLine{64};

}  // namespace

void* allocate_bulk(std::size_t bytes) {
  if (bytes < kBulkFrom) return ::operator new(bytes, kLine);
  const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
  void* p = std::aligned_alloc(kHugePage, rounded);
  if (!p) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  // Advice only: where the kernel has no huge pages left the array lives on small ones.
  madvise(p, rounded, MADV_HUGEPAGE);
#endif
  return p;
}

void free_bulk(void* p, std::size_t bytes) noexcept {
  if (bytes < kBulkFrom) ::operator delete(p, kLine);
  else std::free(p);
}

}  // namespace granpack
