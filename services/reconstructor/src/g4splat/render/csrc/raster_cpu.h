// Entry points of the native CPU rasterizer (bound to Python in bindings.cpp).
//
// The kernels include only the ATen headers they need; the heavy torch/extension.h is confined
// to bindings.cpp, which keeps a fresh build to about a minute.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <vector>

// composite_cpu.cpp -------------------------------------------------------------------------

// Depth order of the visible surfels and their per-tile lists:
// {order [V] int32 surfel ids by centre depth, offsets [tiles + 1] int32, isect [I] int32 ranks}.
std::vector<at::Tensor> bin_surfels(at::Tensor rects, at::Tensor depths, int64_t width, int64_t height, int64_t tile_size);

// Front-to-back compositing: {image [H, W, C], alpha [H, W], depth_sum [H, W], median [H, W],
// distortion [H, W], state [H, W, 4] (T_final, A, D, D2), index [H, W, 2] int32 (last, median)}.
std::vector<at::Tensor> composite_forward(
    at::Tensor means2d, at::Tensor transforms, at::Tensor opacities, at::Tensor channels, at::Tensor rects,
    at::Tensor order, at::Tensor offsets, at::Tensor isect, int64_t width, int64_t height, int64_t tile_size,
    double alpha_min, double alpha_max, double transmittance_min, double median_transmittance,
    double lowpass_inv_sq, double near, int64_t num_threads, bool poison);

// Analytic backward: {d means2d [N, 2], d transforms [N, 3, 3], d opacities [N], d channels [N, C]}.
std::vector<at::Tensor> composite_backward(
    at::Tensor means2d, at::Tensor transforms, at::Tensor opacities, at::Tensor channels, at::Tensor rects,
    at::Tensor order, at::Tensor offsets, at::Tensor isect, at::Tensor state, at::Tensor index,
    at::Tensor g_image, at::Tensor g_alpha, at::Tensor g_depth_sum, at::Tensor g_median, at::Tensor g_distortion,
    int64_t width, int64_t height, int64_t tile_size, double alpha_min, double alpha_max,
    double transmittance_min, double median_transmittance, double lowpass_inv_sq, double near,
    int64_t num_threads, bool poison);

// project_cpu.cpp ---------------------------------------------------------------------------

// Per-surfel projection: {transforms [N, 3, 3], means2d [N, 2], depths [N], normals [N, 3],
// rects [N, 4] int32, radii [N] int32}.
std::vector<at::Tensor> project_forward(
    at::Tensor means, at::Tensor quats, at::Tensor scales, at::Tensor opacities, at::Tensor world_to_camera,
    at::Tensor K, at::Tensor screen_offset, int64_t width, int64_t height, double near, double far,
    double alpha_min, double lowpass_radius_px, int64_t num_threads);

// Its analytic backward: {d means [N, 3], d quats [N, 4], d scales [N, 2], d screen_offset [N, 2]}.
std::vector<at::Tensor> project_backward(
    at::Tensor means, at::Tensor quats, at::Tensor scales, at::Tensor world_to_camera, at::Tensor K,
    at::Tensor screen_offset, at::Tensor g_transforms, at::Tensor g_means2d, at::Tensor g_depths,
    at::Tensor g_normals, int64_t num_threads);

int max_threads();
