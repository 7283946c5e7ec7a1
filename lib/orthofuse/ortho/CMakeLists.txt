# PLACEHOLDER until the ortho module lands.
add_library(orthofuse_ortho INTERFACE)
add_library(orthofuse::ortho ALIAS orthofuse_ortho)
