// A kernel library stamped for another ABI (tests/test_kernel_abi.py), or not stamped at all
// with -DFGT_NO_STAMP: every function but the stamp leaves a mark file (named by FGT_MARK),
// so a test can see whether the core called it.
#include <cstdio>
#include <cstdlib>

#include "flaregen_kernel.h"

namespace {
void mark() {
    if (const char* path = std::getenv("FGT_MARK")) {
        if (std::FILE* f = std::fopen(path, "w")) std::fclose(f);
    }
}
}  // namespace

#ifndef FGT_NO_STAMP
extern "C" FG_EXPORT int fg_abi_version(void) { return FG_ABI_VERSION + 1; }
extern "C" FG_EXPORT const char* fg_abi_digest(void) { return "another header"; }
#endif

extern "C" const fg_unit_info* fg_units(int* count) {
    mark();
    *count = 0;
    return nullptr;
}

extern "C" const fg_kernel_info* fg_registry(int* count) {
    mark();
    *count = 0;
    return nullptr;
}
