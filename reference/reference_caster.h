#pragma once
// The scalar reference ray caster: one thread, no acceleration structures, written to be read
// next to ../shared/METHOD.md. Every faster renderer is checked against it.
#include "host/accel/pyramid.h"
#include "host/io/image_io.h"
#include "host/scene/scene.h"
#include "host/io/volume.h"

namespace tinviz {

// What one ray gathered; the per-pixel images are made of these.
struct RayResult {
    float composite[3 * TZ_MAX_CHANNELS] = {};  // per channel RGB, background included (E5, E7)
    float combined[3] = {};                     // voxel-level merge, background included (E6, E8)
    float tau[TZ_MAX_CHANNELS] = {};            // transmittance left per channel
    bool hit = false;                           // did the ray meet the volume's box
    float first_t = 0;                          // ray parameter (µm) of the first sample
    int samples = 0;                            // samples taken
    float coverage = 0;                         // > 0: the ray met material (tz_ray_coverage)
};

// Casts one ray from `origin` along unit `dir` (µm, world space). Its first sample sits at
// max(t_enter, 0) + first_offset · step: renderReference passes tz_jitter(pixel) when the
// setup asks for jittered sampling, 0 otherwise. With level of detail (setup.params.lod_levels
// > 1) the ray reads the coarser levels from `pyramid`, which must then be the volume's.
RayResult castReferenceRay(const Volume& volume, const RenderSetup& setup, const float origin[3],
                           const float dir[3], float first_offset = 0.0f, const LodPyramid* pyramid = nullptr);

// Casts the ray of pixel (x, y) of the setup's camera (through its centre, jittered if asked).
RayResult castReferencePixel(const Volume& volume, const RenderSetup& setup, int x, int y,
                             const LodPyramid* pyramid = nullptr);

// Renders the frame the setup describes: every pixel, or adaptively (setup.sampling).
RenderResult renderReference(const Volume& volume, const RenderSetup& setup);
// The same with the volume's pyramid given (built by the caller, for several frames).
RenderResult renderReference(const Volume& volume, const RenderSetup& setup, const LodPyramid* pyramid);

}  // namespace tinviz
