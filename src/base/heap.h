// How the process's heap treats freed memory (glibc malloc).
#pragma once

namespace banyan::heap {

/// Keeps freed blocks of up to 1 GiB in the heap for the next allocation instead of returning
/// them to the system: each step allocates and frees the same large scratch buffers (task
/// graphs, packed candidates, proxy messages), and with glibc's defaults (blocks above a
/// threshold that adapts from 128 KiB mmapped, the heap's free top trimmed) every such buffer
/// was mapped again and its pages faulted in by first touch at every step, which two threads or
/// ranks of one process tree do under one lock of the kernel's. The peak resident set stays
/// what it was (the same buffers at their largest). Call once, before any thread starts.
/// Does nothing where the C library is not glibc.
void keep_freed_memory();

}  // namespace banyan::heap
