# Finds the OpenCV modules orthofuse uses. Debian's per-module packages
# (libopencv-core-dev, ...) ship headers and libraries but no OpenCVConfig.cmake
# (only the heavy libopencv-dev meta package does), so when the config package
# is absent this creates the same imported targets (opencv_core, ...) itself.
#   find_package(OpenCVModules REQUIRED COMPONENTS core imgproc ...)
find_package(OpenCV QUIET CONFIG COMPONENTS ${OpenCVModules_FIND_COMPONENTS})
if(OpenCV_FOUND)
  set(OpenCVModules_FOUND TRUE)
  return()
endif()

find_path(OpenCVModules_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4)
set(_ocv_missing "")
foreach(_m IN LISTS OpenCVModules_FIND_COMPONENTS)
  find_library(OpenCVModules_${_m}_LIBRARY NAMES opencv_${_m})
  if(NOT OpenCVModules_${_m}_LIBRARY)
    list(APPEND _ocv_missing ${_m})
  elseif(NOT TARGET opencv_${_m})
    add_library(opencv_${_m} UNKNOWN IMPORTED)
    set_target_properties(opencv_${_m} PROPERTIES
      IMPORTED_LOCATION "${OpenCVModules_${_m}_LIBRARY}"
      INTERFACE_INCLUDE_DIRECTORIES "${OpenCVModules_INCLUDE_DIR}")
  endif()
endforeach()
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(OpenCVModules
  REQUIRED_VARS OpenCVModules_INCLUDE_DIR
  REASON_FAILURE_MESSAGE "missing OpenCV modules: ${_ocv_missing} (install libopencv-<module>-dev)")
if(_ocv_missing)
  set(OpenCVModules_FOUND FALSE)
  if(OpenCVModules_FIND_REQUIRED)
    message(FATAL_ERROR "missing OpenCV modules: ${_ocv_missing} (scripts/setup.sh installs them)")
  endif()
endif()
