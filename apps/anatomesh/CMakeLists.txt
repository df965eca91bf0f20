file(GLOB cmd_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/commands/*.cpp)
add_executable(anatomesh ${cmd_srcs})
target_include_directories(anatomesh PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
get_property(app_libs GLOBAL PROPERTY ANATOMESH_MODULE_TARGETS)
target_link_libraries(anatomesh PRIVATE ${app_libs} CLI11::CLI11 fmt::fmt nlohmann_json::nlohmann_json)
anatomesh_warnings(anatomesh)
install(TARGETS anatomesh)
