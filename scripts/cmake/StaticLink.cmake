# Fully static orthofuse executables (-DORTHOFUSE_STATIC=ON; built by
# scripts/build_static.sh, docs/static.md).
#
# Included by the root CMakeLists.txt twice around its find_package calls:
#   include(StaticLink)            before: prefer .a archives, search the
#                                  third_party prefix first, static BLAS/LAPACK;
#   orthofuse_static_fixup()       after: rewrite the imported targets' shared
#                                  libraries (.so paths recorded in Debian's
#                                  CMake configs) to their .a siblings and add
#                                  the transitive dependencies that static
#                                  archives do not record.
# The third_party prefix (ORTHOFUSE_STATIC_PREFIX) holds the static OpenCV,
# METIS, exiv2 and PROJ that Debian ships no archives of.

set(ORTHOFUSE_STATIC_PREFIX "${PROJECT_SOURCE_DIR}/third_party/build/install" CACHE PATH
  "install prefix of the static third_party builds (scripts/build_static.sh)")
if(NOT EXISTS "${ORTHOFUSE_STATIC_PREFIX}/lib/cmake/opencv4/OpenCVConfig.cmake")
  message(FATAL_ERROR "ORTHOFUSE_STATIC: no static OpenCV in ${ORTHOFUSE_STATIC_PREFIX} "
    "(run scripts/build_static.sh, which builds it)")
endif()

set(CMAKE_FIND_LIBRARY_SUFFIXES .a)
list(PREPEND CMAKE_PREFIX_PATH "${ORTHOFUSE_STATIC_PREFIX}")
set(OpenCV_DIR "${ORTHOFUSE_STATIC_PREFIX}/lib/cmake/opencv4" CACHE PATH "static OpenCV" FORCE)
set(BLA_STATIC ON)
set(ENV{PKG_CONFIG_PATH} "${ORTHOFUSE_STATIC_PREFIX}/lib/pkgconfig:$ENV{PKG_CONFIG_PATH}")
# Executables only (the project's libraries are static archives anyway).
# Trap 2 of ../shared/notes/toolchain.md: static libgfortran (ATLAS
# LAPACK/BLAS under Ceres) calls the pthread functions through weak
# references (`nm libgfortran.a | grep " w "`); any left unresolved is a null
# call: the binary crashed at exit in close_unit_1 -> pthread_mutex_destroy
# (seen with only lock/unlock/once/key forced). Force all of them in.
set(_ofs_weak_pthread __pthread_key_create pthread_cond_broadcast pthread_cond_destroy pthread_cond_init
  pthread_cond_wait pthread_create pthread_getspecific pthread_join pthread_key_create pthread_key_delete
  pthread_mutex_destroy pthread_mutex_init pthread_mutex_lock pthread_mutex_trylock pthread_mutex_unlock
  pthread_once pthread_self pthread_setspecific)
string(APPEND CMAKE_EXE_LINKER_FLAGS " -static -static-libgcc -static-libstdc++ -pthread")
foreach(_sym IN LISTS _ofs_weak_pthread)
  string(APPEND CMAKE_EXE_LINKER_FLAGS " -Wl,-u,${_sym}")
endforeach()

# Our FindBLAS / FindLAPACK (static archives + Fortran runtime) instead of
# CMake's, also for Ceres' FindSuiteSparse (which replaces CMAKE_MODULE_PATH):
# through find_package's redirection directory (CMake >= 3.24), searched first.
foreach(_p BLAS LAPACK)
  string(TOLOWER ${_p} _lp)
  file(WRITE "${CMAKE_FIND_PACKAGE_REDIRECTS_DIR}/${_lp}-config.cmake"
    "include(\"${CMAKE_CURRENT_LIST_DIR}/static/Find${_p}.cmake\")\n")
  file(WRITE "${CMAKE_FIND_PACKAGE_REDIRECTS_DIR}/${_lp}-config-version.cmake"
    "set(PACKAGE_VERSION_COMPATIBLE TRUE)\nset(PACKAGE_VERSION_EXACT FALSE)\n")
endforeach()

set(_ofs_cmake_dir "${CMAKE_CURRENT_LIST_DIR}")
set(_ofs_libdir "/usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}")
if(NOT CMAKE_LIBRARY_ARCHITECTURE)
  set(_ofs_libdir "/usr/lib/x86_64-linux-gnu")
