#pragma once
// mrnav sim bench --rooms: the generated-room benchmark (cmd_sim_bench.cpp). `mrnav sim bench` without
// --rooms is the renderer-cost bench (cmd_sim.cpp), which adds these options to its own.
#include <string>

#include <CLI/CLI.hpp>

namespace mrnav::cli {

struct RoomBenchArgs {
  std::string rooms;             // "A-B" or "A": room seeds
  int starts = 1;                // per room: the room's start, then starts jittered from the room seed
  std::string pathway = "all";   // one pathway or all of them
  int jobs = 1;                  // missions side by side (separate `mrnav sim run` processes)
  std::string size, config, style = "any", dir;
  bool changed = false;          // also every mission in the changed room (sim run --changed-room)
  bool json = false;
};

void add_room_bench_options(CLI::App& cmd, RoomBenchArgs& a);
int run_room_bench(const RoomBenchArgs& a);

}  // namespace mrnav::cli
