# ORTHOFUSE_STATIC_FORTRAN_RUNTIME: libgfortran.a, libquadmath.a (from the
# compiler's directory, `gcc -print-file-name`), libm.
if(NOT ORTHOFUSE_STATIC_FORTRAN_RUNTIME)
  set(_rt "")
  foreach(_n gfortran quadmath)
    execute_process(COMMAND ${CMAKE_C_COMPILER} -print-file-name=lib${_n}.a OUTPUT_VARIABLE _p
                    OUTPUT_STRIP_TRAILING_WHITESPACE)
    if(NOT IS_ABSOLUTE "${_p}" OR NOT EXISTS "${_p}")
      message(FATAL_ERROR "ORTHOFUSE_STATIC: no static lib${_n}.a (apt-get install libgfortran-12-dev)")
    endif()
    list(APPEND _rt "${_p}")
  endforeach()
  set(ORTHOFUSE_STATIC_FORTRAN_RUNTIME ${_rt} m CACHE INTERNAL "static Fortran runtime")
endif()
