add_subdirectory(orbis)
