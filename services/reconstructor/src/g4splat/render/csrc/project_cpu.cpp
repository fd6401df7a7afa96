// Per-surfel projection of 2D Gaussian surfels, fused, with its analytic backward.
//
// The same maths as projection.py (its readable twin, which the torch backend uses): ray
// transforms M = K [s_u t_u, s_v t_v, p_c], projected centres, depths, camera-facing normals,
// and the coverage boxes of semantics.md (computed in double, as projection.py does).

#include "raster_cpu.h"

#include <ATen/Dispatch.h>
#include <ATen/Parallel.h>
#include <ATen/core/Tensor.h>
#include <ATen/ops/empty.h>
#include <ATen/ops/full.h>
#include <ATen/ops/zeros.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace {

constexpr int kPolygonSides = 32;

template <typename T>
struct CameraT {
    T R[9];  // world-to-camera rotation, row-major
    T t[3];
    T K[9];
};

template <typename T>
CameraT<T> read_camera(const at::Tensor& world_to_camera, const at::Tensor& K) {
    const auto w2c = world_to_camera.to(at::kDouble).contiguous();
    const auto k = K.to(at::kDouble).contiguous();
    const double* a = w2c.data_ptr<double>();
    const double* b = k.data_ptr<double>();
    CameraT<T> cam;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
            cam.R[r * 3 + c] = static_cast<T>(a[r * 4 + c]);
            cam.K[r * 3 + c] = static_cast<T>(b[r * 3 + c]);
        }
        cam.t[r] = static_cast<T>(a[r * 4 + 3]);
    }
    return cam;
}

// Rotation from a quaternion (w, x, y, z) normalised here; R[3 * row + col].
template <typename T>
inline void rotation(const T* q, T* qn, T& norm, T* R) {
    norm = std::max(std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), T(1e-12));
    for (int k = 0; k < 4; ++k) {
        qn[k] = q[k] / norm;
    }
    const T w = qn[0], x = qn[1], y = qn[2], z = qn[3];
    R[0] = 1 - 2 * (y * y + z * z);
    R[1] = 2 * (x * y - w * z);
    R[2] = 2 * (x * z + w * y);
    R[3] = 2 * (x * y + w * z);
    R[4] = 1 - 2 * (x * x + z * z);
    R[5] = 2 * (y * z - w * x);
    R[6] = 2 * (x * z - w * y);
    R[7] = 2 * (y * z + w * x);
    R[8] = 1 - 2 * (x * x + y * y);
}

// Everything the forward computes for one surfel, also recomputed by the backward.
template <typename T>
struct SurfelFrame {
    T qn[4], norm, R[9];
    T axes[9];  // row k: local axis k in the camera frame
    T pc[3];  // centre in the camera frame
    T kp[3];  // K p_c
    T sign;  // +1 or -1: the normal faces the camera
};

template <typename T>
inline void surfel_frame(const CameraT<T>& cam, const T* p, const T* q, SurfelFrame<T>& f) {
    rotation(q, f.qn, f.norm, f.R);
    for (int k = 0; k < 3; ++k) {
        for (int i = 0; i < 3; ++i) {
            f.axes[k * 3 + i] = cam.R[i * 3] * f.R[k] + cam.R[i * 3 + 1] * f.R[3 + k] + cam.R[i * 3 + 2] * f.R[6 + k];
        }
    }
    for (int i = 0; i < 3; ++i) {
        f.pc[i] = cam.R[i * 3] * p[0] + cam.R[i * 3 + 1] * p[1] + cam.R[i * 3 + 2] * p[2] + cam.t[i];
    }
    for (int i = 0; i < 3; ++i) {
        f.kp[i] = cam.K[i * 3] * f.pc[0] + cam.K[i * 3 + 1] * f.pc[1] + cam.K[i * 3 + 2] * f.pc[2];
    }
    const T* n = f.axes + 6;
    f.sign = (n[0] * f.pc[0] + n[1] * f.pc[1] + n[2] * f.pc[2]) > T(0) ? T(-1) : T(1);
}

