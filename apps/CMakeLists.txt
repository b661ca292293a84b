add_executable(moodflow moodflow/main.cpp moodflow/commands.cpp moodflow/keymorphs.cpp moodflow/headmotion.cpp moodflow/train.cpp)
find_package(tomlplusplus REQUIRED)
target_include_directories(moodflow PRIVATE ${PROJECT_SOURCE_DIR}/nodes)
target_link_libraries(moodflow PRIVATE moodflow_nodes moodflow_engine CLI11::CLI11 fmt::fmt spdlog::spdlog tomlplusplus::tomlplusplus)
