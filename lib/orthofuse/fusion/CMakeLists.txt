# PLACEHOLDER until the fusion module lands.
add_library(orthofuse_fusion INTERFACE)
add_library(orthofuse::fusion ALIAS orthofuse_fusion)
