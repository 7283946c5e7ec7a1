# Install rules and the CMake package (issue 9), included from the root
# CMakeLists.txt after all library and tool targets exist.
#
#   cmake --install build --prefix /opt/orthofuse
#   # consumer:  find_package(orthofuse 0.1 REQUIRED)   target_link_libraries(app PRIVATE orthofuse::orthofuse)
#
# Installs the static archives of every module (the api archive exported as
# orthofuse::orthofuse, the others as orthofuse::<module> for users of the
# module headers), all headers under include/orthofuse/, the orthofuse CLI,
# and lib/cmake/orthofuse/{orthofuse-config.cmake, -config-version.cmake,
# -targets.cmake, FindOpenCVModules.cmake}. The config finds what the static
# archives link (orthofuse-config.cmake.in).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(ORTHOFUSE_INSTALL_CMAKEDIR "${CMAKE_INSTALL_LIBDIR}/cmake/orthofuse")

# Modules in dependency order; the ones a branch has not built yet are skipped.
set(_of_install_targets "")
foreach(_m IN ITEMS util geometry sensor io sim fusion terrain feature matching sfm ortho photo report pipeline api)
  if(TARGET orthofuse_${_m})
    list(APPEND _of_install_targets orthofuse_${_m})
    if(NOT _m STREQUAL "api")
      set_target_properties(orthofuse_${_m} PROPERTIES EXPORT_NAME ${_m})
    endif()
  endif()
endforeach()

install(TARGETS ${_of_install_targets}
  EXPORT orthofuseTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/lib/orthofuse
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
  FILES_MATCHING PATTERN "*.h"
  PATTERN "api" EXCLUDE)  # the api module's internal headers (conversions, replay)
if(TARGET orthofuse)
  install(TARGETS orthofuse RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
install(EXPORT orthofuseTargets
  NAMESPACE orthofuse::
  FILE orthofuse-targets.cmake
  DESTINATION ${ORTHOFUSE_INSTALL_CMAKEDIR})

configure_package_config_file(${PROJECT_SOURCE_DIR}/scripts/cmake/orthofuse-config.cmake.in
  ${PROJECT_BINARY_DIR}/orthofuse-config.cmake
  INSTALL_DESTINATION ${ORTHOFUSE_INSTALL_CMAKEDIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/orthofuse-config-version.cmake
  VERSION ${PROJECT_VERSION}
  COMPATIBILITY SameMinorVersion)
install(FILES
  ${PROJECT_BINARY_DIR}/orthofuse-config.cmake
  ${PROJECT_BINARY_DIR}/orthofuse-config-version.cmake
  ${PROJECT_SOURCE_DIR}/scripts/cmake/FindOpenCVModules.cmake
  DESTINATION ${ORTHOFUSE_INSTALL_CMAKEDIR})
