# flaregen._core, the prebuilt renderer core: built by `pip install` (scikit-build-core runs
# this file; pyproject.toml points cmake.source-dir here). Generated kernels are not built
# here: flaregen compiles them at run time into kernel libraries that the core loads by path.
cmake_minimum_required(VERSION 3.18)
project(flaregen_core LANGUAGES CXX)

set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
include(CheckCXXCompilerFlag)

option(FLAREGEN_NATIVE "Tune the core for this machine's CPU (-march=native)" ON)

# What the core was built from: the digest of every C++ source and header here and of this
# file (name and sha256 per line, sorted by name), so that flaregen can tell an installed core
# from the sources on disk (flaregen/build/core.py computes the same digest).
file(GLOB fg_sources CONFIGURE_DEPENDS LIST_DIRECTORIES false
     RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" "*.h" "*.hpp" "*.cpp")
list(APPEND fg_sources CMakeLists.txt)
list(SORT fg_sources)
set(fg_listing "")
foreach(name IN LISTS fg_sources)
  file(SHA256 "${CMAKE_CURRENT_SOURCE_DIR}/${name}" sha)
  string(APPEND fg_listing "${name} ${sha}\n")
endforeach()
string(SHA256 fg_source_digest "${fg_listing}")
# The kernel ABI: the sha256 of the header kernel libraries are compiled against.
file(SHA256 "${CMAKE_CURRENT_SOURCE_DIR}/flaregen_kernel.h" fg_abi_digest)

pybind11_add_module(_core MODULE bindings.cpp)
target_compile_features(_core PRIVATE cxx_std_17)
target_compile_definitions(_core PRIVATE FG_CORE_SOURCE_DIGEST="${fg_source_digest}"
                                         FG_CORE_ABI_DIGEST="${fg_abi_digest}")
# The flags the run-time build gives kernels (flaregen/build/compiler.py), where accepted.
target_compile_options(_core PRIVATE -O3 -ffp-contract=fast -fno-math-errno)
check_cxx_compiler_flag("--param=loop-max-datarefs-for-datadeps=100000" fg_has_gcc_param)
if(fg_has_gcc_param)
  target_compile_options(_core PRIVATE --param=loop-max-datarefs-for-datadeps=100000)
endif()
if(FLAREGEN_NATIVE)
  check_cxx_compiler_flag("-march=native -mprefer-vector-width=512" fg_has_native)
  if(fg_has_native)
    target_compile_options(_core PRIVATE -march=native -mprefer-vector-width=512)
  endif()
endif()
target_link_libraries(_core PRIVATE Threads::Threads ${CMAKE_DL_LIBS})

install(TARGETS _core LIBRARY DESTINATION flaregen)
# The runtime compiles kernel units against these headers, through these templates.
install(DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/" DESTINATION flaregen/cpp_runtime
        FILES_MATCHING PATTERN "*.h" PATTERN "*.hpp" PATTERN "*.cpp" PATTERN "CMakeLists.txt")
install(DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/../templates/" DESTINATION flaregen/templates)
