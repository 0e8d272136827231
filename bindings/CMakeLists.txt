# The Python extension gyrocal._core: pybind11 over the C API, linked statically so the
# wheel carries one self-contained module.
find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)

pybind11_add_module(_core MODULE core_module.cpp)
target_link_libraries(_core PRIVATE gyrocal_static)
target_compile_options(_core PRIVATE -Wall -Wextra)
install(TARGETS _core LIBRARY DESTINATION gyrocal)
