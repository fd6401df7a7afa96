// Per-surfel projection for the native CPU backend (see project_cpu.cpp and ../semantics.md).
#pragma once

#include <torch/extension.h>

#include <vector>

// Returns {transforms [N, 3, 3], means2d [N, 2], depths [N], normals [N, 3], rects [N, 4] int32,
// radii [N] int32}.
std::vector<torch::Tensor> project_forward(
    torch::Tensor means,
    torch::Tensor quats,
    torch::Tensor scales,
    torch::Tensor opacities,
    torch::Tensor world_to_camera,
    torch::Tensor K,
    torch::Tensor screen_offset,
    int64_t width,
    int64_t height,
    double near,
    double far,
    double alpha_min,
    double lowpass_radius_px,
    int64_t num_threads);

// Returns {d means [N, 3], d quats [N, 4], d scales [N, 2], d screen_offset [N, 2]}.
std::vector<torch::Tensor> project_backward(
    torch::Tensor means,
    torch::Tensor quats,
    torch::Tensor scales,
    torch::Tensor world_to_camera,
    torch::Tensor K,
    torch::Tensor screen_offset,
    torch::Tensor g_transforms,
    torch::Tensor g_means2d,
    torch::Tensor g_depths,
    torch::Tensor g_normals,
    int64_t num_threads);
