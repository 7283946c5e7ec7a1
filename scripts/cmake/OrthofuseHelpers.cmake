# orthofuse_add_library(NAME SRCS a.cc ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
# Creates orthofuse_<NAME> (alias orthofuse::<NAME>) with lib/ as include root.
function(orthofuse_add_library name)
  cmake_parse_arguments(ARG "" "" "SRCS;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(orthofuse_${name} STATIC ${ARG_SRCS})
  add_library(orthofuse::${name} ALIAS orthofuse_${name})
  target_include_directories(orthofuse_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/lib>
    $<INSTALL_INTERFACE:include>)
  target_link_libraries(orthofuse_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_options(orthofuse_${name} PRIVATE -Wall -Wextra)
endfunction()

# orthofuse_add_test(NAME SRCS a_test.cc ... DEPS ...)
# One GoogleTest executable registered with ctest through gtest_discover_tests.
function(orthofuse_add_test name)
  cmake_parse_arguments(ARG "" "" "SRCS;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SRCS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} orthofuse_testing GTest::gmock GTest::gtest_main)
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  include(GoogleTest)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT 600 ENVIRONMENT "ORTHOFUSE_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()