endif()

# The .a next to a shared library path (libfoo.so or libfoo.so.N), else "".
function(_orthofuse_static_sibling path out)
  set(${out} "" PARENT_SCOPE)
  if(path MATCHES "^(.*/lib[^/]+)\\.so(\\.[0-9.]+)?$")
    if(EXISTS "${CMAKE_MATCH_1}.a")
      set(${out} "${CMAKE_MATCH_1}.a" PARENT_SCOPE)
    endif()
  endif()
endfunction()

# Rewrites .so entries of a target's link interface and location to .a.
function(_orthofuse_static_target target)
  if(NOT TARGET ${target})
    return()
  endif()
  get_target_property(_aliased ${target} ALIASED_TARGET)
  if(_aliased)
    set(target ${_aliased})
  endif()
  foreach(prop IMPORTED_LOCATION IMPORTED_LOCATION_RELEASE IMPORTED_LOCATION_NOCONFIG)
    get_target_property(_loc ${target} ${prop})
    if(_loc AND _loc MATCHES "\\.so(\\.[0-9.]+)?$")
      _orthofuse_static_sibling("${_loc}" _a)
      if(NOT _a)
        message(FATAL_ERROR "ORTHOFUSE_STATIC: ${target} is the shared library ${_loc} and no .a exists beside it")
      endif()
      set_property(TARGET ${target} PROPERTY ${prop} "${_a}")
    endif()
  endforeach()
  get_target_property(_libs ${target} INTERFACE_LINK_LIBRARIES)
  if(_libs)
    set(_new "")
    foreach(lib IN LISTS _libs)
      if(lib MATCHES "^/.*\\.so(\\.[0-9.]+)?$")
        _orthofuse_static_sibling("${lib}" _a)
        if(NOT _a)
          message(FATAL_ERROR "ORTHOFUSE_STATIC: ${target} links ${lib} and no .a exists beside it")
        endif()
        list(APPEND _new "${_a}")
      else()
        list(APPEND _new "${lib}")
      endif()
    endforeach()
    set_property(TARGET ${target} PROPERTY INTERFACE_LINK_LIBRARIES "${_new}")
  endif()
endfunction()

function(_orthofuse_require_archive var name)
  find_library(${var} NAMES ${name} PATHS "${ORTHOFUSE_STATIC_PREFIX}/lib" ${_ofs_libdir} NO_DEFAULT_PATH)
  if(NOT ${var})
    message(FATAL_ERROR "ORTHOFUSE_STATIC: no static lib${name}.a (scripts/build_static.sh installs or builds it)")
  endif()
endfunction()

