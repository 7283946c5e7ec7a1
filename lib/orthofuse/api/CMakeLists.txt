# api: the embedding interface (orthofuse/orthofuse.h, orthofuse/orthofuse_c.h)
# over the pipeline. Exported and installed as orthofuse::orthofuse.
set(_api_private_deps orthofuse::ortho orthofuse::terrain orthofuse::fusion orthofuse::matching orthofuse::sensor
    orthofuse::geometry opencv_core opencv_imgproc opencv_imgcodecs Threads::Threads)
if(TARGET orthofuse_pipeline)
  find_package(OpenMP REQUIRED)
  list(APPEND _api_private_deps orthofuse::pipeline orthofuse::feature OpenMP::OpenMP_CXX)
endif()
set(_api_srcs options.cc preview.cc kept_radar_grid.cc radar_store.cc imu_store.cc pipeline_api.cc c_api.cc replay.cc)
if(TARGET orthofuse_pipeline)
  # the stream's feature and pair spill stores (features and matches come with the pipeline)
  list(APPEND _api_srcs feature_spill.cc pair_spill.cc)
endif()
find_package(Threads REQUIRED)
orthofuse_add_library(api
  SRCS ${_api_srcs}
  PUBLIC_DEPS orthofuse::util
  PRIVATE_DEPS ${_api_private_deps})
target_compile_definitions(orthofuse_api PRIVATE ORTHOFUSE_VERSION_STRING="${PROJECT_VERSION}")
if(TARGET orthofuse_pipeline)
  target_compile_definitions(orthofuse_api PRIVATE ORTHOFUSE_API_HAVE_PIPELINE=1)
else()
  message(STATUS "orthofuse api: no pipeline module yet; Pipeline::Run / Finish will report that")
endif()
# The one target embedders link: orthofuse::orthofuse (in the build tree and,
# through EXPORT_NAME, in the installed package).
set_target_properties(orthofuse_api PROPERTIES EXPORT_NAME orthofuse)
add_library(orthofuse::orthofuse ALIAS orthofuse_api)
