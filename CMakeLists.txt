cmake_minimum_required(VERSION 3.18)
project(pesph_engine LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# One extension module holds every scheme: the formulation, kernel, viscosity and conduction are
# runtime enums dispatched to explicit template instantiations (kernels::with_kernel, kernels.hpp, and the formulation and viscosity switches at the end of cpp/src/hydro/density.cpp and force.cpp).
nanobind_add_module(_engine NB_STATIC NOSTRIP
  # the step and its phases (docs/architecture.md)
  cpp/src/engine.cpp
  cpp/src/tree/particles.cpp
  cpp/src/tree/tree.cpp
  cpp/src/hydro/density.cpp
  cpp/src/hydro/viscosity_cd10.cpp
  cpp/src/hydro/force.cpp
  cpp/src/integration/timestep.cpp
  cpp/src/integration/health.cpp
  cpp/src/integration/frame.cpp
  cpp/src/gravity/gravity.cpp
  cpp/src/gravity/cosmology.cpp
  cpp/src/gravity/pm_mesh.cpp
  cpp/src/gravity/external_potential.cpp
  # subgrid seam: lifecycle, neighbour primitives, module registry and modules
  cpp/src/subgrid/lifecycle.cpp
  cpp/src/subgrid/neighbours.cpp
  cpp/src/subgrid/module.cpp
  cpp/src/subgrid/lifecycle_test.cpp
  cpp/src/subgrid/star_formation.cpp
  cpp/src/subgrid/winds.cpp
  cpp/src/subgrid/fof.cpp
  cpp/src/subgrid/tracking.cpp
  cpp/src/subgrid/cooling.cpp
  # cooling tables evaluated per particle (pesph.cooling's hot path)
  cpp/src/cooling/tables.cpp
  # domain decomposition: particle migration, the distributed step's ghosts (docs/mpi.md)
  cpp/src/parallel/migrate.cpp
  cpp/src/parallel/ghosts.cpp
  cpp/src/parallel/halo.cpp
  cpp/src/subgrid/enrichment.cpp
  # Python bindings
  cpp/src/bindings/bindings.cpp
  cpp/src/bindings/bindings_gravity.cpp
  cpp/src/bindings/bindings_subgrid.cpp
  cpp/src/bindings/bindings_state.cpp
  cpp/src/bindings/bindings_pm.cpp
  cpp/src/bindings/bindings_analysis.cpp
  cpp/src/bindings/bindings_cooling.cpp
  # analysis hot loops
  cpp/src/analysis/skid.cpp
  cpp/src/analysis/kdtree.cpp
  cpp/src/analysis/projection.cpp
  cpp/src/bindings/bindings_parallel.cpp
)
target_include_directories(_engine PRIVATE cpp/include)
# The PM mesh operations repeat the NumPy reference's floating-point operations in the same order
# (bit-for-bit equal results); no fused multiply-adds there.
set_source_files_properties(cpp/src/gravity/pm_mesh.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
# The same for the cooling rates and the implicit update (agreement with pesph.cooling.model).
set_source_files_properties(cpp/src/cooling/tables.cpp cpp/src/subgrid/cooling.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
target_link_libraries(_engine PRIVATE OpenMP::OpenMP_CXX)
# The engine is built where it runs (pip install . on the user's machine, as SWIFT and GADGET are
# configured), so by default it is tuned to that CPU: -march=native enables AVX-512/AVX2 for the
# vectorised neighbour selection and pair loops (cpp/include/pesph/select.hpp; 2.9x faster per
# SPH step than the portable baseline on the development machine, docs/performance.md). PESPH_NATIVE=OFF builds the portable x86-64
# baseline (scalar fallback paths), e.g. for a binary shared by different machines:
#   pip install . -Ccmake.define.PESPH_NATIVE=OFF
option(PESPH_NATIVE "tune the engine to the build machine's CPU (-march=native)" ON)
target_compile_options(_engine PRIVATE -O3 -fno-math-errno -Wall -Wextra -Wno-unused-parameter)
if(PESPH_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native PESPH_HAS_MARCH_NATIVE)
  if(PESPH_HAS_MARCH_NATIVE)
    target_compile_options(_engine PRIVATE -march=native)
  endif()
endif()

install(TARGETS _engine LIBRARY DESTINATION pesph)
