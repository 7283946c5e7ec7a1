# PLACEHOLDER until the feature module lands.
add_library(orthofuse_feature INTERFACE)
add_library(orthofuse::feature ALIAS orthofuse_feature)
