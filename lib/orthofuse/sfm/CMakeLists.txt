# Tracks, sequential incremental mapper, cost functions and bundle adjustment.
orthofuse_add_library(sfm
  SRCS absolute_pose.cc bundle_adjustment.cc incremental_mapper.cc reconstruction.cc reconstruction_io.cc
       sensor_priors.cc terrain_prior.cc track_builder.cc triangulation.cc
  PUBLIC_DEPS orthofuse::matching orthofuse::feature orthofuse::fusion orthofuse::sensor orthofuse::geometry
              orthofuse::util Eigen3::Eigen
  PRIVATE_DEPS Ceres::ceres OpenMP::OpenMP_CXX)

# Synthetic keypoints and matches for the SfM tests and benchmarks (not part
# of the library an embedder links).
orthofuse_add_library(sfm_synthetic
  SRCS synthetic.cc
  PUBLIC_DEPS orthofuse::sfm orthofuse::matching orthofuse::feature orthofuse::sensor orthofuse::geometry
  PRIVATE_DEPS OpenMP::OpenMP_CXX)
