orbis_add_module(NAME plot
  SOURCES src/Plot.cpp
  DEPENDS orbis::core
  PRIVATE_DEPENDS orbis::opencv)
