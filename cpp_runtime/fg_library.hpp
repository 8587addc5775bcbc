// A kernel library opened by path: the shared library of generated units and a registry that
// the build compiles at run time (flaregen_kernel.h). Plain C++ (POSIX dlopen), no Python.
//
// Each library is opened with RTLD_LOCAL, so several libraries (which all export fg_registry)
// live side by side in one process; every kernel call goes through the table of the library
// it came from. The library stays open while its KernelLibrary lives. Before anything else is
// called, its ABI stamp is checked against the core's: a library built for another ABI
// version or another kernel header is closed again and refused (AbiError), never called.
#pragma once

#include <dlfcn.h>

#include <stdexcept>
#include <string>

#include "flaregen_kernel.h"

namespace flaregen_render {

// The library cannot be opened or is not a kernel library.
class LibraryError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// The library was built for another ABI version or kernel header than this core.
class AbiError : public LibraryError {
public:
    using LibraryError::LibraryError;
};

class KernelLibrary {
public:
    // No kernels: for renders that need none (every job runs the exact evaluator).
    KernelLibrary() = default;

    // Open `path` and check its stamp against (FG_ABI_VERSION, core_digest).
    KernelLibrary(const std::string& path, const std::string& core_digest) : path_(path) {
        dlerror();
        handle_ = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
        if (handle_ == nullptr) {
            const char* why = dlerror();
            throw LibraryError("cannot load the kernel library " + path + ": " +
                               (why ? why : "unknown error"));
        }
        try {
            check_stamp(core_digest);
            units_ = symbol<fg_units_fn>("fg_units")(&n_units_);
            kernels_ = symbol<fg_registry_fn>("fg_registry")(&n_kernels_);
        } catch (...) {
            dlclose(handle_);
            throw;
        }
    }

    ~KernelLibrary() {
        if (handle_ != nullptr) dlclose(handle_);
    }
    KernelLibrary(const KernelLibrary&) = delete;
    KernelLibrary& operator=(const KernelLibrary&) = delete;

    int count() const { return n_kernels_; }
    int unit_count() const { return n_units_; }
    const fg_kernel_info* kernels() const { return kernels_; }
    const std::string& path() const { return path_; }

    const fg_kernel_info& at(int index) const {
        if (index < 0 || index >= n_kernels_)
            throw std::out_of_range("kernel index " + std::to_string(index) + " outside 0.." +
                                    std::to_string(n_kernels_ - 1));
        return kernels_[index];
    }

private:
    template <typename Fn>
    Fn symbol(const char* name) const {
        void* found = dlsym(handle_, name);
        if (found == nullptr)
            throw LibraryError("the shared library " + path_ + " is not a flaregen kernel "
                               "library: it exports no " + name);
        return reinterpret_cast<Fn>(found);
    }

    void check_stamp(const std::string& core_digest) const {
        const int version = symbol<fg_abi_version_fn>("fg_abi_version")();
        const char* digest = symbol<fg_abi_digest_fn>("fg_abi_digest")();
        const std::string got = digest ? digest : "";
        if (version != FG_ABI_VERSION || got != core_digest)
            throw AbiError("the kernel library " + path_ + " was built for kernel ABI " +
                           std::to_string(version) + " (header " + got.substr(0, 16) +
                           "), but this core has ABI " + std::to_string(FG_ABI_VERSION) +
                           " (header " + core_digest.substr(0, 16) + "): refused, not called");
    }

    std::string path_;
    void* handle_ = nullptr;
    const fg_unit_info* units_ = nullptr;
    const fg_kernel_info* kernels_ = nullptr;
    int n_units_ = 0;
    int n_kernels_ = 0;
};

}  // namespace flaregen_render
