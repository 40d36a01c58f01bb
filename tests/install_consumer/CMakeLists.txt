# A project outside rigsolve's tree: proves find_package(rigsolve) + rigsolve::rigsolve work from an install.
cmake_minimum_required(VERSION 3.20)
project(rigsolve_consumer LANGUAGES CXX)
find_package(rigsolve REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE rigsolve::rigsolve)
