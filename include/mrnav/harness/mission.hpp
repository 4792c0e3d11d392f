#pragma once
// The closed-loop mission in simulation (`mrnav sim run`, `mrnav sim sweep`): the daemon core against
// the simulated world, on simulated time, in one thread, deterministic (same scenario, seed and options:
// the same result, on a loaded machine or an idle one).
//
//   world     sim::PioneerPty (ArcosServer, DiffDrive, collisions) on a REAL pseudo-terminal
//   robot     robot::ArcosClient (the driver) on that pty + pipeline::MotorLoop (stale-command stop, pulses,
//             clamping), odometry published through Latest<RobotState> as in mrnavd
//   camera    sim::Renderer at the robot's true pose at capture time, grey at the working size; for the
//             depth-grid pathway the depth through KinectDepthModel (metres -> 11-bit raw -> the Kinect
//             source's table), as Frame::depth_m
//   pipeline  pipeline::GpuStage (convert, pyramid, the pathway's GPU extensions) at capture time, then
//             pipeline::CpuStage (matcher, controller) `latency` later, on the odometry known then; the
//             command goes through Latest<MotorCommand> to the motor loop
//
// Each tick of simulated time (tick_s): the client's new bytes are delivered to the simulated robot
// (PioneerPty::receive with the count the driver wrote: pty bytes cross the kernel asynchronously, so
// waiting for the exact count is what makes delivery deterministic), the robot steps to the tick's time,
// its output is read by the driver until the count it sent has arrived, then the pipeline and the motor
// loop run at that time. Wall time only bounds how long a byte may take through the pty (an Error).
//
// The mission ends when the controller reports an outcome (reached, no progress, timed out) and the
// robot has come to rest, on a collision, or at the time limit; `reached` is judged against ground truth:
// the robot's true pose within tolerance_m and tolerance_deg of the scenario's goal.
//
// Contract: a MissionRunner is used by one thread; it owns (or borrows) the GPU context, the scene and
// the goal, and runs missions one after another.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mrnav/core/geometry.hpp"
#include "mrnav/pipeline/config.hpp"
#include "mrnav/nav/goal.hpp"
#include "mrnav/sim/scenario.hpp"

namespace mrnav::gpu {
class Context;
}
namespace mrnav::sim {
class Scene;
}

namespace mrnav::harness {

struct MissionOptions {
  std::string pathway = "depth-grid";
  double fps = 10.0;         // perception rate (frames per simulated second)
  double latency_s = 0.1;    // capture to command, simulated
  double tick_s = 0.01;      // world and motor loop step
  double settle_s = 1.0;     // after the controller's outcome: time for the robot to come to rest
  double tolerance_m = 0.10;  // success against ground truth
  double tolerance_deg = 5.0;
  std::filesystem::path goal_file;    // empty: record the goal at the scenario's goal pose
  std::filesystem::path record_goal;  // save the goal used here (recorded or loaded)
  // A changed room (sim::changed_room from this seed) for the drives, after the goal's recording.
  std::optional<uint64_t> change_seed;
  int dump_every = 10;  // with a dump directory (MissionRunner::run): pictures of every dump_every-th frame
};

struct PathSample {
  double t = 0.0;
  Pose2 truth;           // world
  Pose2 odometry;        // the robot's odometry frame
  double v = 0.0, w = 0.0;  // command
  bool confident = false;  // this frame's match passed the confidence gate
  bool has_estimate = false;
  Pose2 goal_estimate;   // world: where the robot believed the goal was (through truth * odometry^-1)
};

struct MissionResult {
  bool reached = false;
  std::string stopped;      // why the mission ended ("goal reached" or the failure)
  std::string pathway;
  double position_error_m = 0.0;
  double heading_error_deg = 0.0;
  double sim_time_s = 0.0;
  int frames = 0;
  int confident_frames = 0;
  Pose2 start, goal, final_pose;
  uint64_t collisions = 0;
  uint64_t motor_stops = 0;
  uint64_t bytes_to_robot = 0, bytes_from_robot = 0, rejected_by_robot = 0;
  double wall_s = 0.0;      // real time the mission took
  double cpu_ms_per_frame = 0.0;  // real time of render + GPU stage + CPU stage per frame
  std::vector<PathSample> path;
};

class MissionRunner {
 public:
  // Setup: the scene (textures), the GPU (ctx, or its own from config.gpu / $MRNAV_DEVICE), the goal
  // (loaded, or recorded at the scenario's goal pose). Throws InputError / Error.
  MissionRunner(const sim::Scenario& scenario, const pipeline::DaemonConfig& config, const MissionOptions& options,
                gpu::Context* ctx = nullptr);
  ~MissionRunner();
  MissionRunner(const MissionRunner&) = delete;
  MissionRunner& operator=(const MissionRunner&) = delete;

  const nav::Goal& goal() const { return goal_; }
  const pipeline::DaemonConfig& config() const { return config_; }
  // One mission from `start` (world). Throws Error when the simulated robot cannot be reached over the pty.
  // With `dump_dir`: its per-frame log (frames.csv) and every dump_every-th frame's pictures
  // (harness/pictures.hpp) go there.
  MissionResult run(const Pose2& start, const std::filesystem::path& dump_dir = {});

 private:
  sim::Scenario scenario_;
  pipeline::DaemonConfig config_;
  MissionOptions options_;
  std::unique_ptr<gpu::Context> own_ctx_;
  gpu::Context* ctx_;
  std::unique_ptr<sim::Scene> scene_;
  nav::Goal goal_;
};

// The daemon configuration a mission uses: `config` with the scenario's camera (intrinsics at the
// scenario's size, mount) and the working size (0: config's).
pipeline::DaemonConfig mission_config(pipeline::DaemonConfig config, const sim::Scenario& scenario, int width = 0,
                                    int height = 0);

// Seeded start poses around the scenario's start: offsets uniform in a disc of radius_m and in
// +-heading_deg, redrawn where the robot would touch a wall or a box.
std::vector<Pose2> sweep_starts(const sim::Scenario& scenario, int n, double radius_m, double heading_deg, uint64_t seed);

// Floor plan (room, boxes and panels), the path, start, goal (with the tolerance circle), the goal
// estimates and the final pose, as a PNG. Throws Error when it cannot be written.
void plot_mission(const std::filesystem::path& png, const sim::Scenario& scenario, const MissionResult& result);
// Several missions on one plan (a sweep): every path, its start and end, coloured by outcome.
void plot_sweep(const std::filesystem::path& png, const sim::Scenario& scenario, const std::vector<MissionResult>& runs);

}  // namespace mrnav::harness
