# Installs the library, the header, a CMake package (find_package(gyrocal CONFIG)) and a
# pkg-config file.
include(CMakePackageConfigHelpers)

install(TARGETS gyrocal gyrocal_static EXPORT gyrocalTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${CMAKE_CURRENT_SOURCE_DIR}/libgyrocal/include/gyrocal/gyrocal.h
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/gyrocal)

set(GYROCAL_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/gyrocal)
install(EXPORT gyrocalTargets NAMESPACE gyrocal:: DESTINATION ${GYROCAL_CMAKE_DIR})
configure_package_config_file(${CMAKE_CURRENT_SOURCE_DIR}/cmake/gyrocalConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/gyrocalConfig.cmake INSTALL_DESTINATION ${GYROCAL_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/gyrocalConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/gyrocalConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/gyrocalConfigVersion.cmake DESTINATION ${GYROCAL_CMAKE_DIR})

# The .pc file locates the prefix relative to itself, so an install moved or made with
# `cmake --install --prefix` still works.
file(RELATIVE_PATH GYROCAL_PC_TO_PREFIX "/prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/prefix")
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/cmake/gyrocal.pc.in ${CMAKE_CURRENT_BINARY_DIR}/gyrocal.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/gyrocal.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/cmake/gyrocal-static.pc.in
  ${CMAKE_CURRENT_BINARY_DIR}/gyrocal-static.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/gyrocal-static.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