struct CoverageParams {
    int64_t width, height;
    double near, far, alpha_min, lowpass;
};

// Box of the part of the disk u^2 + v^2 <= radius^2 beyond the near plane (projection.py:
// `_clipped_disk_box`).
void clipped_disk_box(const double* M, double radius, double near, double* box) {
    const double outer = radius / std::cos(M_PI / kPolygonSides);
    double h[kPolygonSides][3];
    for (int k = 0; k < kPolygonSides; ++k) {
        const double theta = k * (2.0 * M_PI / kPolygonSides);
        const double qu = outer * std::cos(theta), qv = outer * std::sin(theta);
        for (int i = 0; i < 3; ++i) {
            h[k][i] = M[i * 3] * qu + M[i * 3 + 1] * qv + M[i * 3 + 2];
        }
    }
    double lo[2] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
    double hi[2] = {-lo[0], -lo[1]};
    auto add = [&](const double* pt) {
        const double w = std::max(pt[2], near);
        for (int i = 0; i < 2; ++i) {
            lo[i] = std::min(lo[i], pt[i] / w);
            hi[i] = std::max(hi[i], pt[i] / w);
        }
    };
    for (int k = 0; k < kPolygonSides; ++k) {
        const double* a = h[k];
        const double* b = h[(k + 1) % kPolygonSides];
        const bool inside = a[2] >= near;
        if (inside) {
            add(a);
        }
        if (inside != (b[2] >= near)) {
            const double t = std::clamp((near - a[2]) / (b[2] - a[2]), 0.0, 1.0);
            const double pt[3] = {a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])};
            add(pt);
        }
    }
    box[0] = lo[0];
    box[1] = lo[1];
    box[2] = hi[0];
    box[3] = hi[1];
}

// Coverage box and radius of semantics.md (projection.py: `_coverage`).
void coverage(const double* M, double mux, double muy, double depth, double opacity, const CoverageParams& p,
              int32_t* rect, int32_t& radius) {
    const double r_sq = 2.0 * std::log(opacity / p.alpha_min);
    const double r_sq_safe = std::max(r_sq, 1e-12);
    auto dual = [&](int a, int b) {
        return M[a * 3] * M[b * 3] + M[a * 3 + 1] * M[b * 3 + 1] - M[a * 3 + 2] * M[b * 3 + 2] / r_sq_safe;
    };
    const double c22 = dual(2, 2);
    const bool is_ellipse = c22 < 0;
    const double c22_safe = is_ellipse ? c22 : -1.0;
    double cx = dual(0, 2) / c22_safe;
    double cy = dual(1, 2) / c22_safe;
    double hx = std::sqrt(std::max(cx * cx - dual(0, 0) / c22_safe, 0.0));
    double hy = std::sqrt(std::max(cy * cy - dual(1, 1) / c22_safe, 0.0));
    if (!is_ellipse && depth > p.near) {
        double box[4];
        clipped_disk_box(M, std::sqrt(r_sq_safe), p.near, box);
        cx = (box[0] + box[2]) / 2;
        cy = (box[1] + box[3]) / 2;
        hx = (box[2] - box[0]) / 2;
        hy = (box[3] - box[1]) / 2;
    }
    const double lowpass = std::sqrt(r_sq_safe) * p.lowpass;
    const double W = static_cast<double>(p.width), H = static_cast<double>(p.height);
    const double x_lo = std::min(cx - hx, mux - lowpass), x_hi = std::max(cx + hx, mux + lowpass);
    const double y_lo = std::min(cy - hy, muy - lowpass), y_hi = std::max(cy + hy, muy + lowpass);
    const double x0 = std::max(std::floor(std::clamp(x_lo, -1.0, W)), 0.0);
    const double y0 = std::max(std::floor(std::clamp(y_lo, -1.0, H)), 0.0);
    const double x1 = std::min(std::ceil(std::clamp(x_hi, -1.0, W)), W - 1);
    const double y1 = std::min(std::ceil(std::clamp(y_hi, -1.0, H)), H - 1);
    bool finite = std::isfinite(mux) && std::isfinite(muy);
    for (int k = 0; k < 9; ++k) {
        finite = finite && std::isfinite(M[k]);
    }
    const bool keep = finite && depth > p.near && depth < p.far && r_sq >= 0 && x0 <= x1 && y0 <= y1;
    if (!keep) {
        rect[0] = rect[1] = 0;
        rect[2] = rect[3] = -1;
        radius = 0;
        return;
    }
    rect[0] = static_cast<int32_t>(x0);
    rect[1] = static_cast<int32_t>(y0);
    rect[2] = static_cast<int32_t>(x1);
    rect[3] = static_cast<int32_t>(y1);
    const double half = std::max(std::max(hx, hy), lowpass);
    radius = static_cast<int32_t>(std::clamp(std::ceil(half), 1.0, static_cast<double>(std::max(p.width, p.height))));
}