macro(orthofuse_static_fixup)
  foreach(t Ceres::ceres glog::glog gflags gflags::gflags gflags_static gflags_shared OpenMP::OpenMP_CXX TIFF::TIFF
            LAPACK::LAPACK BLAS::BLAS METIS::METIS CXSparse::CXSparse
            SuiteSparse::CHOLMOD SuiteSparse::SPQR SuiteSparse::AMD SuiteSparse::CAMD SuiteSparse::COLAMD
            SuiteSparse::CCOLAMD SuiteSparse::Config)
    _orthofuse_static_target(${t})
  endforeach()
  foreach(m core imgproc features2d flann calib3d imgcodecs)
    _orthofuse_static_target(opencv_${m})
  endforeach()

  # Debian's libspqr.a has no TBB symbol (nm), but Ceres' FindSuiteSparse
  # links the shared TBB to SuiteSparse::Config: drop it (no libtbb.a exists).
  foreach(t SuiteSparse::Config SuiteSparse::SPQR)
    if(TARGET ${t})
      get_target_property(_libs ${t} INTERFACE_LINK_LIBRARIES)
      if(_libs)
        list(FILTER _libs EXCLUDE REGEX "tbb")
        set_property(TARGET ${t} PROPERTY INTERFACE_LINK_LIBRARIES "${_libs}")
      endif()
    endif()
  endforeach()

  # libtiff's own dependencies (Debian's libtiff 4.5).
  foreach(n jpeg z zstd lzma deflate jbig Lerc webp)
    _orthofuse_require_archive(ORTHOFUSE_STATIC_${n} ${n})
  endforeach()
  set(_ofs_tiff_deps ${ORTHOFUSE_STATIC_jpeg} ${ORTHOFUSE_STATIC_z} ${ORTHOFUSE_STATIC_zstd}
    ${ORTHOFUSE_STATIC_lzma} ${ORTHOFUSE_STATIC_deflate} ${ORTHOFUSE_STATIC_jbig} ${ORTHOFUSE_STATIC_Lerc}
    ${ORTHOFUSE_STATIC_webp} m)
  set_property(TARGET TIFF::TIFF APPEND PROPERTY INTERFACE_LINK_LIBRARIES ${_ofs_tiff_deps})

  # libgeotiff -> PROJ -> SQLite (PROJ built without curl and libtiff), as a
  # target so that the archives stay in dependency order on the link line;
  # lib/orthofuse/ortho links PROJ through ORTHOFUSE_PROJ_LIBRARY (preset here,
  # so its find_library keeps it).
  _orthofuse_require_archive(ORTHOFUSE_STATIC_proj proj)
  _orthofuse_require_archive(ORTHOFUSE_STATIC_sqlite3 sqlite3)
  if(NOT TARGET orthofuse_static_proj)
    add_library(orthofuse_static_proj UNKNOWN IMPORTED)
    set_target_properties(orthofuse_static_proj PROPERTIES IMPORTED_LOCATION "${ORTHOFUSE_STATIC_proj}"
      INTERFACE_LINK_LIBRARIES "${ORTHOFUSE_STATIC_sqlite3};dl;m")
  endif()
  set(ORTHOFUSE_PROJ_LIBRARY orthofuse_static_proj CACHE STRING "PROJ for lib/orthofuse/ortho (static build)" FORCE)
  if(EXISTS "${ORTHOFUSE_STATIC_PREFIX}/include/proj.h")
    set(ORTHOFUSE_PROJ_INCLUDE_DIR "${ORTHOFUSE_STATIC_PREFIX}/include" CACHE PATH "proj.h (static build)" FORCE)
  endif()
  set(GEOTIFF_LIBRARY ${GEOTIFF_LIBRARY} orthofuse_static_proj ${_ofs_tiff_deps})

  # exiv2 (pkg-config's IMPORTED_TARGET lists the shared library): the
  # third_party archive, its XMP toolkit and expat.
  _orthofuse_require_archive(ORTHOFUSE_STATIC_exiv2 exiv2)
  _orthofuse_require_archive(ORTHOFUSE_STATIC_exiv2_xmp exiv2-xmp)
  _orthofuse_require_archive(ORTHOFUSE_STATIC_expat expat)
  set_property(TARGET PkgConfig::EXIV2 PROPERTY INTERFACE_LINK_LIBRARIES
    ${ORTHOFUSE_STATIC_exiv2} ${ORTHOFUSE_STATIC_exiv2_xmp} ${ORTHOFUSE_STATIC_expat} ${ORTHOFUSE_STATIC_z})
  if(EXISTS "${ORTHOFUSE_STATIC_PREFIX}/include/exiv2")
    set_property(TARGET PkgConfig::EXIV2 PROPERTY INTERFACE_INCLUDE_DIRECTORIES "${ORTHOFUSE_STATIC_PREFIX}/include")
  endif()

  # glog: libunwind, with libgcc_eh first (trap 1 of the toolchain notes:
  # both define _Unwind_Resume).
  _orthofuse_require_archive(ORTHOFUSE_STATIC_unwind unwind)
  if(TARGET glog::glog)
    set_property(TARGET glog::glog APPEND PROPERTY INTERFACE_LINK_LIBRARIES
      gcc_eh ${ORTHOFUSE_STATIC_unwind} ${ORTHOFUSE_STATIC_lzma})
  endif()

  # Ceres' BLAS / LAPACK (reference + ATLAS archives) need the Fortran runtime.
  if(TARGET Ceres::ceres)
    include("${_ofs_cmake_dir}/static/StaticFortranRuntime.cmake")
    _orthofuse_require_archive(ORTHOFUSE_STATIC_metis metis)
    set_property(TARGET Ceres::ceres APPEND PROPERTY INTERFACE_LINK_LIBRARIES
      ${ORTHOFUSE_STATIC_metis} ${ORTHOFUSE_STATIC_FORTRAN_RUNTIME})
  endif()
endmacro()
