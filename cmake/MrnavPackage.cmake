# The Debian package (`tools/run package`, docs/install.md): mrnav, mrnavd, the systemd unit, the udev
# rule for /dev/pioneer, the mrnav user and state directory (sysusers.d, tmpfiles.d, made by the
# postinst), /etc/mrnav/mrnavd.toml as a conffile, the scenarios, docs/ and the man pages mrnav(1) and
# mrnavd(8) generated from the programs' --help. Its paths are the install prefix's: build with
# CMAKE_INSTALL_PREFIX=/usr (tools/run does) for a package that puts the programs in /usr/bin and the
# configuration in /etc. Checked by tests/tools/check-package.sh (ctest -L package).

# Man pages from the built programs' own help, so that they cannot drift from it.
find_program(HELP2MAN help2man)
if(HELP2MAN)
  set(man_dir ${CMAKE_BINARY_DIR}/man)
  add_custom_command(
    OUTPUT ${man_dir}/mrnav.1.gz ${man_dir}/mrnavd.8.gz
    COMMAND ${CMAKE_COMMAND} -E make_directory ${man_dir}
    COMMAND ${CMAKE_COMMAND} -E env PATH=$<TARGET_FILE_DIR:mrnav>:$ENV{PATH}
            ${HELP2MAN} --no-info --no-discard-stderr --section=1 --help-option=--help-all
            "--name=primate-inspired robot navigation (optic flow and mental rotation) on Vulkan compute"
            --output=${man_dir}/mrnav.1 mrnav
    COMMAND ${CMAKE_COMMAND} -E env PATH=$<TARGET_FILE_DIR:mrnavd>:$ENV{PATH}
            ${HELP2MAN} --no-info --no-discard-stderr --section=8
            "--name=navigation daemon for a Pioneer 3 (optic flow and mental rotation)"
            --output=${man_dir}/mrnavd.8 mrnavd
    COMMAND gzip -9nf ${man_dir}/mrnav.1 ${man_dir}/mrnavd.8
    DEPENDS mrnav mrnavd
    COMMENT "help2man mrnav(1) mrnavd(8)"
    VERBATIM)
  add_custom_target(mrnav_man_pages ALL DEPENDS ${man_dir}/mrnav.1.gz ${man_dir}/mrnavd.8.gz)
  install(FILES ${man_dir}/mrnav.1.gz DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
  install(FILES ${man_dir}/mrnavd.8.gz DESTINATION ${CMAKE_INSTALL_MANDIR}/man8)
else()
  message(STATUS "help2man not found: no man pages (tools/deps.txt has it)")
endif()

install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
if(EXISTS ${PROJECT_SOURCE_DIR}/docs)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR})
endif()

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME mrnav)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "primate-inspired navigation for a Pioneer 3 (optic flow, mental rotation, Vulkan)")
string(CONCAT CPACK_DEBIAN_PACKAGE_DESCRIPTION
  "mrnav drives a Pioneer 3 to a goal it has seen before, from a camera (and a Kinect's depth),\n"
  "with optic flow, egomotion, occupancy grids and line matching computed on a Vulkan GPU (lavapipe on a\n"
  "CPU). mrnavd is the daemon (systemd unit mrnavd.service, robot on /dev/pioneer); mrnav the tool:\n"
  "the simulator, camera calibration, benches.")
set(MRNAV_PACKAGE_MAINTAINER "mrnav developers <mrnav@localhost>" CACHE STRING "The package's Maintainer field")
set(CPACK_DEBIAN_PACKAGE_MAINTAINER ${MRNAV_PACKAGE_MAINTAINER})
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_PACKAGING_INSTALL_PREFIX ${CMAKE_INSTALL_PREFIX})
# Absolute destinations (/etc/mrnav) go into the package's tree, never this machine's /etc.
set(CPACK_SET_DESTDIR ON)
set(CPACK_STRIP_FILES ON)
# The libraries' packages, found by dpkg-shlibdeps from the binaries; the Vulkan loader, which
# vulkan_raii.hpp opens at run time (so dpkg-shlibdeps cannot see it); systemd for the sysusers and
# tmpfiles the postinst runs. lavapipe is the Vulkan device where the robot's computer has no GPU.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "libvulkan1, systemd")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "mesa-vulkan-drivers")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "libfreenect-bin, vulkan-tools")
configure_file(${CMAKE_CURRENT_LIST_DIR}/debian/conffiles.in ${CMAKE_BINARY_DIR}/debian/conffiles @ONLY)
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${CMAKE_BINARY_DIR}/debian/conffiles ${CMAKE_CURRENT_LIST_DIR}/debian/postinst
    ${CMAKE_CURRENT_LIST_DIR}/debian/prerm ${CMAKE_CURRENT_LIST_DIR}/debian/postrm)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
set(CPACK_PACKAGE_DIRECTORY ${CMAKE_BINARY_DIR})
include(CPack)
