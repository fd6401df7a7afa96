// Python bindings of the native CPU rasterizer (see raster_cpu.h).
#include <torch/python.h>

#include "raster_cpu.h"

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
    m.doc() = "g4splat: native CPU rasterizer for 2D Gaussian surfels (see ../semantics.md)";
    m.def("bin_surfels", &bin_surfels, "depth order of visible surfels and per-tile lists");
    m.def("forward", &composite_forward, "composite surfels front to back");
    m.def("backward", &composite_backward, "analytic backward of forward");
    m.def("project_forward", &project_forward, "per-surfel projection and coverage boxes");
    m.def("project_backward", &project_backward, "analytic backward of project_forward");
    m.def("max_threads", &max_threads, "OpenMP threads available");
}
