// Native CPU compositing for 2D Gaussian surfels (2DGS, Huang et al. SIGGRAPH 2024).
//
// The per-surfel projection is in project_cpu.cpp (twin of projection.py); this file does the
// per-pixel part and its analytic backward, following ../semantics.md exactly:
//   bin_surfels : depth sort of the visible surfels and their lists per 16x16 tile
//   forward     : per tile (OpenMP, dynamic), surfels front to back over the pixels of their
//                 coverage box, early stop per pixel and per tile
//   backward    : per tile, back to front, recovering transmittance by division as the
//                 3DGS/2DGS CUDA kernels do; gradients go to one slot per (tile, surfel)
//                 entry, then a serial pass adds the slots per surfel (no atomics, and the
//                 result does not depend on the thread count).

#include <torch/extension.h>

#include "project_cpu.h"

#include <ATen/Parallel.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

namespace {

struct Constants {
    double alpha_min;
    double alpha_max;
    double transmittance_min;
    double median_transmittance;
    double lowpass_inv_sq;
    double near;
};

// Relative and absolute widening of the cutoff rho <= r^2 used to skip work. At the widened
// cutoff alpha is at least 5e-4 (relative) below alpha_min, far beyond float rounding, so
// skipping there never changes a result (the torch reference evaluates every pair).
constexpr double kCutoffSlackRel = 1e-2;
constexpr double kCutoffSlackAbs = 1e-3;
// Row spans come from the inverse ray transform; beyond this condition number they are not
// trusted and whole box rows are evaluated.
constexpr double kMaxSpanCondition = 1e4;

// One surfel as the compositor reads it, packed in depth order for locality.
template <typename T>
struct Surfel {
    T m[9];  // ray transform rows m_u, m_v, m_w
    T mx, my;  // low-pass centre
    T opacity;
    T rho_skip;  // pairs with rho above this have alpha < alpha_min
    int32_t x0, y0, x1, y1;  // inclusive pixel box
    // Pixel-space conic of the widened cutoff disk, p^T C p <= 0 inside (C00, C01, C02, C11,
    // C12, C22), and the squared radius of the widened low-pass disk.
    double conic[6];
    double lowpass_sq;
    bool has_conic;
};

// Pixels [x_lo, x_hi] of row y that can hold a pair with alpha >= alpha_min, clipped to
// [x_min, x_max]; returns false when the row has none.
template <typename T>
inline bool row_span(const Surfel<T>& s, int64_t y, int64_t x_min, int64_t x_max, int64_t& x_lo, int64_t& x_hi) {
    if (!s.has_conic) {
        x_lo = x_min;
        x_hi = x_max;
        return x_lo <= x_hi;
    }
    double lo = std::numeric_limits<double>::infinity();
    double hi = -lo;
    const double fy = static_cast<double>(y);
    const double* c = s.conic;
    const double a = c[0];
    const double b = 2.0 * (c[1] * fy + c[2]);
    const double k = c[3] * fy * fy + 2.0 * c[4] * fy + c[5];
    const double disc = b * b - 4.0 * a * k;
    if (disc >= 0.0) {
        const double root = std::sqrt(disc);
        lo = (-b - root) / (2.0 * a);
        hi = (-b + root) / (2.0 * a);
    }
    const double dy = fy - static_cast<double>(s.my);
    const double rest = s.lowpass_sq - dy * dy;
    if (rest >= 0.0) {
        const double half = std::sqrt(rest);
        lo = std::min(lo, static_cast<double>(s.mx) - half);
        hi = std::max(hi, static_cast<double>(s.mx) + half);
    }
    if (!(lo <= hi)) {
        return false;
    }
    x_lo = std::max<int64_t>(x_min, static_cast<int64_t>(std::floor(std::max(lo, -1.0))));
    x_hi = std::min<int64_t>(x_max, static_cast<int64_t>(std::ceil(std::min(hi, 1e9))));
    return x_lo <= x_hi;
}

// Fills the row-span conic: C = M^-T diag(1, 1, -r^2) M^-1 for the widened cutoff r^2.
template <typename T>
void set_conic(Surfel<T>& s, double rho_skip, double lowpass_var) {
    double m[9];
    for (int k = 0; k < 9; ++k) {
        m[k] = static_cast<double>(s.m[k]);
    }
    s.lowpass_sq = rho_skip * lowpass_var;
    s.has_conic = false;
    // The widened disk must stay in front of the camera for its image to be an ellipse.
    if (!(m[8] > 0.0 && m[8] * m[8] > rho_skip * (m[6] * m[6] + m[7] * m[7]))) {
        return;
    }
    const double inv[9] = {
        m[4] * m[8] - m[5] * m[7], m[2] * m[7] - m[1] * m[8], m[1] * m[5] - m[2] * m[4],
        m[5] * m[6] - m[3] * m[8], m[0] * m[8] - m[2] * m[6], m[2] * m[3] - m[0] * m[5],
        m[3] * m[7] - m[4] * m[6], m[1] * m[6] - m[0] * m[7], m[0] * m[4] - m[1] * m[3],
    };  // adjugate; the determinant's scale cancels in the conic's sign and roots
    double norm_m = 0.0, norm_inv = 0.0;
    for (int k = 0; k < 9; ++k) {
        norm_m += m[k] * m[k];
        norm_inv += inv[k] * inv[k];
    }
    const double det = m[0] * inv[0] + m[1] * inv[3] + m[2] * inv[6];
    if (det == 0.0 || std::sqrt(norm_m * norm_inv) / std::abs(det) > kMaxSpanCondition) {
        return;
    }
    // Rows of M^-1 (up to the scale det): q = M^-1 p has components r_k . p.
    const double* r0 = inv;
    const double* r1 = inv + 3;
    const double* r2 = inv + 6;
    auto entry = [&](int i, int j) { return r0[i] * r0[j] + r1[i] * r1[j] - rho_skip * r2[i] * r2[j]; };
    s.conic[0] = entry(0, 0);
    s.conic[1] = entry(0, 1);
    s.conic[2] = entry(0, 2);
    s.conic[3] = entry(1, 1);
    s.conic[4] = entry(1, 2);
    s.conic[5] = entry(2, 2);
    s.has_conic = s.conic[0] > 0.0;
}

// Longest row segment a tile can hand to eval_row (RasterConfig.tile_size <= 64).
constexpr int64_t kMaxRow = 64;

// exp(x) for x <= 0, to 1 ulp: Cody-Waite reduction by ln 2 and a degree-7 polynomial (Cephes
// coefficients). Branch-free, so the row loop below vectorises; glibc's expf does not.
inline float fast_exp(float x) {
    x = std::min(std::max(x, -87.0f), 0.0f);
    const int32_t n = static_cast<int32_t>(x * 1.44269504088896341f - 0.5f);
    const float nf = static_cast<float>(n);
    const float r = (x - nf * 0.693359375f) - nf * -2.12194440e-4f;
    float p = 1.9875691500e-4f;
    p = p * r + 1.3981999507e-3f;
    p = p * r + 8.3334519073e-3f;
    p = p * r + 4.1665795894e-2f;
    p = p * r + 1.6666665459e-1f;
    p = p * r + 5.0000001201e-1f;
    p = p * r * r + r + 1.0f;
    const int32_t bits = (n + 127) << 23;
    float scale;
    std::memcpy(&scale, &bits, sizeof(scale));
    return p * scale;
}

inline double fast_exp(double x) { return std::exp(x); }

// One pair as the backward uses it.
template <typename T>
struct PairEval {
    T hu[3], hv[3];
    T u, v, c2;
    T G, alpha, z;
    bool use3d;
    bool clamped;
};

// The per-pair maths of semantics.md for one surfel over pixels x0 .. x0 + n - 1 of row y, up to
// the opacity: forward and backward both call it, so the backward sees bit-identical alphas.
template <typename T>
struct RowEval {
    T G[kMaxRow];  // max of the surfel and low-pass Gaussians
    T z[kMaxRow];  // pair depth
    T u[kMaxRow], v[kMaxRow], c2[kMaxRow];  // intersection in surfel units, cross product z
    int32_t use3d[kMaxRow];  // the surfel Gaussian won over the low-pass filter
    int32_t ok[kMaxRow];  // c2 != 0, within the widened cutoff, not nearer than near
};

template <typename T>
inline void eval_row(const Surfel<T>& s, int64_t y, int64_t x0, int64_t n, T inv_sq, T near, RowEval<T>& row) {
    const T m0 = s.m[0], m1 = s.m[1], m2 = s.m[2], m6 = s.m[6], m7 = s.m[7], m8 = s.m[8];
    const T fy = static_cast<T>(y);
    const T hv0 = fy * m6 - s.m[3];
    const T hv1 = fy * m7 - s.m[4];
    const T hv2 = fy * m8 - s.m[5];
    const T dy = fy - s.my;
    const T rho2_y = dy * dy;
    const T mx = s.mx, rho_skip = s.rho_skip;
    const T fx0 = static_cast<T>(x0);
    T* __restrict G = row.G;
    T* __restrict Z = row.z;
    T* __restrict U = row.u;
    T* __restrict V = row.v;
    T* __restrict C2 = row.c2;
    int32_t* __restrict USE = row.use3d;
    int32_t* __restrict OK = row.ok;
    const int32_t count = static_cast<int32_t>(n);
    for (int32_t j = 0; j < count; ++j) {
        const T fx = fx0 + static_cast<T>(j);
        const T hu0 = fx * m6 - m0;
        const T hu1 = fx * m7 - m1;
        const T hu2 = fx * m8 - m2;
        const T c0 = hu1 * hv2 - hu2 * hv1;
        const T c1 = hu2 * hv0 - hu0 * hv2;
        const T c2 = hu0 * hv1 - hu1 * hv0;
        const int32_t valid = c2 != T(0);
        const T c2_safe = valid ? c2 : T(1);
        const T u = c0 / c2_safe;
        const T v = c1 / c2_safe;
        const T rho3 = u * u + v * v;
        const T dx = fx - mx;
        const T rho2 = inv_sq * (dx * dx + rho2_y);
        const int32_t use3d = rho3 <= rho2;
        const T rho = use3d ? rho3 : rho2;
        const T z = use3d ? (m6 * u + m7 * v + m8) : m8;
        G[j] = fast_exp(T(-0.5) * rho);
        Z[j] = z;
        U[j] = u;
        V[j] = v;
        C2[j] = c2_safe;
        USE[j] = use3d;
        // The last test: the ray meets the surfel plane nearer than the near plane (or behind
        // the camera).
        OK[j] = valid & (rho <= rho_skip) & !(use3d & (z < near));
    }
}

struct TileGrid {
    int64_t width, height, tile, tiles_x, tiles_y;
    TileGrid(int64_t w, int64_t h, int64_t t)
        : width(w), height(h), tile(t), tiles_x((w + t - 1) / t), tiles_y((h + t - 1) / t) {}
    int64_t count() const { return tiles_x * tiles_y; }
};

int resolve_threads(int64_t requested) {
    return requested > 0 ? static_cast<int>(requested) : at::get_num_threads();
}

void check_inputs(
    const torch::Tensor& means2d,
    const torch::Tensor& transforms,
    const torch::Tensor& opacities,
    const torch::Tensor& channels,
    const torch::Tensor& rects) {
    const int64_t n = means2d.size(0);
    TORCH_CHECK(means2d.dim() == 2 && means2d.size(1) == 2, "means2d must be [N, 2]");
    TORCH_CHECK(transforms.dim() == 3 && transforms.size(0) == n && transforms.size(1) == 3 && transforms.size(2) == 3,
                "transforms must be [N, 3, 3]");
    TORCH_CHECK(opacities.dim() == 1 && opacities.size(0) == n, "opacities must be [N]");
    TORCH_CHECK(channels.dim() == 2 && channels.size(0) == n, "channels must be [N, C]");
    TORCH_CHECK(rects.dim() == 2 && rects.size(0) == n && rects.size(1) == 4 && rects.scalar_type() == torch::kInt32,
                "rects must be int32 [N, 4]");
    for (const auto* t : {&means2d, &transforms, &opacities, &channels, &rects}) {
        TORCH_CHECK(t->device().is_cpu() && t->is_contiguous(), "inputs must be contiguous CPU tensors");
    }
    TORCH_CHECK(transforms.scalar_type() == means2d.scalar_type() && opacities.scalar_type() == means2d.scalar_type() &&
                    channels.scalar_type() == means2d.scalar_type(),
                "means2d, transforms, opacities and channels must share one floating dtype");
}

template <typename T>
std::vector<Surfel<T>> pack_surfels(
    const torch::Tensor& order,
    const torch::Tensor& means2d,
    const torch::Tensor& transforms,
    const torch::Tensor& opacities,
    const torch::Tensor& rects,
    const Constants& k) {
    const int64_t v = order.size(0);
    const int32_t* ord = order.data_ptr<int32_t>();
    const T* mu = means2d.data_ptr<T>();
    const T* M = transforms.data_ptr<T>();
    const T* op = opacities.data_ptr<T>();
    const int32_t* rc = rects.data_ptr<int32_t>();
    std::vector<Surfel<T>> packed(static_cast<size_t>(v));
    for (int64_t r = 0; r < v; ++r) {
        const int64_t g = ord[r];
        Surfel<T>& s = packed[r];
        for (int k = 0; k < 9; ++k) {
            s.m[k] = M[g * 9 + k];
        }
        s.mx = mu[g * 2];
        s.my = mu[g * 2 + 1];
        s.opacity = op[g];
        s.x0 = rc[g * 4];
        s.y0 = rc[g * 4 + 1];
        s.x1 = rc[g * 4 + 2];
        s.y1 = rc[g * 4 + 3];
        const double r_sq = 2.0 * std::log(std::max(static_cast<double>(s.opacity), 1e-30) / k.alpha_min);
        const double rho_skip = std::max(r_sq, 0.0) * (1.0 + kCutoffSlackRel) + kCutoffSlackAbs;
        s.rho_skip = static_cast<T>(rho_skip);
        set_conic(s, rho_skip, 1.0 / k.lowpass_inv_sq);
    }
    return packed;
}

template <typename T>
std::vector<T> pack_channels(const torch::Tensor& order, const torch::Tensor& channels) {
    const int64_t v = order.size(0);
    const int64_t c = channels.size(1);
    const int32_t* ord = order.data_ptr<int32_t>();
    const T* ch = channels.data_ptr<T>();
    std::vector<T> packed(static_cast<size_t>(v * c));
    for (int64_t r = 0; r < v; ++r) {
        std::copy(ch + ord[r] * c, ch + (ord[r] + 1) * c, packed.begin() + r * c);
    }
    return packed;
}

// --------------------------------------------------------------------------------------------
// Binning
// --------------------------------------------------------------------------------------------

std::vector<torch::Tensor> bin_surfels(
    torch::Tensor rects, torch::Tensor depths, int64_t width, int64_t height, int64_t tile_size) {
    TORCH_CHECK(rects.scalar_type() == torch::kInt32 && rects.dim() == 2 && rects.size(1) == 4, "rects must be int32 [N, 4]");
    TORCH_CHECK(depths.dim() == 1 && depths.size(0) == rects.size(0), "depths must be [N]");
    TORCH_CHECK(tile_size > 0 && width > 0 && height > 0, "bad image or tile size");
    rects = rects.contiguous();
    const torch::Tensor keys = depths.detach().to(torch::kFloat64).contiguous();
    const int64_t n = rects.size(0);
    const int32_t* rc = rects.data_ptr<int32_t>();
    const double* key = keys.data_ptr<double>();

    std::vector<int32_t> order;
    order.reserve(static_cast<size_t>(n));
    for (int64_t g = 0; g < n; ++g) {
        if (rc[g * 4] <= rc[g * 4 + 2] && rc[g * 4 + 1] <= rc[g * 4 + 3]) {
            order.push_back(static_cast<int32_t>(g));
        }
    }
    std::stable_sort(order.begin(), order.end(), [key](int32_t a, int32_t b) { return key[a] < key[b]; });

    const TileGrid grid(width, height, tile_size);
    std::vector<int64_t> counts(static_cast<size_t>(grid.count() + 1), 0);
    for (const int32_t g : order) {
        for (int64_t ty = rc[g * 4 + 1] / tile_size; ty <= rc[g * 4 + 3] / tile_size; ++ty) {
            for (int64_t tx = rc[g * 4] / tile_size; tx <= rc[g * 4 + 2] / tile_size; ++tx) {
                ++counts[ty * grid.tiles_x + tx + 1];
            }
        }
    }
    for (int64_t t = 0; t < grid.count(); ++t) {
        counts[t + 1] += counts[t];
    }
    const int64_t n_isect = counts[grid.count()];
    TORCH_CHECK(n_isect < std::numeric_limits<int32_t>::max(), "too many tile-surfel intersections: ", n_isect);

    auto offsets = torch::empty({grid.count() + 1}, torch::kInt32);
    auto isect = torch::empty({n_isect}, torch::kInt32);
    auto order_t = torch::empty({static_cast<int64_t>(order.size())}, torch::kInt32);
    int32_t* off = offsets.data_ptr<int32_t>();
    int32_t* lst = isect.data_ptr<int32_t>();
    std::vector<int64_t> cursor(counts.begin(), counts.end() - 1);
    for (int64_t t = 0; t <= grid.count(); ++t) {
        off[t] = static_cast<int32_t>(counts[t]);
    }
    for (int64_t r = 0; r < static_cast<int64_t>(order.size()); ++r) {
        const int32_t g = order[r];
        order_t.data_ptr<int32_t>()[r] = g;
        for (int64_t ty = rc[g * 4 + 1] / tile_size; ty <= rc[g * 4 + 3] / tile_size; ++ty) {
            for (int64_t tx = rc[g * 4] / tile_size; tx <= rc[g * 4 + 2] / tile_size; ++tx) {
                lst[cursor[ty * grid.tiles_x + tx]++] = static_cast<int32_t>(r);
            }
        }
    }
    return {order_t, offsets, isect};
}

// --------------------------------------------------------------------------------------------
// Forward
// --------------------------------------------------------------------------------------------

// Per-pixel state saved for the backward: [H, W, 4] (T_final, A, D, D2) and int [H, W, 2]
// (list position after the last composited surfel, list position of the median surfel or -1).
enum StateField { kTransmittance = 0, kWeightSum = 1, kDepthSum = 2, kDepthSqSum = 3, kStateFields = 4 };
enum IndexField { kLast = 0, kMedian = 1, kIndexFields = 2 };

template <typename T>
void forward_impl(
    const std::vector<Surfel<T>>& surfels,
    const std::vector<T>& colors,
    int64_t C,
    const int32_t* offsets,
    const int32_t* isect,
    const TileGrid& grid,
    const Constants& k,
    int threads,
    T* out_image,
    T* out_alpha,
    T* out_depth_sum,
    T* out_median,
    T* out_distortion,
    T* out_state,
    int32_t* out_index) {
    const T alpha_min = static_cast<T>(k.alpha_min);
    const T alpha_max = static_cast<T>(k.alpha_max);
    const T t_min = static_cast<T>(k.transmittance_min);
    const T t_median = static_cast<T>(k.median_transmittance);
    const T inv_sq = static_cast<T>(k.lowpass_inv_sq);
    const T near = static_cast<T>(k.near);
    const int64_t ts = grid.tile;
    const int64_t n_tiles = grid.count();

#pragma omp parallel num_threads(threads)
    {
        const size_t npix_max = static_cast<size_t>(ts * ts);
        std::vector<T> trans(npix_max), acc(npix_max * C), wsum(npix_max), dsum(npix_max), d2sum(npix_max), median(npix_max);
        std::vector<int32_t> last(npix_max), median_pos(npix_max);
        std::vector<uint8_t> done(npix_max);
        RowEval<T> row;

#pragma omp for schedule(dynamic, 1)
        for (int64_t tile = 0; tile < n_tiles; ++tile) {
            const int64_t tx = tile % grid.tiles_x;
            const int64_t ty = tile / grid.tiles_x;
            const int64_t px0 = tx * ts, py0 = ty * ts;
            const int64_t px1 = std::min(px0 + ts, grid.width) - 1;
            const int64_t py1 = std::min(py0 + ts, grid.height) - 1;
            const int64_t tw = px1 - px0 + 1;
            const int64_t npix = tw * (py1 - py0 + 1);
            const int32_t start = offsets[tile];
            const int32_t end = offsets[tile + 1];

            std::fill(trans.begin(), trans.begin() + npix, T(1));
            std::fill(acc.begin(), acc.begin() + npix * C, T(0));
            std::fill(wsum.begin(), wsum.begin() + npix, T(0));
            std::fill(dsum.begin(), dsum.begin() + npix, T(0));
            std::fill(d2sum.begin(), d2sum.begin() + npix, T(0));
            std::fill(median.begin(), median.begin() + npix, T(0));
            std::fill(last.begin(), last.begin() + npix, start);
            std::fill(median_pos.begin(), median_pos.begin() + npix, -1);
            std::fill(done.begin(), done.begin() + npix, 0);
            int64_t n_done = 0;

            for (int32_t e = start; e < end && n_done < npix; ++e) {
                const int32_t r = isect[e];
                const Surfel<T>& s = surfels[r];
                const T* color = colors.data() + static_cast<int64_t>(r) * C;
                const int64_t ya = std::max<int64_t>(s.y0, py0), yb = std::min<int64_t>(s.y1, py1);
                const int64_t xa = std::max<int64_t>(s.x0, px0), xb = std::min<int64_t>(s.x1, px1);
                for (int64_t y = ya; y <= yb; ++y) {
                    int64_t x_lo, x_hi;
                    if (!row_span(s, y, xa, xb, x_lo, x_hi)) {
                        continue;
                    }
                    eval_row(s, y, x_lo, x_hi - x_lo + 1, inv_sq, near, row);
                    const int64_t li0 = (y - py0) * tw + (x_lo - px0);
                    for (int64_t j = 0; j <= x_hi - x_lo; ++j) {
                        const int64_t li = li0 + j;
                        if (done[li] || !row.ok[j]) {
                            continue;
                        }
                        const T raw = s.opacity * row.G[j];
                        const T alpha = raw > alpha_max ? alpha_max : raw;
                        if (alpha < alpha_min) {
                            continue;
                        }
                        const T z = row.z[j];
                        const T t_before = trans[li];
                        const T t_after = t_before * (T(1) - alpha);
                        if (t_after < t_min) {
                            done[li] = 1;
                            ++n_done;
                            continue;
                        }
                        const T w = alpha * t_before;
                        T* a = acc.data() + li * C;
                        for (int64_t c = 0; c < C; ++c) {
                            a[c] += w * color[c];
                        }
                        wsum[li] += w;
                        dsum[li] += w * z;
                        d2sum[li] += w * z * z;
                        if (t_before > t_median && t_after <= t_median) {
                            median[li] = z;
                            median_pos[li] = e;
                        }
                        trans[li] = t_after;
                        last[li] = e + 1;
                    }
                }
            }

            for (int64_t y = py0; y <= py1; ++y) {
                for (int64_t x = px0; x <= px1; ++x) {
                    const int64_t li = (y - py0) * tw + (x - px0);
                    const int64_t pix = y * grid.width + x;
                    for (int64_t c = 0; c < C; ++c) {
                        out_image[pix * C + c] = acc[li * C + c];
                    }
                    out_alpha[pix] = T(1) - trans[li];
                    out_depth_sum[pix] = dsum[li];
                    out_median[pix] = median[li];
                    out_distortion[pix] = wsum[li] * d2sum[li] - dsum[li] * dsum[li];
                    T* st = out_state + pix * kStateFields;
                    st[kTransmittance] = trans[li];
                    st[kWeightSum] = wsum[li];
                    st[kDepthSum] = dsum[li];
                    st[kDepthSqSum] = d2sum[li];
                    out_index[pix * kIndexFields + kLast] = last[li];
                    out_index[pix * kIndexFields + kMedian] = median_pos[li];
                }
            }
        }
    }
}

torch::TensorOptions like(const torch::Tensor& t) { return torch::TensorOptions().dtype(t.scalar_type()); }

torch::Tensor allocate(at::IntArrayRef shape, torch::TensorOptions opts, bool poison) {
    if (poison) {
        return opts.dtype() == torch::kInt32 ? torch::full(shape, -7, opts)
                                              : torch::full(shape, std::numeric_limits<double>::quiet_NaN(), opts);
    }
    return torch::empty(shape, opts);
}

std::vector<torch::Tensor> forward(
    torch::Tensor means2d,
    torch::Tensor transforms,
    torch::Tensor opacities,
    torch::Tensor channels,
    torch::Tensor rects,
    torch::Tensor order,
    torch::Tensor offsets,
    torch::Tensor isect,
    int64_t width,
    int64_t height,
    int64_t tile_size,
    double alpha_min,
    double alpha_max,
    double transmittance_min,
    double median_transmittance,
    double lowpass_inv_sq,
    double near,
    int64_t num_threads,
    bool poison) {
    check_inputs(means2d, transforms, opacities, channels, rects);
    const TileGrid grid(width, height, tile_size);
    TORCH_CHECK(offsets.size(0) == grid.count() + 1, "offsets do not match the tile grid");
    const Constants k{alpha_min, alpha_max, transmittance_min, median_transmittance, lowpass_inv_sq, near};
    const int64_t C = channels.size(1);
    const auto opts = like(means2d);
    auto image = allocate({height, width, C}, opts, poison);
    auto alpha = allocate({height, width}, opts, poison);
    auto depth_sum = allocate({height, width}, opts, poison);
    auto median = allocate({height, width}, opts, poison);
    auto distortion = allocate({height, width}, opts, poison);
    auto state = allocate({height, width, kStateFields}, opts, poison);
    auto index = allocate({height, width, kIndexFields}, torch::TensorOptions().dtype(torch::kInt32), poison);

    AT_DISPATCH_FLOATING_TYPES(means2d.scalar_type(), "g4splat_raster_forward", [&] {
        const auto surfels = pack_surfels<scalar_t>(order, means2d, transforms, opacities, rects, k);
        const auto colors = pack_channels<scalar_t>(order, channels);
        forward_impl<scalar_t>(
            surfels, colors, C, offsets.data_ptr<int32_t>(), isect.data_ptr<int32_t>(), grid, k,
            resolve_threads(num_threads), image.data_ptr<scalar_t>(), alpha.data_ptr<scalar_t>(),
            depth_sum.data_ptr<scalar_t>(), median.data_ptr<scalar_t>(), distortion.data_ptr<scalar_t>(),
            state.data_ptr<scalar_t>(), index.data_ptr<int32_t>());
    });
    return {image, alpha, depth_sum, median, distortion, state, index};
}

// --------------------------------------------------------------------------------------------
// Backward
// --------------------------------------------------------------------------------------------

// Gradient slot per (tile, surfel) entry: d means2d (2), d transform (9), d opacity (1), d channels (C).
constexpr int64_t kSlotFixed = 12;

template <typename T>
void backward_impl(
    const std::vector<Surfel<T>>& surfels,
    const std::vector<T>& colors,
    int64_t C,
    const int32_t* offsets,
    const int32_t* isect,
    const TileGrid& grid,
    const Constants& k,
    int threads,
    const T* state,
    const int32_t* index,
    const T* g_image,
    const T* g_alpha,
    const T* g_depth_sum,
    const T* g_median,
    const T* g_distortion,
    T* slots) {
    const T alpha_min = static_cast<T>(k.alpha_min);
    const T alpha_max = static_cast<T>(k.alpha_max);
    const T inv_sq = static_cast<T>(k.lowpass_inv_sq);
    const T near = static_cast<T>(k.near);
    const int64_t ts = grid.tile;
    const int64_t n_tiles = grid.count();
    const int64_t slot_size = kSlotFixed + C;

#pragma omp parallel num_threads(threads)
    {
        const size_t npix_max = static_cast<size_t>(ts * ts);
        // Per pixel: running transmittance, and the colour "behind" the current surfel for each
        // channel, for depth and for the distortion term.
        std::vector<T> trans(npix_max), rest(npix_max * C), rest_z(npix_max), rest_e(npix_max);
        std::vector<T> gch(npix_max * C), ga(npix_max), gz(npix_max), gm(npix_max), gd(npix_max);
        std::vector<T> t_final(npix_max), A(npix_max), D(npix_max), D2(npix_max);
        std::vector<int32_t> last(npix_max), median_pos(npix_max);
        std::vector<T> grad(static_cast<size_t>(slot_size));
        RowEval<T> row;

#pragma omp for schedule(dynamic, 1)
        for (int64_t tile = 0; tile < n_tiles; ++tile) {
            const int64_t tx = tile % grid.tiles_x;
            const int64_t ty = tile / grid.tiles_x;
            const int64_t px0 = tx * ts, py0 = ty * ts;
            const int64_t px1 = std::min(px0 + ts, grid.width) - 1;
            const int64_t py1 = std::min(py0 + ts, grid.height) - 1;
            const int64_t tw = px1 - px0 + 1;
            const int32_t start = offsets[tile];
            const int32_t end = offsets[tile + 1];

            int32_t max_last = start;
            for (int64_t y = py0; y <= py1; ++y) {
                for (int64_t x = px0; x <= px1; ++x) {
                    const int64_t li = (y - py0) * tw + (x - px0);
                    const int64_t pix = y * grid.width + x;
                    const T* st = state + pix * kStateFields;
                    trans[li] = st[kTransmittance];
                    t_final[li] = st[kTransmittance];
                    A[li] = st[kWeightSum];
                    D[li] = st[kDepthSum];
                    D2[li] = st[kDepthSqSum];
                    last[li] = index[pix * kIndexFields + kLast];
                    median_pos[li] = index[pix * kIndexFields + kMedian];
                    max_last = std::max(max_last, last[li]);
                    for (int64_t c = 0; c < C; ++c) {
                        gch[li * C + c] = g_image[pix * C + c];
                        rest[li * C + c] = T(0);
                    }
                    ga[li] = g_alpha[pix];
                    gz[li] = g_depth_sum[pix];
                    gm[li] = g_median[pix];
                    gd[li] = g_distortion[pix];
                    rest_z[li] = T(0);
                    rest_e[li] = T(0);
                }
            }
            for (int32_t e = max_last; e < end; ++e) {
                std::fill(slots + e * slot_size, slots + (e + 1) * slot_size, T(0));
            }

            for (int32_t e = max_last - 1; e >= start; --e) {
                const int32_t r = isect[e];
                const Surfel<T>& s = surfels[r];
                const T* color = colors.data() + static_cast<int64_t>(r) * C;
                std::fill(grad.begin(), grad.end(), T(0));
                T* g_mu = grad.data();
                T* g_M = grad.data() + 2;
                T& g_op = grad[11];
                T* g_col = grad.data() + kSlotFixed;
                const int64_t ya = std::max<int64_t>(s.y0, py0), yb = std::min<int64_t>(s.y1, py1);
                const int64_t xa = std::max<int64_t>(s.x0, px0), xb = std::min<int64_t>(s.x1, px1);
                for (int64_t y = ya; y <= yb; ++y) {
                    int64_t x_lo, x_hi;
                    if (!row_span(s, y, xa, xb, x_lo, x_hi)) {
                        continue;
                    }
                    bool any = false;
                    const int64_t li0 = (y - py0) * tw + (x_lo - px0);
                    for (int64_t j = 0; j <= x_hi - x_lo; ++j) {
                        any |= e < last[li0 + j];
                    }
                    if (!any) {
                        continue;
                    }
                    eval_row(s, y, x_lo, x_hi - x_lo + 1, inv_sq, near, row);
                    const T fy = static_cast<T>(y);
                    for (int64_t j = 0; j <= x_hi - x_lo; ++j) {
                        const int64_t li = li0 + j;
                        if (e >= last[li] || !row.ok[j]) {
                            continue;
                        }
                        const T fx = static_cast<T>(x_lo + j);
                        PairEval<T> p;
                        p.G = row.G[j];
                        const T raw = s.opacity * p.G;
                        p.clamped = raw > alpha_max;
                        p.alpha = p.clamped ? alpha_max : raw;
                        if (p.alpha < alpha_min) {
                            continue;
                        }
                        p.z = row.z[j];
                        p.u = row.u[j];
                        p.v = row.v[j];
                        p.c2 = row.c2[j];
                        p.use3d = row.use3d[j];
                        p.hu[0] = fx * s.m[6] - s.m[0];
                        p.hu[1] = fx * s.m[7] - s.m[1];
                        p.hu[2] = fx * s.m[8] - s.m[2];
                        p.hv[0] = fy * s.m[6] - s.m[3];
                        p.hv[1] = fy * s.m[7] - s.m[4];
                        p.hv[2] = fy * s.m[8] - s.m[5];
                        const T one_minus = T(1) - p.alpha;
                        const T t_before = trans[li] / one_minus;
                        const T w = p.alpha * t_before;

                        T dL_dalpha = T(0);
                        T* rst = rest.data() + li * C;
                        const T* gc = gch.data() + li * C;
                        for (int64_t c = 0; c < C; ++c) {
                            g_col[c] += gc[c] * w;
                            dL_dalpha += gc[c] * (color[c] - rst[c]);
                            rst[c] = p.alpha * color[c] + one_minus * rst[c];
                        }
                        const T e_val = D2[li] + A[li] * p.z * p.z - T(2) * D[li] * p.z;
                        dL_dalpha += gz[li] * (p.z - rest_z[li]) + gd[li] * (e_val - rest_e[li]);
                        rest_z[li] = p.alpha * p.z + one_minus * rest_z[li];
                        rest_e[li] = p.alpha * e_val + one_minus * rest_e[li];
                        dL_dalpha = dL_dalpha * t_before + ga[li] * t_final[li] / one_minus;

                        T dL_dz = gz[li] * w + gd[li] * w * T(2) * (A[li] * p.z - D[li]);
                        if (e == median_pos[li]) {
                            dL_dz += gm[li];
                        }
                        trans[li] = t_before;

                        T dL_dG = T(0);
                        if (!p.clamped) {
                            g_op += dL_dalpha * p.G;
                            dL_dG = dL_dalpha * s.opacity;
                        }
                        const T dL_drho = T(-0.5) * p.G * dL_dG;
                        if (p.use3d) {
                            const T dL_du = dL_drho * T(2) * p.u + dL_dz * s.m[6];
                            const T dL_dv = dL_drho * T(2) * p.v + dL_dz * s.m[7];
                            g_M[6] += dL_dz * p.u;
                            g_M[7] += dL_dz * p.v;
                            g_M[8] += dL_dz;
                            const T g0 = dL_du / p.c2;
                            const T g1 = dL_dv / p.c2;
                            const T g2 = -(dL_du * p.u + dL_dv * p.v) / p.c2;
                            // c = hu x hv: dL/dhu = hv x g, dL/dhv = g x hu.
                            const T dhu0 = p.hv[1] * g2 - p.hv[2] * g1;
                            const T dhu1 = p.hv[2] * g0 - p.hv[0] * g2;
                            const T dhu2 = p.hv[0] * g1 - p.hv[1] * g0;
                            const T dhv0 = g1 * p.hu[2] - g2 * p.hu[1];
                            const T dhv1 = g2 * p.hu[0] - g0 * p.hu[2];
                            const T dhv2 = g0 * p.hu[1] - g1 * p.hu[0];
                            g_M[0] -= dhu0;
                            g_M[1] -= dhu1;
                            g_M[2] -= dhu2;
                            g_M[3] -= dhv0;
                            g_M[4] -= dhv1;
                            g_M[5] -= dhv2;
                            g_M[6] += fx * dhu0 + fy * dhv0;
                            g_M[7] += fx * dhu1 + fy * dhv1;
                            g_M[8] += fx * dhu2 + fy * dhv2;
                        } else {
                            g_mu[0] += dL_drho * inv_sq * T(2) * (s.mx - fx);
                            g_mu[1] += dL_drho * inv_sq * T(2) * (s.my - fy);
                            g_M[8] += dL_dz;
                        }
                    }
                }
                std::copy(grad.begin(), grad.end(), slots + static_cast<int64_t>(e) * slot_size);
            }
        }
    }
}

std::vector<torch::Tensor> backward(
    torch::Tensor means2d,
    torch::Tensor transforms,
    torch::Tensor opacities,
    torch::Tensor channels,
    torch::Tensor rects,
    torch::Tensor order,
    torch::Tensor offsets,
    torch::Tensor isect,
    torch::Tensor state,
    torch::Tensor index,
    torch::Tensor g_image,
    torch::Tensor g_alpha,
    torch::Tensor g_depth_sum,
    torch::Tensor g_median,
    torch::Tensor g_distortion,
    int64_t width,
    int64_t height,
    int64_t tile_size,
    double alpha_min,
    double alpha_max,
    double transmittance_min,
    double median_transmittance,
    double lowpass_inv_sq,
    double near,
    int64_t num_threads,
    bool poison) {
    check_inputs(means2d, transforms, opacities, channels, rects);
    const TileGrid grid(width, height, tile_size);
    const Constants k{alpha_min, alpha_max, transmittance_min, median_transmittance, lowpass_inv_sq, near};
    const int64_t n = means2d.size(0);
    const int64_t C = channels.size(1);
    const int64_t n_isect = isect.size(0);
    const int64_t slot_size = kSlotFixed + C;
    const auto opts = like(means2d);
    g_image = g_image.contiguous();
    g_alpha = g_alpha.contiguous();
    g_depth_sum = g_depth_sum.contiguous();
    g_median = g_median.contiguous();
    g_distortion = g_distortion.contiguous();
    auto slots = allocate({n_isect, slot_size}, opts, poison);
    auto d_means2d = torch::zeros({n, 2}, opts);
    auto d_transforms = torch::zeros({n, 3, 3}, opts);
    auto d_opacities = torch::zeros({n}, opts);
    auto d_channels = torch::zeros({n, C}, opts);

    AT_DISPATCH_FLOATING_TYPES(means2d.scalar_type(), "g4splat_raster_backward", [&] {
        const auto surfels = pack_surfels<scalar_t>(order, means2d, transforms, opacities, rects, k);
        const auto colors = pack_channels<scalar_t>(order, channels);
        scalar_t* sl = slots.data_ptr<scalar_t>();
        backward_impl<scalar_t>(
            surfels, colors, C, offsets.data_ptr<int32_t>(), isect.data_ptr<int32_t>(), grid, k,
            resolve_threads(num_threads), state.data_ptr<scalar_t>(), index.data_ptr<int32_t>(),
            g_image.data_ptr<scalar_t>(), g_alpha.data_ptr<scalar_t>(), g_depth_sum.data_ptr<scalar_t>(),
            g_median.data_ptr<scalar_t>(), g_distortion.data_ptr<scalar_t>(), sl);
        const int32_t* ord = order.data_ptr<int32_t>();
        const int32_t* lst = isect.data_ptr<int32_t>();
        scalar_t* dmu = d_means2d.data_ptr<scalar_t>();
        scalar_t* dM = d_transforms.data_ptr<scalar_t>();
        scalar_t* dop = d_opacities.data_ptr<scalar_t>();
        scalar_t* dch = d_channels.data_ptr<scalar_t>();
        for (int64_t e = 0; e < n_isect; ++e) {
            const int64_t g = ord[lst[e]];
            const scalar_t* s = sl + e * slot_size;
            dmu[g * 2] += s[0];
            dmu[g * 2 + 1] += s[1];
            for (int q = 0; q < 9; ++q) {
                dM[g * 9 + q] += s[2 + q];
            }
            dop[g] += s[11];
            for (int64_t c = 0; c < C; ++c) {
                dch[g * C + c] += s[kSlotFixed + c];
            }
        }
    });
    return {d_means2d, d_transforms, d_opacities, d_channels};
}

}  // namespace

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
    m.doc() = "g4splat: native CPU compositing of 2D Gaussian surfels (see semantics.md)";
    m.def("bin_surfels", &bin_surfels, "depth order of visible surfels and per-tile lists");
    m.def("forward", &forward, "composite surfels front to back");
    m.def("backward", &backward, "analytic backward of forward");
    m.def("project_forward", &project_forward, "per-surfel projection and coverage boxes");
    m.def("project_backward", &project_backward, "analytic backward of project_forward");
    m.def("max_threads", []() { return omp_get_max_threads(); }, "OpenMP threads available");
}
