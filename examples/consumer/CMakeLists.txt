# A program outside this source tree that links an installed hanimface through find_package.
# scripts/test-install.sh installs the library, copies the README's C++ example here as main.cpp,
# and builds and runs it.
cmake_minimum_required(VERSION 3.22)
project(hanimface_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(hanimface 0.1 REQUIRED)
add_executable(consumer ${CMAKE_CURRENT_BINARY_DIR}/main.cpp)
target_link_libraries(consumer PRIVATE hanimface::hanimface)
