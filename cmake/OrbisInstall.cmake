# Installed layout (relocatable: the program finds its data relative to itself, see core::dataDir):
#   bin/orbis
#   share/orbis/{config,vocab,grabber}/   shipped configs, the vocabulary, rawlog-grabber templates
#   share/orbis/rawlogs/                  the bundled sample log and the simulator scenarios
#   share/doc/orbis/                      README and doc/
# The build tree gets the same share/orbis as links into the sources, so build/bin/orbis finds it the
# same way and no source path is compiled into the program.
include(GNUInstallDirs)

set(ORBIS_DATA_SUBDIRS config vocab grabber)
set(_data ${PROJECT_BINARY_DIR}/share/orbis)
file(MAKE_DIRECTORY ${_data})
foreach(sub ${ORBIS_DATA_SUBDIRS})
  if(EXISTS ${PROJECT_SOURCE_DIR}/share/orbis/${sub})
    file(CREATE_LINK ${PROJECT_SOURCE_DIR}/share/orbis/${sub} ${_data}/${sub} SYMBOLIC)
  endif()
endforeach()
file(CREATE_LINK ${PROJECT_SOURCE_DIR}/rawlogs ${_data}/rawlogs SYMBOLIC)
# The dataset extracts, for the bench and tests of this tree only (never installed).
file(CREATE_LINK ${ORBIS_DATASETS_DIR} ${_data}/datasets SYMBOLIC)

install(TARGETS orbis RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
foreach(sub ${ORBIS_DATA_SUBDIRS})
  install(DIRECTORY share/orbis/${sub} DESTINATION ${CMAKE_INSTALL_DATADIR}/orbis)
endforeach()
install(DIRECTORY rawlogs/ DESTINATION ${CMAKE_INSTALL_DATADIR}/orbis/rawlogs
        PATTERN "*.py" EXCLUDE)
install(FILES README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY doc/ DESTINATION ${CMAKE_INSTALL_DOCDIR})

# cpack -G DEB (or TGZ) in the build folder: a Debian package whose dependencies dpkg-shlibdeps finds.
set(CPACK_PACKAGE_NAME orbis)
set(CPACK_PACKAGE_VENDOR "Orbis")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Visual SLAM with GPS assistance for MRPT rawlogs")
set(CPACK_PACKAGE_CONTACT "orbis@localhost")
set(CPACK_GENERATOR "TGZ;DEB")
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_STRIP_FILES ON)
include(CPack)
