# One folder per capability; each adds its node files to the OBJECT library moodflow_nodes with
# moodflow_add_nodes(file.cpp ...). A new node is one new file plus one name there.
add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(tracking)
add_subdirectory(bilinear)
add_subdirectory(retarget)
add_subdirectory(headmotion)
add_subdirectory(retime)
add_subdirectory(output)