int threads_for(int64_t requested) { return requested > 0 ? static_cast<int>(requested) : at::get_num_threads(); }

void check_surfels(const at::Tensor& means, const at::Tensor& quats, const at::Tensor& scales) {
    const int64_t n = means.size(0);
    TORCH_CHECK(means.dim() == 2 && means.size(1) == 3, "means must be [N, 3]");
    TORCH_CHECK(quats.dim() == 2 && quats.size(0) == n && quats.size(1) == 4, "quats must be [N, 4]");
    TORCH_CHECK(scales.dim() == 2 && scales.size(0) == n && scales.size(1) == 2, "scales must be [N, 2]");
    for (const auto* t : {&means, &quats, &scales}) {
        TORCH_CHECK(t->device().is_cpu() && t->is_contiguous(), "inputs must be contiguous CPU tensors");
        TORCH_CHECK(t->scalar_type() == means.scalar_type(), "means, quats and scales must share one dtype");
    }
}

}  // namespace

std::vector<at::Tensor> project_forward(
    at::Tensor means,
    at::Tensor quats,
    at::Tensor scales,
    at::Tensor opacities,
    at::Tensor world_to_camera,
    at::Tensor K,
    at::Tensor screen_offset,
    int64_t width,
    int64_t height,
    double near,
    double far,
    double alpha_min,
    double lowpass_radius_px,
    int64_t num_threads) {
    check_surfels(means, quats, scales);
    const int64_t n = means.size(0);
    const auto opts = at::TensorOptions().dtype(means.scalar_type());
    auto transforms = at::empty({n, 3, 3}, opts);
    auto means2d = at::empty({n, 2}, opts);
    auto depths = at::empty({n}, opts);
    auto normals = at::empty({n, 3}, opts);
    auto rects = at::empty({n, 4}, at::kInt);
    auto radii = at::empty({n}, at::kInt);
    const auto op = opacities.detach().to(at::kDouble).contiguous();
    screen_offset = screen_offset.to(means.scalar_type()).contiguous();
    const CoverageParams params{width, height, near, far, alpha_min, lowpass_radius_px};

    AT_DISPATCH_FLOATING_TYPES(means.scalar_type(), "g4splat_project_forward", [&] {
        using T = scalar_t;
        const CameraT<T> cam = read_camera<T>(world_to_camera, K);
        const T* P = means.data_ptr<T>();
        const T* Q = quats.data_ptr<T>();
        const T* S = scales.data_ptr<T>();
        const T* D = screen_offset.data_ptr<T>();
        const double* O = op.data_ptr<double>();
        T* out_M = transforms.data_ptr<T>();
        T* out_mu = means2d.data_ptr<T>();
        T* out_z = depths.data_ptr<T>();
        T* out_n = normals.data_ptr<T>();
        int32_t* out_rect = rects.data_ptr<int32_t>();
        int32_t* out_radius = radii.data_ptr<int32_t>();
        const int threads = threads_for(num_threads);
        // A pragma cannot stand inside the dispatch macro's argument; _Pragma can.
        _Pragma("omp parallel for schedule(static) num_threads(threads)")
        for (int64_t i = 0; i < n; ++i) {
            SurfelFrame<T> f;
            surfel_frame(cam, P + i * 3, Q + i * 4, f);
            const T z = f.pc[2];
            T* M = out_M + i * 9;
            for (int r = 0; r < 3; ++r) {
                const T* k = cam.K + r * 3;
                M[r * 3] = (k[0] * f.axes[0] + k[1] * f.axes[1] + k[2] * f.axes[2]) * S[i * 2];
                M[r * 3 + 1] = (k[0] * f.axes[3] + k[1] * f.axes[4] + k[2] * f.axes[5]) * S[i * 2 + 1];
                M[r * 3 + 2] = f.kp[r] + (r < 2 ? z * D[i * 2 + r] : T(0));
            }
            out_mu[i * 2] = f.kp[0] / f.kp[2];
            out_mu[i * 2 + 1] = f.kp[1] / f.kp[2];
            out_z[i] = z;
            for (int k = 0; k < 3; ++k) {
                out_n[i * 3 + k] = f.axes[6 + k] * f.sign;
            }
            double Md[9];
            for (int k = 0; k < 9; ++k) {
                Md[k] = static_cast<double>(M[k]);
            }
            coverage(Md, out_mu[i * 2], out_mu[i * 2 + 1], z, O[i], params, out_rect + i * 4, out_radius[i]);
        }
    });
    return {transforms, means2d, depths, normals, rects, radii};
}

