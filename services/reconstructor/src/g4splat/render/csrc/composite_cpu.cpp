// Native CPU compositing for 2D Gaussian surfels (2DGS, Huang et al. SIGGRAPH 2024).
//
// The per-surfel projection is in project_cpu.cpp (twin of projection.py); this file does the
// per-pixel part and its analytic backward, following ../semantics.md exactly:
//   bin_surfels : depth sort of the visible surfels and their lists per 16x16 tile
//   composite_forward : per tile (OpenMP, dynamic), surfels front to back over the pixels of their
//                 coverage box, early stop per pixel and per tile
//   composite_backward : per tile, back to front, recovering transmittance by division as the
//                 3DGS/2DGS CUDA kernels do; gradients go to one slot per (tile, surfel)
//                 entry, then a serial pass adds the slots per surfel (no atomics, and the
//                 result does not depend on the thread count).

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

// Pixels evaluated together: one AVX2 vector of floats. Rows of a tile are processed in aligned
// groups of kLanes pixels with masks; a tile's per-pixel state has rows of `lane_stride(tile)`.
constexpr int32_t kLanes = 8;

inline int64_t lane_stride(int64_t tile) { return (tile + kLanes - 1) / kLanes * kLanes; }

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

// The per-pair maths of semantics.md for one surfel over pixels x0 .. x0 + kLanes - 1 of row y,
// up to the opacity: forward and backward both call it, so the backward sees bit-identical alphas.
template <typename T>
struct RowEval {
    T G[kLanes];  // max of the surfel and low-pass Gaussians
    T z[kLanes];  // pair depth
    T u[kLanes], v[kLanes], inv_c2[kLanes];  // intersection in surfel units, 1 / cross product z
    int32_t use3d[kLanes];  // the surfel Gaussian won over the low-pass filter
    int32_t ok[kLanes];  // c2 != 0, within the widened cutoff, not nearer than near
};

