# Compiles through ccache when it is installed (GRPO_CCACHE, on by default; Debian's `ccache`,
# installed by scripts/install-deps). The build is the same without it.
#
# Set up so that a clone in another folder hits the cache of an earlier build of the same sources:
# - base_dir = the source tree: ccache rewrites the absolute paths under it (sources, include
#   directories, the precompiled headers in the build tree) relative to the compiler's working
#   directory, which is the same in every clone for an in-tree build (build/, build-asan/, ...).
#   Paths outside it (the system headers) stay absolute, hence the same everywhere.
# - hash_dir off: the working directory is not hashed. The one cost: an object taken from the cache
#   in a -g build names the folder of the build that stored it as its compilation directory.
# - depend mode: the compiler's own dependency file (-MD, which CMake passes) lists the headers, so
#   a miss does not run the preprocessor first (that cost 4-6 s a libtorch unit, a third of its
#   compile time with precompiled headers).
# - sloppiness pch_defines,time_macros: what ccache needs to cache the precompiled headers
#   (cmake/PrecompiledHeaders.cmake) and the files built with them; include_file_mtime/ctime: a
#   fresh clone's files are all new, their contents are what counts.
# - pch_external_checksum: a compile that uses a precompiled header hashes its checksum file
#   (NAME.gch.sum, written by the launcher once per header) instead of the header itself: hashing a
#   480 MB libtorch header took 2.5-3 s of every compile, 20 times what a cache hit costs otherwise.
# These are set by cmake/ccache-launcher, the launcher of every compile.
# No absolute path of the tree may reach a compile command except through these rewritten options:
# a -D with a path defeats the sharing (the few that exist are set on one source file each).
#
# The cache's size and place are the user's (ccache's own configuration, or CCACHE_DIR and
# CCACHE_MAXSIZE in the environment: .ci/run bounds it). A launcher given by the user
# (-DCMAKE_CXX_COMPILER_LAUNCHER=..., or the variable of that name in the environment) wins.
option(GRPO_CCACHE "Compile through ccache when it is installed" ON)

if(GRPO_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER AND NOT DEFINED ENV{CMAKE_CXX_COMPILER_LAUNCHER})
  find_program(GRPO_CCACHE_PROGRAM ccache)
  if(GRPO_CCACHE_PROGRAM)
    set(GRPO_COMPILER_LAUNCHER ${CMAKE_CURRENT_LIST_DIR}/ccache-launcher ${PROJECT_SOURCE_DIR} ${GRPO_CCACHE_PROGRAM})
    set(CMAKE_CXX_COMPILER_LAUNCHER ${GRPO_COMPILER_LAUNCHER})
    set(CMAKE_C_COMPILER_LAUNCHER ${GRPO_COMPILER_LAUNCHER})
    message(STATUS "grpo: compiling through ${GRPO_CCACHE_PROGRAM} (GRPO_CCACHE=OFF to build without)")
  endif()
endif()