std::vector<at::Tensor> project_backward(
    at::Tensor means,
    at::Tensor quats,
    at::Tensor scales,
    at::Tensor world_to_camera,
    at::Tensor K,
    at::Tensor screen_offset,
    at::Tensor g_transforms,
    at::Tensor g_means2d,
    at::Tensor g_depths,
    at::Tensor g_normals,
    int64_t num_threads) {
    check_surfels(means, quats, scales);
    const int64_t n = means.size(0);
    const auto opts = at::TensorOptions().dtype(means.scalar_type());
    auto d_means = at::empty({n, 3}, opts);
    auto d_quats = at::empty({n, 4}, opts);
    auto d_scales = at::empty({n, 2}, opts);
    auto d_offset = at::empty({n, 2}, opts);
    screen_offset = screen_offset.to(means.scalar_type()).contiguous();
    g_transforms = g_transforms.contiguous();
    g_means2d = g_means2d.contiguous();
    g_depths = g_depths.contiguous();
    g_normals = g_normals.contiguous();

    AT_DISPATCH_FLOATING_TYPES(means.scalar_type(), "g4splat_project_backward", [&] {
        using T = scalar_t;
        const CameraT<T> cam = read_camera<T>(world_to_camera, K);
        const T* P = means.data_ptr<T>();
        const T* Q = quats.data_ptr<T>();
        const T* S = scales.data_ptr<T>();
        const T* Dl = screen_offset.data_ptr<T>();
        const T* gM_all = g_transforms.data_ptr<T>();
        const T* gmu_all = g_means2d.data_ptr<T>();
        const T* gz_all = g_depths.data_ptr<T>();
        const T* gn_all = g_normals.data_ptr<T>();
        T* dP = d_means.data_ptr<T>();
        T* dQ = d_quats.data_ptr<T>();
        T* dS = d_scales.data_ptr<T>();
        T* dD = d_offset.data_ptr<T>();
        const T* Km = cam.K;
        const int threads = threads_for(num_threads);
        _Pragma("omp parallel for schedule(static) num_threads(threads)")
        for (int64_t i = 0; i < n; ++i) {
            SurfelFrame<T> f;
            surfel_frame(cam, P + i * 3, Q + i * 4, f);
            const T* gM = gM_all + i * 9;
            const T* gmu = gmu_all + i * 2;
            const T* gn = gn_all + i * 3;
            const T z = f.pc[2];
            // Columns of dL/dM pulled back through K: K^T g_c.
            T kt[3][3];
            for (int c = 0; c < 3; ++c) {
                for (int j = 0; j < 3; ++j) {
                    kt[c][j] = Km[j] * gM[c] + Km[3 + j] * gM[3 + c] + Km[6 + j] * gM[6 + c];
                }
            }
            // Centre: the third column of M, the projected centre and the depth.
            T g_pc[3] = {kt[2][0], kt[2][1], kt[2][2]};
            g_pc[2] += gM[2] * Dl[i * 2] + gM[5] * Dl[i * 2 + 1] + gz_all[i];
            const T mux = f.kp[0] / f.kp[2], muy = f.kp[1] / f.kp[2];
            for (int j = 0; j < 3; ++j) {
                g_pc[j] += (gmu[0] * (Km[j] - mux * Km[6 + j]) + gmu[1] * (Km[3 + j] - muy * Km[6 + j])) / f.kp[2];
            }
            dD[i * 2] = z * gM[2];
            dD[i * 2 + 1] = z * gM[5];
            for (int j = 0; j < 3; ++j) {
                dP[i * 3 + j] = cam.R[j] * g_pc[0] + cam.R[3 + j] * g_pc[1] + cam.R[6 + j] * g_pc[2];
            }
            // Tangent columns and the normal, to the camera-frame axes, then to the world axes.
            T g_axes[3][3];
            for (int j = 0; j < 3; ++j) {
                g_axes[0][j] = S[i * 2] * kt[0][j];
                g_axes[1][j] = S[i * 2 + 1] * kt[1][j];
                g_axes[2][j] = f.sign * gn[j];
            }
            dS[i * 2] = f.axes[0] * kt[0][0] + f.axes[1] * kt[0][1] + f.axes[2] * kt[0][2];
            dS[i * 2 + 1] = f.axes[3] * kt[1][0] + f.axes[4] * kt[1][1] + f.axes[5] * kt[1][2];
            T G[9];  // dL/dR, R[3 * row + col]; column k is world axis k
            for (int k = 0; k < 3; ++k) {
                for (int j = 0; j < 3; ++j) {
                    G[j * 3 + k] = cam.R[j] * g_axes[k][0] + cam.R[3 + j] * g_axes[k][1] + cam.R[6 + j] * g_axes[k][2];
                }
            }
            const T w = f.qn[0], x = f.qn[1], y = f.qn[2], zq = f.qn[3];
            const T gq[4] = {
                2 * (-zq * G[1] + y * G[2] + zq * G[3] - x * G[5] - y * G[6] + x * G[7]),
                2 * (y * G[1] + zq * G[2] + y * G[3] - 2 * x * G[4] - w * G[5] + zq * G[6] + w * G[7] - 2 * x * G[8]),
                2 * (-2 * y * G[0] + x * G[1] + w * G[2] + x * G[3] + zq * G[5] - w * G[6] + zq * G[7] - 2 * y * G[8]),
                2 * (-2 * zq * G[0] - w * G[1] + x * G[2] + w * G[3] - 2 * zq * G[4] + y * G[5] + x * G[6] + y * G[7]),
            };
            const T dot = f.qn[0] * gq[0] + f.qn[1] * gq[1] + f.qn[2] * gq[2] + f.qn[3] * gq[3];
            for (int k = 0; k < 4; ++k) {
                dQ[i * 4 + k] = (gq[k] - f.qn[k] * dot) / f.norm;
            }
        }
    });
    return {d_means, d_quats, d_scales, d_offset};
}
