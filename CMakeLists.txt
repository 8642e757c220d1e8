cmake_minimum_required(VERSION 3.22)
project(hanimface VERSION 0.1.0 LANGUAGES CXX)
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(HANIMFACE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(HANIMFACE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(HANIMFACE_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(HANIMFACE_BUILD_EXPERIMENTS "Build the research programs of experiments/ (measurements behind docs/codec.md)" OFF)
option(HANIMFACE_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; combine with HANIMFACE_SANITIZE)" OFF)
option(HANIMFACE_NATIVE "Optimise for this machine's processor (-march=native without AVX-512): Eigen then uses AVX2/FMA; programs linking the library get the same flags" ON)

add_compile_options(-Wall -Wextra -Wshadow -pedantic)
if(HANIMFACE_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag("-march=native -mno-avx512f" HANIMFACE_HAS_MARCH_NATIVE)
  if(HANIMFACE_HAS_MARCH_NATIVE)
    # AVX-512 adds little for these matrix sizes and GCC 12 warns inside its intrinsics headers.
    # The flags reach everything that links the library (target_compile_options below): Eigen's
    # alignment, and so the layout of the types at the interfaces, follows the instruction set.
    set(HANIMFACE_ARCH_FLAGS -march=native -mno-avx512f)
  endif()
endif()
if(HANIMFACE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

if(HANIMFACE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "HANIMFACE_FUZZ needs clang (libFuzzer): configure with CXX=clang++")
  endif()
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TinyGLTF REQUIRED)
find_package(meshoptimizer REQUIRED)
find_package(pugixml REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(Threads REQUIRED)
# nanoflann (Debian libnanoflann-dev) is one header without a CMake package.
find_path(NANOFLANN_INCLUDE_DIR nanoflann.hpp REQUIRED)

# One library, one source per algorithm area; the folders follow the data flow.
file(GLOB_RECURSE HANIMFACE_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/hanimface/*.cpp)
file(GLOB HANIMFACE_EMBEDDED CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/data/embedded/*)
set(HANIMFACE_EMBEDDED_CPP ${PROJECT_BINARY_DIR}/generated/embedded_data.cpp)
add_custom_command(OUTPUT ${HANIMFACE_EMBEDDED_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${HANIMFACE_EMBEDDED_CPP} "-DINPUTS=${HANIMFACE_EMBEDDED}"
          -P ${PROJECT_SOURCE_DIR}/cmake/embed.cmake
  DEPENDS ${HANIMFACE_EMBEDDED} ${PROJECT_SOURCE_DIR}/cmake/embed.cmake
  COMMENT "Embedding data/embedded")
add_library(hanimface STATIC ${HANIMFACE_SOURCES} ${HANIMFACE_EMBEDDED_CPP})
if(HANIMFACE_FUZZ)
  # Coverage instrumentation on the readers the fuzz targets drive (and on the targets), not on the
  # numerical code: comparison tracing in the solvers' inner loops made the sanitizer build's tests
  # several times slower, and guides no reader's fuzzing. Only the fuzz targets link libFuzzer's
  # main; the tests and the CLI of the same build run as usual (the sanitizer runtime provides the
  # coverage hooks).
  file(GLOB HANIMFACE_READER_SOURCES CONFIGURE_DEPENDS
       ${PROJECT_SOURCE_DIR}/src/hanimface/io/*.cpp ${PROJECT_SOURCE_DIR}/src/hanimface/gltf/*.cpp
       ${PROJECT_SOURCE_DIR}/src/hanimface/hanim/*.cpp ${PROJECT_SOURCE_DIR}/src/hanimface/core/*.cpp
       ${PROJECT_SOURCE_DIR}/src/hanimface/catalog/*.cpp ${PROJECT_SOURCE_DIR}/src/hanimface/formats/*.cpp
       ${PROJECT_SOURCE_DIR}/src/hanimface/tracking/*.cpp)
  list(APPEND HANIMFACE_READER_SOURCES
       ${PROJECT_SOURCE_DIR}/src/hanimface/expression/model_io.cpp ${PROJECT_SOURCE_DIR}/src/hanimface/eval/retarget_eval.cpp
       ${PROJECT_SOURCE_DIR}/src/hanimface/mesh/mesh.cpp ${PROJECT_SOURCE_DIR}/src/hanimface/mesh/weld.cpp
       ${PROJECT_SOURCE_DIR}/src/hanimface/mesh/blendshapes.cpp)
  set_source_files_properties(${HANIMFACE_READER_SOURCES}
                              PROPERTIES COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
endif()
add_library(hanimface::hanimface ALIAS hanimface)
target_compile_options(hanimface PUBLIC ${HANIMFACE_ARCH_FLAGS})
target_include_directories(hanimface PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_include_directories(hanimface SYSTEM PRIVATE /usr/include/stb ${NANOFLANN_INCLUDE_DIR})
# The tracker's node scripts are found beside the executable, through HANIMFACE_TRACKER_DIR, or
# in this source tree (tracker/).
target_compile_definitions(hanimface PRIVATE HANIMFACE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The include layering (README, Layout): checked on every build, before the library compiles.
add_custom_target(hanimface_layers
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR}/src/hanimface -P ${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake
  COMMENT "Checking the include layering of src/hanimface")
add_dependencies(hanimface hanimface_layers)
target_link_libraries(hanimface PUBLIC Eigen3::Eigen fmt::fmt nlohmann_json::nlohmann_json TBB::tbb Threads::Threads
                      PRIVATE TinyGLTF::TinyGLTF meshoptimizer::meshoptimizer pugixml::pugixml stb)

# find_package(hanimface) from an installed tree: the library, its headers, the CLI and the
# viewer's files it copies (hanimfaceConfig.cmake finds the dependencies again).
install(TARGETS hanimface EXPORT hanimfaceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
# Headers shared only between the sources of one area (*_internal.hpp) are not part of the API.
install(DIRECTORY ${PROJECT_SOURCE_DIR}/src/hanimface DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} FILES_MATCHING PATTERN "*.hpp"
  PATTERN "*_internal.hpp" EXCLUDE)
install(EXPORT hanimfaceTargets NAMESPACE hanimface:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hanimface)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/hanimfaceConfig.cmake.in
  ${PROJECT_BINARY_DIR}/hanimfaceConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hanimface)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/hanimfaceConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/hanimfaceConfig.cmake ${PROJECT_BINARY_DIR}/hanimfaceConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hanimface)
export(EXPORT hanimfaceTargets NAMESPACE hanimface:: FILE ${PROJECT_BINARY_DIR}/hanimfaceTargets.cmake)

file(GLOB HANIMFACE_CLI_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/cli/*.cpp)
add_executable(hanimface_cli ${HANIMFACE_CLI_SOURCES})
set_target_properties(hanimface_cli PROPERTIES OUTPUT_NAME hanimface)
target_link_libraries(hanimface_cli PRIVATE hanimface CLI11::CLI11)
# The viewer `hanimface view` copies: viewer/ and its three.js (viewer/node_modules), beside the executable.
add_custom_target(viewer_assets ALL
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR}/viewer -DDST=${PROJECT_BINARY_DIR}/viewer
          -P ${PROJECT_SOURCE_DIR}/cmake/copy_viewer.cmake
  COMMENT "Copying the viewer's files")
add_dependencies(hanimface_cli viewer_assets)
install(TARGETS hanimface_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY ${PROJECT_BINARY_DIR}/viewer DESTINATION ${CMAKE_INSTALL_BINDIR} OPTIONAL)

if(HANIMFACE_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(tinyobjloader REQUIRED)  # the tests and benchmarks compare against it
  file(GLOB HANIMFACE_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/*.cpp)
  add_executable(hanimface_tests ${HANIMFACE_TEST_SOURCES})
  target_link_libraries(hanimface_tests PRIVATE hanimface GTest::gtest GTest::gtest_main tinyobjloader::tinyobjloader
                        TinyGLTF::TinyGLTF meshoptimizer::meshoptimizer)
  include(GoogleTest)
  # CLI tests run the real executable; the path is compiled in so discovery does not need it.
  target_compile_definitions(hanimface_tests PRIVATE HANIMFACE_CLI="$<TARGET_FILE:hanimface_cli>"
                             HANIMFACE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(hanimface_tests hanimface_cli)
  gtest_discover_tests(hanimface_tests DISCOVERY_TIMEOUT 60)
endif()

if(HANIMFACE_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  find_package(tinyobjloader REQUIRED)
  file(GLOB HANIMFACE_BENCH_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/bench/*.cpp)
  foreach(src ${HANIMFACE_BENCH_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE hanimface benchmark::benchmark tinyobjloader::tinyobjloader)
    target_compile_definitions(${name} PRIVATE HANIMFACE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endforeach()
endif()

if(HANIMFACE_BUILD_EXPERIMENTS)
  # Programs that print the measurements behind design choices (docs/codec.md); not benchmarks.
  file(GLOB HANIMFACE_EXPERIMENT_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/experiments/*.cpp)
  foreach(src ${HANIMFACE_EXPERIMENT_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/bench)
    target_link_libraries(${name} PRIVATE hanimface)
    target_compile_definitions(${name} PRIVATE HANIMFACE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endforeach()
endif()

if(HANIMFACE_FUZZ)
  # One target per reader (tests/fuzz/fuzz_<reader>.cpp) and the seed corpus generator;
  # scripts/fuzz.sh builds the corpora and runs them (docs/fuzzing.md).
  file(GLOB HANIMFACE_FUZZ_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_*.cpp)
  foreach(src ${HANIMFACE_FUZZ_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE hanimface)
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer-no-link)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  endforeach()
  add_executable(hanimface_fuzz_seeds ${PROJECT_SOURCE_DIR}/tests/fuzz/make_seeds.cpp)
  target_link_libraries(hanimface_fuzz_seeds PRIVATE hanimface)
endif()
