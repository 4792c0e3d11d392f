#pragma once
// Generated rooms (`mrnav sim generate`, `mrnav sim bench --rooms`): a scenario file drawn from documented
// distributions (docs/rooms.md) by a room seed, so that navigation can be measured in rooms nobody tuned
// on. The same seed and style give the same file, byte for byte, on every platform: the draws come from
// std::mt19937_64 (whose sequence the standard fixes) through this file's own uniform and normal
// transforms (std:: distributions differ between standard libraries).
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "mrnav/sim/scenario.hpp"

namespace mrnav::sim {

enum class RoomStyle { Office, Corridor, Hall, Any };

// "office" | "corridor" | "hall" | "any"; throws InputError naming the value otherwise.
RoomStyle room_style(std::string_view name);
std::string room_style_name(RoomStyle style);

// The scenario file (TOML, the keys of config/scenarios/lab-6m.toml) of room `seed`. Style Any draws one
// of the three from the seed. Every room it returns parses and has a free path from start to goal
// (has_free_path); a draw that does not is redrawn from the next stream of the same seed.
std::string generate_room(uint64_t seed, RoomStyle style = RoomStyle::Any);

// Whether the robot's footprint can go from the start to the goal on the floor plan: a breadth-first
// search over cells of cell_m where the footprint is free at every heading (so the robot may turn
// anywhere on the path), from the start's cell to the goal's, both poses themselves free.
bool has_free_path(const Scenario& scenario, double cell_m = 0.1);

// The room a while later (a changed room, as between a morning and an afternoon): the lamp moved by up to
// 1.5 m and dimmed to 50-90% of its power, the ambient light scaled by 0.7 to 1.3, and one box or panel
// moved by up to 0.5 m or (one time in three) taken away, keeping a free path from start to goal. Drawn
// from `seed`; the same seed gives the same change.
Scenario changed_room(const Scenario& scenario, uint64_t seed);

}  // namespace mrnav::sim
