# ORTHOFUSE_STATIC only: Debian's LAPACK (ATLAS alternative) as static
# archives, see FindBLAS.cmake beside this file.
find_package(BLAS REQUIRED)
find_library(ORTHOFUSE_STATIC_lapack NAMES lapack)
set(LAPACK_LIBRARIES ${ORTHOFUSE_STATIC_lapack} ${BLAS_LIBRARIES})
set(LAPACK_LINKER_FLAGS "")
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(LAPACK REQUIRED_VARS ORTHOFUSE_STATIC_lapack)
if(LAPACK_FOUND AND NOT TARGET LAPACK::LAPACK)
  add_library(LAPACK::LAPACK INTERFACE IMPORTED)
  set_target_properties(LAPACK::LAPACK PROPERTIES INTERFACE_LINK_LIBRARIES "${LAPACK_LIBRARIES}")
endif()
