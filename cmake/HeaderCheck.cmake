# grpo_add_header_check(TARGET LINK_TO HEADER_DIR): an object library TARGET with one generated
# translation unit per public header under HEADER_DIR (include/grpo), each including its header
# twice and nothing else, compiled without precompiled headers: a header that does not include what
# it uses, or has no include guard, fails the build. LINK_TO gives the include directories and
# flags (grpo::grpo: the torch-level headers need libtorch's). The generated files name headers by
# their include path only, so the compiler cache shares them between clones.
function(grpo_add_header_check target link_to header_dir)
  file(GLOB_RECURSE headers CONFIGURE_DEPENDS RELATIVE ${header_dir}/.. ${header_dir}/*.hpp)
  list(SORT headers)
  set(sources)
  foreach(header IN LISTS headers)
    string(REGEX REPLACE "\\.hpp$" ".cpp" source "${CMAKE_CURRENT_BINARY_DIR}/${target}/${header}")
    file(CONFIGURE OUTPUT ${source} CONTENT "#include <${header}>\n#include <${header}>  // twice: the include guard\n" @ONLY)
    list(APPEND sources ${source})
  endforeach()
  add_library(${target} OBJECT ${sources})
  target_link_libraries(${target} PRIVATE ${link_to})
  # Nothing but the headers' inline code to compile: -O0 keeps it cheap.
  target_compile_options(${target} PRIVATE -O0)
  set_target_properties(${target} PROPERTIES DISABLE_PRECOMPILE_HEADERS ON)
  grpo_set_warnings(${target})
endfunction()
