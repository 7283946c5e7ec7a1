# PLACEHOLDER until the io module lands.
add_library(orthofuse_io INTERFACE)
add_library(orthofuse::io ALIAS orthofuse_io)
