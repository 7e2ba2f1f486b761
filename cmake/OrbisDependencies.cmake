# Third-party dependencies, each wrapped in a target so modules link by target only.

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(mrpt-obs REQUIRED)
find_package(mrpt-maps REQUIRED)
find_package(mrpt-config REQUIRED)
find_package(mrpt-io REQUIRED)
find_package(mrpt-poses REQUIRED)
find_package(mrpt-img REQUIRED)
find_package(mrpt-serialization REQUIRED)
find_package(mrpt-system REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# OpenCV as one interface target (mrpt::img does not pass it on). Debian puts OpenCVConfig.cmake
# only in the libopencv-dev metapackage (which drags in VTK and Qt); we install the module -dev
# packages and find headers and libraries directly.
find_path(OpenCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
set(ORBIS_OPENCV_LIBS)
foreach(component core imgproc imgcodecs features2d calib3d flann)
  find_library(OpenCV_${component}_LIBRARY opencv_${component} REQUIRED)
  list(APPEND ORBIS_OPENCV_LIBS ${OpenCV_${component}_LIBRARY})
endforeach()
add_library(orbis_opencv INTERFACE)
target_include_directories(orbis_opencv SYSTEM INTERFACE ${OpenCV_INCLUDE_DIR})
target_link_libraries(orbis_opencv INTERFACE ${ORBIS_OPENCV_LIBS})
add_library(orbis::opencv ALIAS orbis_opencv)
# OpenCV's DNN module: only the appearance module's "onnx" descriptor uses it.
find_library(OpenCV_dnn_LIBRARY opencv_dnn REQUIRED)
add_library(orbis_opencv_dnn INTERFACE)
target_link_libraries(orbis_opencv_dnn INTERFACE orbis_opencv ${OpenCV_dnn_LIBRARY})
add_library(orbis::opencv_dnn ALIAS orbis_opencv_dnn)

# Debian ships only a Find module for GeographicLib, in its own share folder.
list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)
find_package(GeographicLib REQUIRED)
if(NOT TARGET orbis::geographiclib)
  add_library(orbis_geographiclib INTERFACE)
  target_include_directories(orbis_geographiclib SYSTEM INTERFACE ${GeographicLib_INCLUDE_DIRS})
  target_link_libraries(orbis_geographiclib INTERFACE ${GeographicLib_LIBRARIES})
  add_library(orbis::geographiclib ALIAS orbis_geographiclib)
endif()

# libexif for EXIF GPS of photo folders (no CMake config in Debian).
find_path(EXIF_INCLUDE_DIR libexif/exif-data.h REQUIRED)
find_library(EXIF_LIBRARY exif REQUIRED)
add_library(orbis_exif INTERFACE)
target_include_directories(orbis_exif SYSTEM INTERFACE ${EXIF_INCLUDE_DIR})
target_link_libraries(orbis_exif INTERFACE ${EXIF_LIBRARY})
add_library(orbis::exif ALIAS orbis_exif)
find_package(Ceres REQUIRED)

# OctoMap (its CMake config defines the imported targets octomap and octomath; mrpt::maps does
# not pass them on).
find_package(octomap REQUIRED)
add_library(orbis_octomap INTERFACE)
target_include_directories(orbis_octomap SYSTEM INTERFACE ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(orbis_octomap INTERFACE octomap octomath)
add_library(orbis::octomap ALIAS orbis_octomap)
