#include "host/scene/phantom.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "host/error.h"

namespace tinviz {

namespace {

// SplitMix64: a tiny, fully specified generator, so the phantom is identical on every
// platform (the distributions of <random> are implementation-defined).
struct SplitMix64 {
    std::uint64_t state;
    std::uint64_t next() {
        std::uint64_t z = (state += 0x9e3779b97f4a7c15ull);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
        return z ^ (z >> 31);
    }
    double uniform() { return double(next() >> 11) * (1.0 / 9007199254740992.0); }
    double gaussian() {  // Box–Muller
        const double u1 = std::max(uniform(), 1e-300), u2 = uniform();
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
    }
};

struct Sphere {
    double x, y, z, r, brightness;
};

constexpr double kMaxValue = 4095;  // a 12-bit camera
constexpr double kOffset = 110;     // the detector's dark level

}  // namespace

Volume makePhantom(const PhantomOptions& o) {
    for (int a = 0; a < 3; ++a)
        if (o.size[a] < 2) throw Error("phantom: every dimension needs at least 2 voxels");
    Volume v;
    v.size = o.size;
    v.spacing_um = o.spacing_um;
    v.sample_type = SampleType::UInt16;
    const std::size_t n = v.voxelCount();
    std::vector<float> shell(n, 0.f), vesicles(n, 0.f), dna(n, 0.f);

    const double ex = (o.size[0] - 1) * o.spacing_um[0], ey = (o.size[1] - 1) * o.spacing_um[1],
                 ez = (o.size[2] - 1) * o.spacing_um[2];
    const double cx = ex / 2, cy = ey / 2, cz = ez / 2;
    // The cell: an ellipsoid filling most of the field of view, flatter in z like a cell
    // lying on a coverslip.
    const double rx = 0.42 * ex, ry = 0.38 * ey, rz = 0.40 * ez;
    const double shell_sigma = 0.6;  // µm, the membrane's blurred thickness

    SplitMix64 rng{o.seed};
    std::vector<Sphere> spheres;
    while (spheres.size() < 60) {
        // Uniform inside the cell, clear of the nucleus region around the torus.
        const double x = (rng.uniform() * 2 - 1), y = (rng.uniform() * 2 - 1), z = (rng.uniform() * 2 - 1);
        const double q = x * x + y * y + z * z;
        if (q > 0.7 || q < 0.2) continue;
        spheres.push_back({cx + x * rx, cy + y * ry, cz + z * rz, 0.5 + 1.0 * rng.uniform(),
                           0.6 + 0.4 * rng.uniform()});
    }

    // The DNA torus, tilted 30° about x so that it reads as a ring in 3-D.
    const double major = 0.16 * std::min(ex, ey), minor = 0.35 * major;
    const double tilt = std::numbers::pi / 6, ct = std::cos(tilt), st = std::sin(tilt);

    for (int k = 0; k < o.size[2]; ++k) {
        const double z = k * o.spacing_um[2];
        for (int j = 0; j < o.size[1]; ++j) {
            const double y = j * o.spacing_um[1];
            for (int i = 0; i < o.size[0]; ++i) {
                const double x = i * o.spacing_um[0];
                const std::size_t idx = v.index(i, j, k);
                // Distance from the ellipsoid's surface, approximated by scaling the
                // normalised radius by the local radius.
                const double dx = (x - cx) / rx, dy = (y - cy) / ry, dz = (z - cz) / rz;
                const double rho = std::sqrt(dx * dx + dy * dy + dz * dz);
                const double local_r = std::sqrt((dx * dx * rx * rx + dy * dy * ry * ry + dz * dz * rz * rz) /
                                                 std::max(rho * rho, 1e-12));
                const double d_shell = (rho - 1.0) * local_r;
                shell[idx] = float(std::exp(-0.5 * d_shell * d_shell / (shell_sigma * shell_sigma)));

                const double px = x - cx, py = (y - cy) * ct + (z - cz) * st, pz = -(y - cy) * st + (z - cz) * ct;
                const double ring = std::sqrt(px * px + py * py) - major;
                const double d_torus = std::sqrt(ring * ring + pz * pz) - minor;
                dna[idx] = float(1.0 / (1.0 + std::exp(d_torus / 0.35)));
            }
        }
    }
    for (const Sphere& s : spheres) {
        const double reach = s.r + 1.5;
        const int i0 = std::max(0, int((s.x - reach) / o.spacing_um[0])), i1 = std::min(o.size[0] - 1, int((s.x + reach) / o.spacing_um[0]) + 1);
        const int j0 = std::max(0, int((s.y - reach) / o.spacing_um[1])), j1 = std::min(o.size[1] - 1, int((s.y + reach) / o.spacing_um[1]) + 1);
        const int k0 = std::max(0, int((s.z - reach) / o.spacing_um[2])), k1 = std::min(o.size[2] - 1, int((s.z + reach) / o.spacing_um[2]) + 1);
        for (int k = k0; k <= k1; ++k)
            for (int j = j0; j <= j1; ++j)
                for (int i = i0; i <= i1; ++i) {
                    const double dx = i * o.spacing_um[0] - s.x, dy = j * o.spacing_um[1] - s.y, dz = k * o.spacing_um[2] - s.z;
                    const double d = std::sqrt(dx * dx + dy * dy + dz * dz) - s.r;
                    float& dst = vesicles[v.index(i, j, k)];
                    dst = std::max(dst, float(s.brightness / (1.0 + std::exp(d / 0.25))));
                }
    }

    // Signal to counts: offset + signal, then shot noise (variance ∝ signal) and read noise.
    const double peak[3] = {1500, 2800, 2300};
    const std::vector<float>* signals[3] = {&shell, &vesicles, &dna};
    const char* names[3] = {"membrane", "vesicles", "dna"};
    for (int c = 0; c < 3; ++c) {
        Channel ch;
        ch.name = names[c];
        ch.voxels.resize(n);
        for (std::size_t idx = 0; idx < n; ++idx) {
            const double mean = kOffset + peak[c] * (*signals[c])[idx];
            double value = mean;
            if (o.noise) value += std::sqrt(2.0 * mean) * rng.gaussian() + 12.0 * rng.gaussian();
            ch.voxels[idx] = std::uint16_t(std::clamp(std::lround(value), 0l, long(kMaxValue)));
        }
        v.channels.push_back(std::move(ch));
    }
    return v;
}

Scene phantomScene() {
    Scene scene;
    const Rgb colours[3] = {{0.1f, 1.0f, 0.2f}, {1.0f, 0.15f, 0.1f}, {0.2f, 0.4f, 1.0f}};
    const char* names[3] = {"membrane", "vesicles", "DNA"};
    for (int c = 0; c < 3; ++c) {
        ChannelSettings ch;
        ch.name = names[c];
        ch.color = colours[c];
        // The membrane is thin but wraps everything: kept faint so the inside shows through.
        ch.transfer = c == 0 ? RampTransfer{0.25, 1.0, 0.12} : RampTransfer{0.15, 1.0, 0.5};
        scene.channels.push_back(ch);
    }
    return scene;
}

}  // namespace tinviz
