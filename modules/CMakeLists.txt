# Modules in dependency order: a module only links modules listed before it.
add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(plot)
add_subdirectory(sim)
add_subdirectory(features)
add_subdirectory(tracking)
add_subdirectory(eval)
add_subdirectory(inspect)
