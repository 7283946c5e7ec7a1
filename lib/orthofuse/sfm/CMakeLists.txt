# PLACEHOLDER until the sfm module lands.
add_library(orthofuse_sfm INTERFACE)
add_library(orthofuse::sfm ALIAS orthofuse_sfm)
