# Modules in dependency order; each one links only to the ones above it.
add_subdirectory(util)
add_subdirectory(geometry)
add_subdirectory(sensor)
add_subdirectory(io)
add_subdirectory(sim)
add_subdirectory(fusion)
add_subdirectory(terrain)
