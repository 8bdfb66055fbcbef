#pragma once
// The tinviz subcommands. Each add* function registers one subcommand and its callback.
#include <array>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "host/stack_loader.h"

namespace tinviz::cli {

// Inputs every command that reads a volume shares.
struct InputOptions {
    std::vector<std::string> paths;
    std::vector<double> spacing;  // --spacing X,Y,Z
    bool demo = false;
};

void addInputOptions(CLI::App& command, InputOptions& options);
LoadedStacks loadInputs(const InputOptions& options);

// "X,Y,Z" flags arrive as vectors; this checks the count and names the flag.
std::array<double, 3> threeNumbers(const std::vector<double>& v, const char* flag);

void addRenderCommand(CLI::App& app);
void addInfoCommand(CLI::App& app);

}  // namespace tinviz::cli
