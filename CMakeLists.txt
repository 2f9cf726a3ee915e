# One extension module, celhair._core, built from the C++ beside the Python it serves:
# celhair/cpp (module entry, shared helpers), procedurals/cpp, render/cpp, sim/cpp, tracking/cpp.
cmake_minimum_required(VERSION 3.18...3.31)
project(celhair LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(Threads REQUIRED)

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

find_package(embree 3 CONFIG QUIET)
if(NOT embree_FOUND)
  message(FATAL_ERROR
    "celhair needs Embree 3: install Debian's package with `apt-get install libembree-dev`, "
    "or point CMake at another Embree 3 with -Ccmake.define.embree_DIR=/path/to/lib/cmake/embree-3.x")
endif()

file(GLOB CELHAIR_SOURCES CONFIGURE_DEPENDS
  "${CMAKE_SOURCE_DIR}/celhair/cpp/*.cpp"
  "${CMAKE_SOURCE_DIR}/procedurals/cpp/*.cpp"
  "${CMAKE_SOURCE_DIR}/render/cpp/*.cpp"
  "${CMAKE_SOURCE_DIR}/sim/cpp/*.cpp"
  "${CMAKE_SOURCE_DIR}/tracking/cpp/*.cpp")

nanobind_add_module(_core NB_STATIC ${CELHAIR_SOURCES})
target_include_directories(_core PRIVATE "${CMAKE_SOURCE_DIR}")
target_compile_options(_core PRIVATE -O3 -Wall -Wextra -Wno-unused-parameter)
target_link_libraries(_core PRIVATE embree Threads::Threads)
# The simulator's spring loops vectorise only when sqrt need not set errno; its lane vectors
# (sim/cpp/lane_batch.hpp) never cross a call, so GCC's ABI note about them does not apply.
set_source_files_properties("${CMAKE_SOURCE_DIR}/sim/cpp/system.cpp" "${CMAKE_SOURCE_DIR}/sim/cpp/bind_sim.cpp" PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-Wno-psabi")

# The packet box query's eight-lane clip, run only where the CPU has AVX2 (the rest of
# the module stays baseline x86-64, so it loads on any farm worker); this file defines
# that one function and nothing else (render/cpp/box_clip_lanes.hpp). -mavx2 alone, not
# -mfma: with FMA, GCC would contract a * b + c and its intervals would no longer match the
# four-lane clip's bit for bit (tests/render/test_packet_boxes.py).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  set_source_files_properties("${CMAKE_SOURCE_DIR}/render/cpp/box_clip_avx2.cpp" PROPERTIES COMPILE_OPTIONS "-mavx2")
endif()

install(TARGETS _core LIBRARY DESTINATION celhair)
