orbis_add_module(NAME inspect
  SOURCES src/Inspector.cpp src/Export.cpp
  DEPENDS orbis::io orbis::plot nlohmann_json::nlohmann_json
  PRIVATE_DEPENDS orbis::opencv
)
