#include "base/heap.h"

#include <cstdlib>  // defines __GLIBC__ where the C library is glibc
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace banyan::heap {

void keep_freed_memory() {
#if defined(__GLIBC__)
  // M_MMAP_THRESHOLD: blocks below 1 GiB come from the heap (setting it also stops glibc's
  // threshold adapting); M_TRIM_THRESHOLD: the heap's free top is kept up to 1 GiB.
  mallopt(M_MMAP_THRESHOLD, 1024 * 1024 * 1024);
  mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024);
#endif
}

}  // namespace banyan::heap
