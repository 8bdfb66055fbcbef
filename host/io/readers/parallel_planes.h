#pragma once
// Decoding a stack's planes on several threads. Decoding is most of a load (libtiff undoing
// compression and predictors, byte swapping, widening to 16 bits); planes are independent, so
// each thread decodes a run of them through its own handle on the file (libtiff's TIFF* and
// a stream are not safe to share).
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "host/io/stack_loader.h"

namespace tinviz::readers {

// Decodes one plane (its index into the order the planes were given) with a thread's own state.
using PlaneDecoder = std::function<void(std::size_t plane)>;

// Makes a thread's decoder: opens its handle on the file, allocates its buffer.
using PlaneDecoderFactory = std::function<PlaneDecoder()>;

// Decodes `planes` on up to decodeThreads() threads, each taking a consecutive run of `order`
// (the planes in the order they lie in the file, so that every thread reads forwards). If
// planes fail, the failure of the one earliest in `order` is rethrown — the one a serial pass
// would have met first — so that a broken file gets the same message every time. `progress`
// (may be empty) is called on the calling thread as planes complete, with `path`.
void decodePlanes(const std::vector<std::size_t>& order, const PlaneDecoderFactory& make_decoder,
                  const std::string& path, const LoadProgress& progress);

// Progress of pass `pass` (0-based) of `passes` through the same planes, told as one load.
LoadProgress passProgress(const LoadProgress& progress, std::size_t pass, std::size_t passes);

// How many threads decode: the hardware's, at most 8 (past that, reading the file is the limit).
std::size_t decodeThreads();

}  // namespace tinviz::readers
