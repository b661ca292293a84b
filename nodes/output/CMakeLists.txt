# Outputs (the product's sinks): files and network senders for avatar apps. liblo for OSC (VMC protocol).
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBLO REQUIRED IMPORTED_TARGET liblo)
target_link_libraries(moodflow_nodes PUBLIC PkgConfig::LIBLO)
moodflow_add_nodes(
  csv_writer.cpp
  vmc_sender.cpp
)
