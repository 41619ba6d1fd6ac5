# The native CPU kernels of jaxplan (exact A*, APF / hybrid rollouts), built by scikit-build-core
# into the wheel as jaxplan/native/libjaxplan_native.so. The library holds XLA FFI handlers
# (no Python C API): it is loaded with ctypes and registered with jax.ffi at first use, so one
# build serves every Python version (the wheel is tagged py3-none-<platform>).
#
#   pip install .                       # compiles the kernels (needs a C++17 compiler)
#   JAXPLAN_PURE_JAX=1 pip install .    # no kernels on purpose: the JAX engine everywhere
cmake_minimum_required(VERSION 3.18)
project(jaxplan LANGUAGES NONE)

include(CheckLanguage)
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  # NOTICE prints the line as it is (an error message would be wrapped over several lines)
  message(NOTICE
    "jaxplan: no C++ compiler found for the native kernels (install g++ or clang++, or set CXX); "
    "to install without them on purpose (the JAX engine on every backend), set JAXPLAN_PURE_JAX=1")
  message(FATAL_ERROR "jaxplan: no C++ compiler (see the line above)")
endif()
enable_language(CXX)
# the optimisation flags are the target's own (below), whatever the build type
set(CMAKE_CXX_FLAGS_RELEASE "")
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-g")

# The XLA FFI headers that jaxlib ships (jax.ffi.include_dir()). The build requirements pin the
# lowest supported jaxlib, so the handlers speak the oldest FFI API version in the range.
find_package(Python COMPONENTS Interpreter REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import importlib.util, os; s = importlib.util.find_spec('jaxlib'); print(os.path.join(s.submodule_search_locations[0], 'include'))"
  OUTPUT_VARIABLE XLA_FFI_INCLUDE_DIR
  OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _jaxlib_found)
if(NOT _jaxlib_found EQUAL 0 OR NOT EXISTS "${XLA_FFI_INCLUDE_DIR}/xla/ffi/api/ffi.h")
  message(FATAL_ERROR "jaxplan: the XLA FFI headers of jaxlib were not found (is jaxlib installed in the build environment?)")
endif()
message(STATUS "jaxplan: XLA FFI headers from ${XLA_FFI_INCLUDE_DIR}")

# The layout the kernels share with the Python side (status codes, lane rows, parameter order,
# limits), generated from the one definition in jaxplan/native/layout.py (standard library only)
set(JAXPLAN_GENERATED "${CMAKE_CURRENT_BINARY_DIR}/generated")
add_custom_command(
  OUTPUT "${JAXPLAN_GENERATED}/jaxplan_layout.h"
  COMMAND "${CMAKE_COMMAND}" -E make_directory "${JAXPLAN_GENERATED}"
  COMMAND "${Python_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/jaxplan/native/layout.py"
          "${JAXPLAN_GENERATED}/jaxplan_layout.h"
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/jaxplan/native/layout.py"
  COMMENT "jaxplan: the kernels' layout header from jaxplan/native/layout.py"
  VERBATIM)

find_package(Threads REQUIRED)
add_library(jaxplan_native MODULE jaxplan/native/astar.cc jaxplan/native/apf.cc jaxplan/native/apf_avx2.cc
            jaxplan/native/apf_avx512.cc jaxplan/native/close.cc jaxplan/native/trajectory.cc
            "${JAXPLAN_GENERATED}/jaxplan_layout.h")
target_include_directories(jaxplan_native PRIVATE "${JAXPLAN_GENERATED}")
set_target_properties(jaxplan_native PROPERTIES PREFIX "lib" SUFFIX ".so" OUTPUT_NAME jaxplan_native)
target_compile_features(jaxplan_native PRIVATE cxx_std_17)
set_target_properties(jaxplan_native PROPERTIES CXX_EXTENSIONS OFF)
target_include_directories(jaxplan_native SYSTEM PRIVATE "${XLA_FFI_INCLUDE_DIR}")
target_link_libraries(jaxplan_native PRIVATE Threads::Threads)
# -O2 whatever the build type; -ffp-contract=off: the compiler never fuses a * b + c into an FMA
# (the A* priorities and every APF product must round like the JAX engine's, bit for bit); no
# -ffast-math and no -march=native (a wheel runs on other machines of the same architecture).
if(MSVC)
  target_compile_options(jaxplan_native PRIVATE /O2 /fp:precise)
else()
  target_compile_options(jaxplan_native PRIVATE -O2 -ffp-contract=off)
  # the rollouts' vector forms alone may use AVX2 (8 lanes) and AVX-512 (16 lanes), each chosen
  # at run time, never FMA (-ffp-contract=off above; no -mfma); elsewhere, or with a compiler
  # that lacks the flags, those files compile to stubs
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64|i[3-6]86)$")
    set_source_files_properties(jaxplan/native/apf_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2")
    include(CheckCXXCompilerFlag)
    check_cxx_compiler_flag("-mavx512f -mavx512dq -mavx512bw -mavx512vl" JAXPLAN_HAVE_AVX512_FLAGS)
    if(JAXPLAN_HAVE_AVX512_FLAGS)
      set_source_files_properties(jaxplan/native/apf_avx512.cc PROPERTIES
                                  COMPILE_OPTIONS "-mavx512f;-mavx512dq;-mavx512bw;-mavx512vl")
    endif()
  endif()
endif()
# JAXPLAN_SANITIZE=ON (make test-sanitize): AddressSanitizer and UndefinedBehaviorSanitizer, every
# report fatal, frame pointers kept for the reports' stacks. The library is loaded into a Python
# that is not built with them, so the ASan runtime must be preloaded (LD_PRELOAD; the Makefile
# asks the compiler where it is) and the library named by $JAXPLAN_NATIVE_LIB.
option(JAXPLAN_SANITIZE "build the kernels with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(JAXPLAN_SANITIZE)
  if(MSVC)
    message(FATAL_ERROR "jaxplan: JAXPLAN_SANITIZE needs gcc or clang")
  endif()
  set(_jaxplan_san -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g)
  target_compile_options(jaxplan_native PRIVATE ${_jaxplan_san})
  target_link_options(jaxplan_native PRIVATE -fsanitize=address,undefined)
endif()
install(TARGETS jaxplan_native LIBRARY DESTINATION jaxplan/native)
