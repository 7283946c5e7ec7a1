# PLACEHOLDER until the terrain module lands.
add_library(orthofuse_terrain INTERFACE)
add_library(orthofuse::terrain ALIAS orthofuse_terrain)
