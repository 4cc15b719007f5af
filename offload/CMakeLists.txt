# The OpenMP target back end (offload/kernels.h). BANYAN_OFFLOAD=nvptx compiles the target
# regions for NVIDIA GPUs with Debian's gcc-12-offload-nvptx (PTX up to sm_80, which the driver
# compiles for newer GPUs); the default, off, compiles them for the host only (-foffload=disable:
# a machine with the offload compiler installed still builds the host-only variant).
add_library(banyan_offload STATIC ${CMAKE_CURRENT_SOURCE_DIR}/kernels.cpp)
target_include_directories(banyan_offload PUBLIC ${CMAKE_SOURCE_DIR}/src ${CMAKE_SOURCE_DIR})
target_link_libraries(banyan_offload PUBLIC OpenMP::OpenMP_CXX)
target_compile_options(banyan_offload PRIVATE -Wall -Wextra)
if(BANYAN_OFFLOAD STREQUAL "nvptx")
  set(BANYAN_OFFLOAD_FLAGS -foffload=nvptx-none "-foffload-options=nvptx-none=-misa=sm_80 -lm" -fcf-protection=none
      -fno-stack-protector)
  target_compile_options(banyan_offload PUBLIC ${BANYAN_OFFLOAD_FLAGS})
  # -fopenmp at the link too: it brings crtoffloadbegin/end (the offload tables) and mkoffload.
  target_link_options(banyan_offload PUBLIC -fopenmp ${BANYAN_OFFLOAD_FLAGS})
  target_compile_definitions(banyan_offload PRIVATE BANYAN_OFFLOAD_TARGET="nvptx-none")
elseif(BANYAN_OFFLOAD STREQUAL "off")
  # (GCC's flag; other compilers offload only when asked, e.g. clang's -fopenmp-targets.)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(banyan_offload PUBLIC -foffload=disable)
    target_link_options(banyan_offload PUBLIC -foffload=disable)
  endif()
else()
  message(FATAL_ERROR "BANYAN_OFFLOAD=${BANYAN_OFFLOAD}: the choices are off and nvptx")
endif()
