cmake_minimum_required(VERSION 3.22)
project(ssmm_symgen LANGUAGES CXX)

# Pinocchio, CasADi and Boost all come from the Python wheels of the build environment
# (pin, libpinocchio, casadi, cmeel-boost, cmeel-eigen); see pyproject.toml.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
execute_process(
  COMMAND ${Python3_EXECUTABLE} -c "import os, casadi, pinocchio; print(pinocchio.__file__.split('cmeel.prefix')[0] + 'cmeel.prefix'); print(os.path.dirname(casadi.__file__))"
  OUTPUT_VARIABLE _paths OUTPUT_STRIP_TRAILING_WHITESPACE)
string(REPLACE "\n" ";" _paths "${_paths}")
list(GET _paths 0 CMEEL_PREFIX)
list(GET _paths 1 CASADI_DIR)
message(STATUS "cmeel prefix: ${CMEEL_PREFIX}; casadi: ${CASADI_DIR}")

add_executable(ssmm-symgen main.cpp aba.cpp rnea.cpp crba.cpp kinematics.cpp parametric.cpp)
set_target_properties(ssmm-symgen PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
target_compile_definitions(ssmm-symgen PRIVATE
  BOOST_MPL_LIMIT_LIST_SIZE=30 BOOST_MPL_LIMIT_VECTOR_SIZE=30 BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
  BOOST_FUSION_INVOKE_MAX_ARITY=12 PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION)
target_include_directories(ssmm-symgen SYSTEM PRIVATE
  ${CMEEL_PREFIX}/include ${CMEEL_PREFIX}/include/eigen3 ${CASADI_DIR}/include)
target_link_directories(ssmm-symgen PRIVATE ${CMEEL_PREFIX}/lib ${CASADI_DIR})
target_link_libraries(ssmm-symgen PRIVATE casadi pinocchio_default boost_serialization)
# Optimisation does not matter here: the program runs once per model to build expression
# graphs, and -O0 keeps the template-heavy build within minutes on two cores.
target_compile_options(ssmm-symgen PRIVATE -O0 -g0)

# Installed into the environment's scripts folder (found at run time through sysconfig), so that
# both regular and editable installs find it.
install(TARGETS ssmm-symgen RUNTIME DESTINATION ${SKBUILD_SCRIPTS_DIR})
install(FILES ${CMAKE_CURRENT_SOURCE_DIR}/../../urdf/ssmm.urdf DESTINATION ssmm_pin/data)
