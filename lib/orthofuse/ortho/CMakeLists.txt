# ortho: orthophoto generation, the ortho terrain, and evaluation against
# simulator truth (evaluate.cc, the one user of orthofuse::sim here).
orthofuse_add_library(ortho
  SRCS frame_image.cc frame_prefetch.cc map_projection.cc illumination.cc ortho_terrain.cc orthophoto.cc
    tile_cache.cc tum.cc evaluate.cc
  PUBLIC_DEPS orthofuse::terrain orthofuse::sim orthofuse::io orthofuse::sensor orthofuse::geometry orthofuse::util
    Eigen3::Eigen
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs OpenMP::OpenMP_CXX)

# PROJ (a libgeotiff dependency, so present wherever libgeotiff is) for --epsg
# codes other than WGS 84 / UTM; without it only UTM codes are accepted.
find_path(ORTHOFUSE_PROJ_INCLUDE_DIR proj.h)
find_library(ORTHOFUSE_PROJ_LIBRARY NAMES proj)
if(ORTHOFUSE_PROJ_INCLUDE_DIR AND ORTHOFUSE_PROJ_LIBRARY)
  target_include_directories(orthofuse_ortho PRIVATE ${ORTHOFUSE_PROJ_INCLUDE_DIR})
  target_link_libraries(orthofuse_ortho PRIVATE ${ORTHOFUSE_PROJ_LIBRARY})
  target_compile_definitions(orthofuse_ortho PRIVATE ORTHOFUSE_HAVE_PROJ=1)
endif()
