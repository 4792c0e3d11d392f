# Shipped configuration: the daemon's documented default, its systemd unit, the udev rule for the robot's
# serial adapter, the mrnav user and state directory, and the simulator scenarios.
file(GLOB scenario_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/scenarios/*.toml)
install(FILES ${scenario_files} DESTINATION ${CMAKE_INSTALL_DATADIR}/mrnav/scenarios)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/mrnavd.toml)
  # /etc/mrnav with the prefix /usr (the package), <prefix>/etc/mrnav otherwise.
  install(FILES mrnavd.toml DESTINATION ${CMAKE_INSTALL_FULL_SYSCONFDIR}/mrnav)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/mrnavd.service)
  # The unit in the sources names the paths of the prefix /usr/local; the installed one names this
  # build's prefix (/usr/bin/mrnavd --config /etc/mrnav/mrnavd.toml in the package).
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mrnavd.service)
  file(READ mrnavd.service unit)
  string(REPLACE "/usr/local/etc/" "${CMAKE_INSTALL_FULL_SYSCONFDIR}/" unit "${unit}")
  string(REPLACE "/usr/local/bin/" "${CMAKE_INSTALL_FULL_BINDIR}/" unit "${unit}")
  string(REPLACE "/usr/local/share/doc/mrnav/" "${CMAKE_INSTALL_FULL_DOCDIR}/" unit "${unit}")
  string(REPLACE "/usr/local/" "${CMAKE_INSTALL_PREFIX}/" unit "${unit}")
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/installed/mrnavd.service "${unit}")
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/installed/mrnavd.service DESTINATION lib/systemd/system)
endif()
install(FILES 99-pioneer.rules DESTINATION lib/udev/rules.d)
install(FILES mrnav.sysusers DESTINATION lib/sysusers.d RENAME mrnav.conf)
install(FILES mrnav.tmpfiles DESTINATION lib/tmpfiles.d RENAME mrnav.conf)
