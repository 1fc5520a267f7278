cmake_minimum_required(VERSION 3.18)
project(hairusd_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(Threads REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# The core: one folder per concern; only src/bindings includes nanobind.
file(GLOB CORE_SOURCES CONFIGURE_DEPENDS
  src/curves/*.cpp src/bake/*.cpp src/tessellate/*.cpp src/shading/*.cpp
  src/raster/*.cpp src/common/*.cpp src/filters/*.cpp src/image/*.cpp src/shadow/*.cpp)
add_library(hairusd_core_lib STATIC ${CORE_SOURCES})
target_include_directories(hairusd_core_lib PUBLIC src)
set_target_properties(hairusd_core_lib PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_link_libraries(hairusd_core_lib PUBLIC Threads::Threads)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # -O3 without -ffast-math: the hard cases need NaN and inf to behave. -fno-trapping-math and
  # -fno-math-errno change no value (no reassociation, no contraction): they let the compiler turn
  # branches into selects and inline sqrt, so that the shading's batch loops vectorise.
  target_compile_options(hairusd_core_lib PRIVATE -O3 -fno-trapping-math -fno-math-errno -Wall -Wextra)
endif()

file(GLOB BINDING_SOURCES CONFIGURE_DEPENDS src/bindings/*.cpp)
# -DHAIRUSD_PROFILE=ON keeps the symbols (nanobind strips release modules) for perf/callgrind
option(HAIRUSD_PROFILE "keep symbols and frame pointers for profiling" OFF)
if(HAIRUSD_PROFILE)
  nanobind_add_module(_core NB_STATIC NOSTRIP ${BINDING_SOURCES})
  target_compile_options(hairusd_core_lib PRIVATE -g -fno-omit-frame-pointer)
else()
  nanobind_add_module(_core NB_STATIC ${BINDING_SOURCES})
endif()
target_link_libraries(_core PRIVATE hairusd_core_lib)
install(TARGETS _core LIBRARY DESTINATION hairusd)

# The console script's entry point sits beside the package: it blocks SIGINT and SIGTERM before
# `import hairusd` (usd-core's import) can be interrupted (hairusd_launch.py).
install(FILES hairusd_launch.py DESTINATION .)

# The codeless schema plugin ships inside the package.
install(FILES schemas/schema.usda schemas/generatedSchema.usda schemas/plugInfo.json
        DESTINATION hairusd/schemas)

# The sample stages ship too: `hairusd render` with no stage draws the bundled default.
install(DIRECTORY sample_stages/ DESTINATION hairusd/sample_stages
        PATTERN "bench_*" EXCLUDE PATTERN "*.exr" EXCLUDE PATTERN "*.png" EXCLUDE PATTERN "README*" EXCLUDE)
