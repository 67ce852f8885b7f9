cmake_minimum_required(VERSION 3.25)
project(sgbounce VERSION 0.1.0 LANGUAGES CXX)

# sgbounce: all-frequency environment lighting with one-bounce indirect illumination from
# spherical Gaussians and per-vertex PCA distance maps (Furuya & Iwasaki, after Wang et al. 2009).
# Every dependency comes from a Debian 12 package (tools/scripts/setup.sh installs them); nothing is
# vendored or downloaded at build time.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(SGB_BUILD_TESTS "Build the ctest suite" ON)

find_package(Vulkan 1.3 REQUIRED)
find_package(glm REQUIRED CONFIG)
find_package(embree 3 REQUIRED CONFIG)
find_package(TinyGLTF REQUIRED CONFIG)
find_package(nlohmann_json 3 REQUIRED CONFIG)
find_package(OpenImageIO REQUIRED CONFIG)
# Debian 12's libopenimageio-dev exports /usr/include/opencv4 as an include directory without
# depending on libopencv-dev, and CMake refuses a missing imported include path: drop it.
# (Its Imath dependency also prints a harmless note about the missing Python bindings.)
foreach(prop INTERFACE_INCLUDE_DIRECTORIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES)
  get_target_property(dirs OpenImageIO::OpenImageIO ${prop})
  if(dirs)
    list(FILTER dirs EXCLUDE REGEX "opencv4")
    set_target_properties(OpenImageIO::OpenImageIO PROPERTIES ${prop} "${dirs}")
  endif()
endforeach()
find_package(CLI11 REQUIRED CONFIG)
find_package(fmt REQUIRED CONFIG)
find_program(GLSLANG_VALIDATOR glslangValidator REQUIRED)
find_program(SPIRV_VAL spirv-val REQUIRED)

# -Wno-missing-field-initializers: `VkFooInfo info{VK_STRUCTURE_TYPE_FOO}` zero-fills the rest on purpose.
add_compile_options(-Wall -Wextra -Wpedantic -Werror=return-type -Wno-missing-field-initializers)

include(cmake/Shaders.cmake)

add_subdirectory(shaders)
add_subdirectory(engine)
add_subdirectory(bake)
add_subdirectory(tools)

if(SGB_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
