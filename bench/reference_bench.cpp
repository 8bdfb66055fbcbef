// Frame times of the scalar reference caster: 512×512 frames of the demo phantom (three
// channels, 256×256×64), shading on, camera orbiting the volume so that no two frames are
// alike. Run: ./build/tinviz_bench  (each frame takes seconds: iterations are few).
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>

#include "host/phantom.h"
#include "reference/reference_caster.h"

namespace {

using namespace tinviz;

const Volume& phantom() {
    static const Volume volume = makePhantom();
    return volume;
}

void referenceFrame(benchmark::State& state) {
    const Volume& volume = phantom();
    Scene scene = phantomScene();
    scene.render.width = scene.render.height = int(state.range(0));
    scene.lighting.shading = state.range(1) != 0;
    RenderSetup setup = resolveScene(scene, volume);  // windows and tables: once
    const auto extent = volume.extentUm();
    int frame = 0;
    for (auto _ : state) {
        const double angle = 2 * std::numbers::pi * frame++ / 36;
        setup.view = frameBox({extent[0], extent[1], extent[2]}, {std::sin(angle), 0.5, std::cos(angle)},
                              {0, -1, 0}, 30, setup.camera.width, setup.camera.height);
        setup.camera = viewingPyramid(setup.view, setup.camera.width, setup.camera.height);
        benchmark::DoNotOptimize(renderReference(volume, setup));
    }
    state.counters["frames/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

BENCHMARK(referenceFrame)
    ->ArgNames({"size", "shading"})
    ->Args({512, 1})
    ->Args({512, 0})
    ->Iterations(3)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