template <typename T>
inline void eval_row(const Surfel<T>& s, int64_t y, int64_t x0, T inv_sq, T near, RowEval<T>& row) {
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
    T* __restrict IC2 = row.inv_c2;
    int32_t* __restrict USE = row.use3d;
    int32_t* __restrict OK = row.ok;
    for (int32_t j = 0; j < kLanes; ++j) {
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
        IC2[j] = T(1) / c2_safe;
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
    const at::Tensor& means2d,
    const at::Tensor& transforms,
    const at::Tensor& opacities,
    const at::Tensor& channels,
    const at::Tensor& rects) {
    const int64_t n = means2d.size(0);
    TORCH_CHECK(means2d.dim() == 2 && means2d.size(1) == 2, "means2d must be [N, 2]");
    TORCH_CHECK(transforms.dim() == 3 && transforms.size(0) == n && transforms.size(1) == 3 && transforms.size(2) == 3,
                "transforms must be [N, 3, 3]");
    TORCH_CHECK(opacities.dim() == 1 && opacities.size(0) == n, "opacities must be [N]");
    TORCH_CHECK(channels.dim() == 2 && channels.size(0) == n, "channels must be [N, C]");
    TORCH_CHECK(rects.dim() == 2 && rects.size(0) == n && rects.size(1) == 4 && rects.scalar_type() == at::kInt,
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
    const at::Tensor& order,
    const at::Tensor& means2d,
    const at::Tensor& transforms,
    const at::Tensor& opacities,
    const at::Tensor& rects,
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
std::vector<T> pack_channels(const at::Tensor& order, const at::Tensor& channels) {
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

}  // namespace

std::vector<at::Tensor> bin_surfels(
    at::Tensor rects, at::Tensor depths, int64_t width, int64_t height, int64_t tile_size) {
    TORCH_CHECK(rects.scalar_type() == at::kInt && rects.dim() == 2 && rects.size(1) == 4, "rects must be int32 [N, 4]");
    TORCH_CHECK(depths.dim() == 1 && depths.size(0) == rects.size(0), "depths must be [N]");
    TORCH_CHECK(tile_size > 0 && width > 0 && height > 0, "bad image or tile size");
    rects = rects.contiguous();
    const at::Tensor keys = depths.detach().to(at::kDouble).contiguous();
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

    auto offsets = at::empty({grid.count() + 1}, at::kInt);
    auto isect = at::empty({n_isect}, at::kInt);
    auto order_t = at::empty({static_cast<int64_t>(order.size())}, at::kInt);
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

namespace {


// --------------------------------------------------------------------------------------------
// Forward
// --------------------------------------------------------------------------------------------

// Per-pixel state saved for the backward: [H, W, 4] (T_final, A, D, D2) and int [H, W, 2]
// (list position after the last composited surfel, list position of the median surfel or -1).
enum StateField { kTransmittance = 0, kWeightSum = 1, kDepthSum = 2, kDepthSqSum = 3, kStateFields = 4 };
enum IndexField { kLast = 0, kMedian = 1, kIndexFields = 2 };

// Per-pixel compositing state of one tile, one array per quantity (structure of arrays), so
// that the loops over the pixels of a row vectorise.
template <typename T>
struct TileForwardState {
    std::vector<T> trans, acc, wsum, dsum, d2sum, median;  // acc: C planes
    std::vector<int32_t> last, median_pos, done;
    explicit TileForwardState(size_t plane, int64_t C)
        : trans(plane), acc(plane * C), wsum(plane), dsum(plane), d2sum(plane), median(plane), last(plane),
          median_pos(plane), done(plane) {}
};

// Composites one surfel over the lanes lo..hi of a group of kLanes pixels at tile index li0;
// returns how many of them stopped. Same decisions as semantics.md, written branch-free.
template <typename T>
inline int32_t composite_row(
    const RowEval<T>& row, int32_t lo, int32_t hi, int64_t li0, int32_t e, T opacity, const T* color, int64_t C,
    size_t plane, T alpha_min, T alpha_max, T t_min, T t_median, TileForwardState<T>& st, T* weights) {
    T* __restrict trans = st.trans.data() + li0;
    T* __restrict wsum = st.wsum.data() + li0;
    T* __restrict dsum = st.dsum.data() + li0;
    T* __restrict d2sum = st.d2sum.data() + li0;
    T* __restrict median = st.median.data() + li0;
    int32_t* __restrict last = st.last.data() + li0;
    int32_t* __restrict median_pos = st.median_pos.data() + li0;
    int32_t* __restrict done = st.done.data() + li0;
    T* __restrict w_out = weights;
    const T* __restrict G = row.G;
    const T* __restrict Z = row.z;
    const int32_t* __restrict ok = row.ok;
    int32_t stops = 0;
#pragma omp simd reduction(+ : stops)
    for (int32_t j = 0; j < kLanes; ++j) {
        const T raw = opacity * G[j];
        const T alpha = raw > alpha_max ? alpha_max : raw;
        const int32_t hit = (j >= lo) & (j <= hi) & ok[j] & (done[j] == 0) & (alpha >= alpha_min);
        const T t_before = trans[j];
        const T t_after = t_before * (T(1) - alpha);
        const int32_t stop = hit & (t_after < t_min);
        const int32_t composite = hit & !stop;
        const T w = composite ? alpha * t_before : T(0);
        const T z = Z[j];
        wsum[j] += w;
        dsum[j] += w * z;
        d2sum[j] += w * z * z;
        const int32_t is_median = composite & (t_before > t_median) & (t_after <= t_median);
        median[j] = is_median ? z : median[j];
        median_pos[j] = is_median ? e : median_pos[j];
        trans[j] = composite ? t_after : t_before;
        last[j] = composite ? e + 1 : last[j];
        done[j] = stop ? 1 : done[j];
        stops += stop;
        w_out[j] = w;
    }
    for (int64_t c = 0; c < C; ++c) {
        T* __restrict a = st.acc.data() + c * plane + li0;
        const T value = color[c];
#pragma omp simd
        for (int32_t j = 0; j < kLanes; ++j) {
            a[j] += w_out[j] * value;
        }
    }
    return stops;
}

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
        const int64_t stride = lane_stride(ts);
        const size_t plane = static_cast<size_t>(stride * ts);
        TileForwardState<T> st(plane, C);
        RowEval<T> row;
        T weights[kLanes];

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

            std::fill(st.trans.begin(), st.trans.end(), T(1));
            std::fill(st.acc.begin(), st.acc.end(), T(0));
            std::fill(st.wsum.begin(), st.wsum.end(), T(0));
            std::fill(st.dsum.begin(), st.dsum.end(), T(0));
            std::fill(st.d2sum.begin(), st.d2sum.end(), T(0));
            std::fill(st.median.begin(), st.median.end(), T(0));
            std::fill(st.last.begin(), st.last.end(), start);
            std::fill(st.median_pos.begin(), st.median_pos.end(), -1);
            std::fill(st.done.begin(), st.done.end(), 0);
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
                    const int64_t a = x_lo - px0, b = x_hi - px0;
                    for (int64_t base = a / kLanes * kLanes; base <= b; base += kLanes) {
                        eval_row(s, y, px0 + base, inv_sq, near, row);
                        const int64_t li0 = (y - py0) * stride + base;
                        n_done += composite_row(row, static_cast<int32_t>(a - base), static_cast<int32_t>(b - base), li0,
                                                e, s.opacity, color, C, plane, alpha_min, alpha_max, t_min, t_median,
                                                st, weights);
                    }
                }
            }

            for (int64_t y = py0; y <= py1; ++y) {
                for (int64_t x = px0; x <= px1; ++x) {
                    const int64_t li = (y - py0) * stride + (x - px0);
                    const int64_t pix = y * grid.width + x;
                    for (int64_t c = 0; c < C; ++c) {
                        out_image[pix * C + c] = st.acc[c * plane + li];
                    }
                    out_alpha[pix] = T(1) - st.trans[li];
                    out_depth_sum[pix] = st.dsum[li];
                    out_median[pix] = st.median[li];
                    out_distortion[pix] = st.wsum[li] * st.d2sum[li] - st.dsum[li] * st.dsum[li];
                    T* state = out_state + pix * kStateFields;
                    state[kTransmittance] = st.trans[li];
                    state[kWeightSum] = st.wsum[li];
                    state[kDepthSum] = st.dsum[li];
                    state[kDepthSqSum] = st.d2sum[li];
                    out_index[pix * kIndexFields + kLast] = st.last[li];
                    out_index[pix * kIndexFields + kMedian] = st.median_pos[li];
                }
            }
        }
    }
}

