# ORTHOFUSE_STATIC only (scripts/cmake/StaticLink.cmake puts this directory first on
# CMAKE_MODULE_PATH): Debian's BLAS as static archives. CMake's FindBLAS
# cannot find them because its link checks lack the Fortran runtime that the
# archives need. Debian's libblas.a alternative is ATLAS here as for the
# dynamic build (update-alternatives), so both binaries compute alike.
include(${CMAKE_CURRENT_LIST_DIR}/StaticFortranRuntime.cmake)
find_library(ORTHOFUSE_STATIC_blas NAMES blas)
find_library(ORTHOFUSE_STATIC_f77blas NAMES f77blas)
find_library(ORTHOFUSE_STATIC_cblas NAMES cblas)
find_library(ORTHOFUSE_STATIC_atlas NAMES atlas)
set(BLAS_LIBRARIES ${ORTHOFUSE_STATIC_blas})
foreach(_l f77blas cblas atlas)
  if(ORTHOFUSE_STATIC_${_l})
    list(APPEND BLAS_LIBRARIES ${ORTHOFUSE_STATIC_${_l}})
  endif()
endforeach()
list(APPEND BLAS_LIBRARIES ${ORTHOFUSE_STATIC_FORTRAN_RUNTIME})
set(BLAS_LINKER_FLAGS "")
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(BLAS REQUIRED_VARS ORTHOFUSE_STATIC_blas)
if(BLAS_FOUND AND NOT TARGET BLAS::BLAS)
  add_library(BLAS::BLAS INTERFACE IMPORTED)
  set_target_properties(BLAS::BLAS PROPERTIES INTERFACE_LINK_LIBRARIES "${BLAS_LIBRARIES}")
endif()
