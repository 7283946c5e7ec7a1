# PLACEHOLDER until the matching module lands.
add_library(orthofuse_matching INTERFACE)
add_library(orthofuse::matching ALIAS orthofuse_matching)