at::TensorOptions like(const at::Tensor& t) { return at::TensorOptions().dtype(t.scalar_type()); }

at::Tensor allocate(at::IntArrayRef shape, at::TensorOptions opts, bool poison) {
    if (poison) {
        return opts.dtype() == at::kInt ? at::full(shape, -7, opts)
                                              : at::full(shape, std::numeric_limits<double>::quiet_NaN(), opts);
    }
    return at::empty(shape, opts);
}

}  // namespace

std::vector<at::Tensor> composite_forward(
    at::Tensor means2d,
    at::Tensor transforms,
    at::Tensor opacities,
    at::Tensor channels,
    at::Tensor rects,
    at::Tensor order,
    at::Tensor offsets,
    at::Tensor isect,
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
    auto index = allocate({height, width, kIndexFields}, at::TensorOptions().dtype(at::kInt), poison);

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

namespace {


// --------------------------------------------------------------------------------------------
// Backward
// --------------------------------------------------------------------------------------------

// Gradient slot per (tile, surfel) entry: d means2d (2), d transform (9), d opacity (1), d channels (C).
constexpr int64_t kSlotFixed = 12;

// Per-pixel backward state of one tile, structure of arrays (see TileForwardState).
template <typename T>
struct TileBackwardState {
    // Running transmittance, and the value "behind" the current surfel for each channel, for
    // depth and for the distortion term (3DGS's accum_rec).
    std::vector<T> trans, rest, rest_z, rest_e;
    std::vector<T> g_ch, g_alpha, g_depth, g_median, g_dist;  // output gradients
    std::vector<T> t_final, A, D, D2;
    std::vector<int32_t> last, median_pos;
    explicit TileBackwardState(size_t plane, int64_t C)
        : trans(plane), rest(plane * C), rest_z(plane), rest_e(plane), g_ch(plane * C), g_alpha(plane),
          g_depth(plane), g_median(plane), g_dist(plane), t_final(plane), A(plane), D(plane), D2(plane),
          last(plane), median_pos(plane) {}
};

// Per-pixel values of one row that the three passes of backward_row share.
template <typename T>
struct RowBackward {
    T alpha[kLanes], t_before[kLanes], w[kLanes], d_alpha[kLanes];
    int32_t active[kLanes], clamped[kLanes];
};

// Back-propagates through one surfel over the lanes lo..hi of a group of kLanes pixels (tile
// index li0, first pixel x0), undoing its compositing step in the per-pixel state, and adds its
// gradients to `grad` (slot layout).
template <typename T>
inline void backward_row(
    const Surfel<T>& s, const RowEval<T>& row, int32_t lo, int32_t hi, int64_t li0, int64_t x0, int64_t y, int32_t e,
    const T* color, int64_t C, size_t plane, T alpha_min, T alpha_max, T inv_sq, TileBackwardState<T>& st,
    RowBackward<T>& rb, T* grad) {
    const T opacity = s.opacity;
    {
        T* __restrict trans = st.trans.data() + li0;
        const int32_t* __restrict last = st.last.data() + li0;
        T* __restrict alpha_out = rb.alpha;
        T* __restrict tb_out = rb.t_before;
        T* __restrict w_out = rb.w;
        T* __restrict da_out = rb.d_alpha;
        int32_t* __restrict act_out = rb.active;
        int32_t* __restrict clamp_out = rb.clamped;
        const T* __restrict G = row.G;
        const int32_t* __restrict ok = row.ok;
#pragma omp simd
        for (int32_t j = 0; j < kLanes; ++j) {
            const T raw = opacity * G[j];
            const int32_t clamped = raw > alpha_max;
            const T alpha = clamped ? alpha_max : raw;
            const int32_t active = (j >= lo) & (j <= hi) & ok[j] & (e < last[j]) & (alpha >= alpha_min);
            const T t_before = trans[j] / (T(1) - alpha);
            trans[j] = active ? t_before : trans[j];
            alpha_out[j] = alpha;
            tb_out[j] = t_before;
            w_out[j] = active ? alpha * t_before : T(0);
            da_out[j] = T(0);
            act_out[j] = active;
            clamp_out[j] = clamped;
        }
    }
    T* g_col = grad + kSlotFixed;
    for (int64_t c = 0; c < C; ++c) {
        T* __restrict rest = st.rest.data() + c * plane + li0;
        const T* __restrict gc = st.g_ch.data() + c * plane + li0;
        const T* __restrict alpha = rb.alpha;
        const T* __restrict w = rb.w;
        const int32_t* __restrict active = rb.active;
        T* __restrict d_alpha = rb.d_alpha;
        const T value = color[c];
        T sum = T(0);
#pragma omp simd reduction(+ : sum)
        for (int32_t j = 0; j < kLanes; ++j) {
            sum += gc[j] * w[j];
            d_alpha[j] += active[j] ? gc[j] * (value - rest[j]) : T(0);
            rest[j] = active[j] ? alpha[j] * value + (T(1) - alpha[j]) * rest[j] : rest[j];
        }
        g_col[c] += sum;
    }

    T* __restrict rest_z = st.rest_z.data() + li0;
    T* __restrict rest_e = st.rest_e.data() + li0;
    const T* __restrict gz = st.g_depth.data() + li0;
    const T* __restrict gd = st.g_dist.data() + li0;
    const T* __restrict gm = st.g_median.data() + li0;
    const T* __restrict ga = st.g_alpha.data() + li0;
    const T* __restrict t_final = st.t_final.data() + li0;
    const T* __restrict A = st.A.data() + li0;
    const T* __restrict D = st.D.data() + li0;
    const T* __restrict D2 = st.D2.data() + li0;
    const int32_t* __restrict median_pos = st.median_pos.data() + li0;
    const T* __restrict alpha = rb.alpha;
    const T* __restrict t_before = rb.t_before;
    const T* __restrict w = rb.w;
    const T* __restrict d_alpha_ch = rb.d_alpha;
    const int32_t* __restrict active = rb.active;
    const int32_t* __restrict clamped = rb.clamped;
    const T* __restrict G = row.G;
    const T* __restrict Z = row.z;
    const T* __restrict U = row.u;
    const T* __restrict V = row.v;
    const T* __restrict IC2 = row.inv_c2;
    const int32_t* __restrict use3d = row.use3d;
    const T m0 = s.m[0], m1 = s.m[1], m2 = s.m[2], m3 = s.m[3], m4 = s.m[4], m5 = s.m[5];
    const T m6 = s.m[6], m7 = s.m[7], m8 = s.m[8];
    const T fy = static_cast<T>(y);
    const T hv0 = fy * m6 - m3, hv1 = fy * m7 - m4, hv2 = fy * m8 - m5;
    const T fx0 = static_cast<T>(x0);
    T s_mx = 0, s_my = 0, s_op = 0;
    T s0 = 0, s1 = 0, s2 = 0, s3 = 0, s4 = 0, s5 = 0, s6 = 0, s7 = 0, s8 = 0;
#pragma omp simd reduction(+ : s_mx, s_my, s_op, s0, s1, s2, s3, s4, s5, s6, s7, s8)
    for (int32_t j = 0; j < kLanes; ++j) {
        const int32_t act = active[j];
        const T a = alpha[j];
        const T keep = T(1) - a;
        const T z = Z[j];
        const T e_val = D2[j] + A[j] * z * z - T(2) * D[j] * z;
        T dA = d_alpha_ch[j] + gz[j] * (z - rest_z[j]) + gd[j] * (e_val - rest_e[j]);
        rest_z[j] = act ? a * z + keep * rest_z[j] : rest_z[j];
        rest_e[j] = act ? a * e_val + keep * rest_e[j] : rest_e[j];
        dA = dA * t_before[j] + ga[j] * t_final[j] / keep;
        const T wj = w[j];
        const T dz = gz[j] * wj + gd[j] * wj * T(2) * (A[j] * z - D[j]) + (median_pos[j] == e ? gm[j] : T(0));
        const int32_t free_alpha = act & !clamped[j];
        const T g = G[j];
        s_op += free_alpha ? dA * g : T(0);
        const T d_rho = free_alpha ? T(-0.5) * g * dA * opacity : T(0);
        // Surfel Gaussian won: through (u, v) = (c_1, c_2) / c_3, c = h_u x h_v.
        const T u = U[j], v = V[j], ic2 = IC2[j];
        const T du = d_rho * T(2) * u + dz * m6;
        const T dv = d_rho * T(2) * v + dz * m7;
        const T g0 = du * ic2, g1 = dv * ic2, g2 = -(du * u + dv * v) * ic2;
        const T fx = fx0 + static_cast<T>(j);
        const T hu0 = fx * m6 - m0, hu1 = fx * m7 - m1, hu2 = fx * m8 - m2;
        const T dhu0 = hv1 * g2 - hv2 * g1, dhu1 = hv2 * g0 - hv0 * g2, dhu2 = hv0 * g1 - hv1 * g0;
        const T dhv0 = g1 * hu2 - g2 * hu1, dhv1 = g2 * hu0 - g0 * hu2, dhv2 = g0 * hu1 - g1 * hu0;
        const int32_t m3d = act & use3d[j];
        const int32_t m2d = act & !use3d[j];
        s0 += m3d ? -dhu0 : T(0);
        s1 += m3d ? -dhu1 : T(0);
        s2 += m3d ? -dhu2 : T(0);
        s3 += m3d ? -dhv0 : T(0);
        s4 += m3d ? -dhv1 : T(0);
        s5 += m3d ? -dhv2 : T(0);
        s6 += m3d ? dz * u + fx * dhu0 + fy * dhv0 : T(0);
        s7 += m3d ? dz * v + fx * dhu1 + fy * dhv1 : T(0);
        s8 += act ? (m3d ? dz + fx * dhu2 + fy * dhv2 : dz) : T(0);
        // Low-pass filter won: through rho_2d = inv_sq |(x, y) - mu|^2; z is the centre depth.
        s_mx += m2d ? d_rho * inv_sq * T(2) * (s.mx - fx) : T(0);
        s_my += m2d ? d_rho * inv_sq * T(2) * (s.my - fy) : T(0);
    }
    grad[0] += s_mx;
    grad[1] += s_my;
    grad[2] += s0;
    grad[3] += s1;
    grad[4] += s2;
    grad[5] += s3;
    grad[6] += s4;
    grad[7] += s5;
    grad[8] += s6;
    grad[9] += s7;
    grad[10] += s8;
    grad[11] += s_op;
}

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
        const int64_t stride = lane_stride(ts);
        const size_t plane = static_cast<size_t>(stride * ts);
        TileBackwardState<T> st(plane, C);
        std::vector<T> grad(static_cast<size_t>(slot_size));
        RowEval<T> row;
        RowBackward<T> rb;

#pragma omp for schedule(dynamic, 1)
        for (int64_t tile = 0; tile < n_tiles; ++tile) {
            const int64_t tx = tile % grid.tiles_x;
            const int64_t ty = tile / grid.tiles_x;
            const int64_t px0 = tx * ts, py0 = ty * ts;
            const int64_t px1 = std::min(px0 + ts, grid.width) - 1;
            const int64_t py1 = std::min(py0 + ts, grid.height) - 1;
            const int32_t start = offsets[tile];
            const int32_t end = offsets[tile + 1];

            // Lanes outside the image keep last = start: never active.
            std::fill(st.trans.begin(), st.trans.end(), T(1));
            std::fill(st.t_final.begin(), st.t_final.end(), T(1));
            std::fill(st.last.begin(), st.last.end(), start);
            std::fill(st.median_pos.begin(), st.median_pos.end(), -1);
            for (auto* v : {&st.rest, &st.g_ch, &st.rest_z, &st.rest_e, &st.g_alpha, &st.g_depth, &st.g_median,
                            &st.g_dist, &st.A, &st.D, &st.D2}) {
                std::fill(v->begin(), v->end(), T(0));
            }
            int32_t max_last = start;
            for (int64_t y = py0; y <= py1; ++y) {
                for (int64_t x = px0; x <= px1; ++x) {
                    const int64_t li = (y - py0) * stride + (x - px0);
                    const int64_t pix = y * grid.width + x;
                    const T* sv = state + pix * kStateFields;
                    st.trans[li] = sv[kTransmittance];
                    st.t_final[li] = sv[kTransmittance];
                    st.A[li] = sv[kWeightSum];
                    st.D[li] = sv[kDepthSum];
                    st.D2[li] = sv[kDepthSqSum];
                    st.last[li] = index[pix * kIndexFields + kLast];
                    st.median_pos[li] = index[pix * kIndexFields + kMedian];
                    max_last = std::max(max_last, st.last[li]);
                    for (int64_t c = 0; c < C; ++c) {
                        st.g_ch[c * plane + li] = g_image[pix * C + c];
                    }
                    st.g_alpha[li] = g_alpha[pix];
                    st.g_depth[li] = g_depth_sum[pix];
                    st.g_median[li] = g_median[pix];
                    st.g_dist[li] = g_distortion[pix];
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
                const int64_t ya = std::max<int64_t>(s.y0, py0), yb = std::min<int64_t>(s.y1, py1);
                const int64_t xa = std::max<int64_t>(s.x0, px0), xb = std::min<int64_t>(s.x1, px1);
                for (int64_t y = ya; y <= yb; ++y) {
                    int64_t x_lo, x_hi;
                    if (!row_span(s, y, xa, xb, x_lo, x_hi)) {
                        continue;
                    }
                    const int64_t a = x_lo - px0, b = x_hi - px0;
                    const int64_t row_li = (y - py0) * stride;
                    bool any = false;
                    for (int64_t x = a; x <= b; ++x) {
                        any |= e < st.last[row_li + x];
                    }
                    if (!any) {
                        continue;
                    }
                    for (int64_t base = a / kLanes * kLanes; base <= b; base += kLanes) {
                        eval_row(s, y, px0 + base, inv_sq, near, row);
                        backward_row(s, row, static_cast<int32_t>(a - base), static_cast<int32_t>(b - base),
                                     row_li + base, px0 + base, y, e, color, C, plane, alpha_min, alpha_max, inv_sq,
                                     st, rb, grad.data());
                    }
                }
                std::copy(grad.begin(), grad.end(), slots + static_cast<int64_t>(e) * slot_size);
            }
        }
    }
}

}  // namespace

std::vector<at::Tensor> composite_backward(
    at::Tensor means2d,
    at::Tensor transforms,
    at::Tensor opacities,
    at::Tensor channels,
    at::Tensor rects,
    at::Tensor order,
    at::Tensor offsets,
    at::Tensor isect,
    at::Tensor state,
    at::Tensor index,
    at::Tensor g_image,
    at::Tensor g_alpha,
    at::Tensor g_depth_sum,
    at::Tensor g_median,
    at::Tensor g_distortion,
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
    auto d_means2d = at::zeros({n, 2}, opts);
    auto d_transforms = at::zeros({n, 3, 3}, opts);
    auto d_opacities = at::zeros({n}, opts);
    auto d_channels = at::zeros({n, C}, opts);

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

int max_threads() { return omp_get_max_threads(); }
