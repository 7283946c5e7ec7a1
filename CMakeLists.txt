cmake_minimum_required(VERSION 3.25)
project(orthofuse VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(ORTHOFUSE_BUILD_TESTS "Build the unit tests" ON)
option(ORTHOFUSE_BUILD_BENCH "Build the benchmarks in tools/bench" ON)
# --- static binary (issue 9): scripts/build_static.sh, scripts/cmake/StaticLink.cmake, docs/static.md ---
option(ORTHOFUSE_STATIC "Link the executables fully static against third_party/build/install" OFF)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/scripts/cmake /usr/share/cmake/geographiclib)
if(ORTHOFUSE_STATIC)  # static binary: prefer .a archives (before the find_package calls)
  include(StaticLink)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(OpenCVModules REQUIRED COMPONENTS core imgproc features2d flann calib3d imgcodecs)
find_package(GeographicLib REQUIRED)
find_package(TIFF REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(PkgConfig REQUIRED)
pkg_check_modules(EXIV2 REQUIRED IMPORTED_TARGET exiv2)
find_path(GEOTIFF_INCLUDE_DIR geotiff.h PATH_SUFFIXES geotiff REQUIRED)
find_library(GEOTIFF_LIBRARY NAMES geotiff REQUIRED)
find_library(LIBDEFLATE_LIBRARY NAMES deflate REQUIRED)  # libdeflate-dev: parallel GeoTIFF tile compression
if(ORTHOFUSE_STATIC)  # static binary: imported targets to .a, transitive deps
  orthofuse_static_fixup()
endif()

include(OrthofuseHelpers)

add_subdirectory(lib/orthofuse)
# --- issue 9 (api): the embedding library and its install / CMake package ---
add_subdirectory(lib/orthofuse/api)
# --- end issue 9 ---
add_subdirectory(tools)
include(OrthofuseInstall)  # issue 9 (api): after every installed target exists
if(ORTHOFUSE_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
