// mrnavd end to end: the real binary with the shipped config, the fake ARCOS server on a pty and a
// directory of images. SIGTERM stops the robot, closes the connection and exits 0; a closed pty stops the
// daemon cleanly with the reason; the serial traffic decodes as valid ARCOS at every byte; config errors
// are one line and exit 2. And in process: a pipeline that stops mid-run gets the robot stopped within
// 250 ms.
#include <fcntl.h>
#include <signal.h>
#include <poll.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <fmt/core.h>
#include <gtest/gtest.h>

#include "fake_pioneer.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/daemon/daemon.hpp"
#include "test_support.hpp"

extern char** environ;

using namespace mrnav;
namespace fs = std::filesystem;

namespace {

constexpr int64_t kMs = 1'000'000;
const std::string kMrnavd = std::string(MRNAV_BINARY_DIR) + "/bin/mrnavd";
const std::string kStopHelper = std::string(MRNAV_BINARY_DIR) + "/bin/mrnavd-stop-robot";
const std::string kShippedConfig = std::string(MRNAV_SOURCE_DIR) + "/config/mrnavd.toml";

using test::slurp;

struct Child {
  pid_t pid = -1;
  fs::path log;

  Child(const std::vector<std::string>& args, const fs::path& log_file) : log(log_file) {
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    if (posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ) != 0) pid = -1;
    posix_spawn_file_actions_destroy(&fa);
  }
  ~Child() {
    if (pid > 0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
    }
  }
  std::string output() const { return slurp(log); }
  bool wait_for_log(const std::string& text, int timeout_ms) const {
    for (int t = 0; t < timeout_ms; t += 20) {
      if (output().find(text) != std::string::npos) return true;
      int status = 0;
      if (::waitpid(pid, &status, WNOHANG) == pid) return output().find(text) != std::string::npos;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }
  // Exit status, or -1 if it did not exit in time (or died of a signal).
  int wait_exit(int timeout_ms) {
    for (int t = 0; t < timeout_ms; t += 10) {
      int status = 0;
      if (::waitpid(pid, &status, WNOHANG) == pid) {
        pid = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return -1;
  }
};

fs::path image_dir(const fs::path& scratch) {
  // Images of awkward sizes, none of them the working size: the daemon resizes whatever it gets.
  const fs::path dir = scratch / "images";
  fs::create_directories(dir);
  int i = 0;
  for (auto [w, h] : std::vector<std::pair<int, int>>{{173, 97}, {641, 479}, {320, 240}}) {
    ImageU8 img(w, h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) img(x, y) = static_cast<uint8_t>((x * 7) ^ (y * 3));
    io::write_png(dir / ("img" + std::to_string(i++) + ".png"), img);
  }
  return dir;
}

// Every byte the robot received decodes as ARCOS: no garbage, no bad frame, every command parses.
void expect_valid_arcos(const test::FakePioneer& robot) {
  const auto c = robot.counters();
  EXPECT_EQ(c.garbage_bytes, 0u);
  EXPECT_EQ(c.bad_checksum, 0u);
  EXPECT_EQ(c.bad_count, 0u);
  EXPECT_TRUE(robot.parse_errors().empty());
  EXPECT_EQ(c.packets, robot.received().size());
  robot::arcos::PacketReader again;
  const auto raw = robot.raw();
  again.feed(raw);
  size_t bytes = 0;
  while (auto p = again.next()) bytes += p->size();
  EXPECT_EQ(bytes, raw.size()) << "every byte belongs to a valid packet";
}

TEST(Mrnavd, RunsAsShippedAndStopsTheRobotOnSigterm) {
  const fs::path scratch = test::scratch_dir();
  test::FakePioneer robot(robot::open_pty(), {});
  // With a state directory, as systemd gives it (without one mrnavd warns that it keeps no motors marker).
  Child d({kMrnavd, "--config", kShippedConfig, "--serial", robot.slave_path(), "--source", "dir:" + image_dir(scratch).string(),
           "--state-dir", (scratch / "state").string()},
          scratch / "mrnavd.log");
  ASSERT_GT(d.pid, 0);
  ASSERT_TRUE(d.wait_for_log("mrnavd running", 60000)) << d.output();
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ::kill(d.pid, SIGUSR1);
  ASSERT_TRUE(d.wait_for_log("profile: gpu", 5000)) << d.output();
  const int64_t term = monotonic_ns();
  ::kill(d.pid, SIGTERM);
  const int status = d.wait_exit(10000);
  const std::string log = d.output();
  EXPECT_EQ(status, 0) << log;
  for (const char* line : {"robot synced on", "source: dir", "SIGTERM received", "motor: robot stopped, STOP and CLOSE sent",
                           "mrnavd stopped (SIGTERM), exit status 0", "profile: latency"})
    EXPECT_NE(log.find(line), std::string::npos) << "missing '" << line << "' in\n" << log;
  // The SIGUSR1 dump has every stage: capture, the GPU stage with its marks (GPU time) and host parts (CPU
  // time), and the CPU stages.
  for (const char* stage : {"capture", "gpu", "gpu.convert", "gpu.pyramid", "gpu.upload", "gpu.record", "gpu.collect",
                            "matcher", "controller"})
    EXPECT_NE(log.find(fmt::format("profile: {} ", stage)), std::string::npos) << "no '" << stage << "' in the dump:\n" << log;
  EXPECT_NE(log.find(fmt::format("profile: {:<22} n", "gpu.pyramid")), std::string::npos) << log;
  // No error lines and no validation messages (the tests run with the validation layer on).
  EXPECT_EQ(log.find(" error "), std::string::npos) << log;
  // One warning is allowed: the motor thread stopping the robot when a frame outlasts the 200 ms
  // command timeout (a loaded 2-core machine running lavapipe can take that long for a frame now and
  // then); that is the safety rule working, and DaemonInProcess tests it. Any other warning fails.
  {
    std::istringstream lines(log);
    for (std::string l; std::getline(lines, l);)
      if (l.find(" warning ") != std::string::npos) {
        EXPECT_NE(l.find("motor: stop: the newest command is"), std::string::npos) << l << "\nin\n" << log;
      }
  }
  EXPECT_EQ(log.find("vulkan validation"), std::string::npos) << log;

  // The robot's view: opened once, closed once, the last commands VEL 0, RVEL 0, STOP, CLOSE.
  const auto cmds = robot.received();
  ASSERT_GE(cmds.size(), 8u);
  std::vector<std::pair<int, int>> tail;
  for (size_t i = cmds.size() - 4; i < cmds.size(); ++i) tail.emplace_back(cmds[i].cmd.number, cmds[i].cmd.value);
  EXPECT_EQ(tail, (std::vector<std::pair<int, int>>{{11, 0}, {21, 0}, {29, 0}, {2, 0}}));
  EXPECT_GE(cmds[cmds.size() - 4].t_ns, term);
  EXPECT_EQ(robot.opens(), 1);
  EXPECT_EQ(robot.closes(), 1);
  EXPECT_FALSE(robot.open());
  expect_valid_arcos(robot);
  // Never more than 500 ms without a packet while connected (the robot's 2 s watchdog never fires).
  const auto open_at = robot.first(1, std::nullopt);
  ASSERT_TRUE(open_at);
  int64_t last = *open_at;
  for (const auto& r : cmds) {
    if (r.t_ns < *open_at) continue;
    EXPECT_LE(r.t_ns - last, 500 * kMs) << "silence before command " << int(r.cmd.number);
    last = r.t_ns;
  }
  // No per-frame lines at the default level: ~15 frames went through, the log stays a handful of events.
  const auto lines = std::count(log.begin(), log.end(), '\n');
  EXPECT_LT(lines, 40) << log;
}

TEST(Mrnavd, ClosedPtyStopsTheDaemonAndSaysWhy) {
  const fs::path scratch = test::scratch_dir();
  auto robot = std::make_unique<test::FakePioneer>(robot::open_pty(), test::FakePioneer::Options{});
  Child d({kMrnavd, "--config", kShippedConfig, "--serial", robot->slave_path(), "--source", "dir:" + image_dir(scratch).string()},
          scratch / "mrnavd.log");
  ASSERT_TRUE(d.wait_for_log("mrnavd running", 60000)) << d.output();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  robot->close_link();
  const int status = d.wait_exit(10000);
  const std::string log = d.output();
  EXPECT_EQ(status, 1) << log;
  EXPECT_NE(log.find("robot link lost: serial link closed by the other end"), std::string::npos) << log;
  EXPECT_NE(log.find("mrnavd stopped (robot link lost"), std::string::npos) << log;
}

// The microcontroller resets (a 0xFF packet): mrnavd stops the robot at once (the stop sequence after
// the reset), exits 1 naming the reset, and leaves the motors marker; the next start keeps the motors
// disabled (no ENABLE 1) until SIGUSR2 confirms them, and its clean stop removes the marker.
// `mrnavd --confirm-motors` removes a marker without starting.
TEST(Mrnavd, ResetEndsTheRunAndTheNextStartWaitsForTheOperator) {
  const fs::path scratch = test::scratch_dir();
  const fs::path state = scratch / "state";
  const fs::path marker = pipeline::motors_marker(state);
  test::FakePioneer robot(robot::open_pty(), {});
  const std::vector<std::string> args{kMrnavd, "--config", kShippedConfig, "--serial", robot.slave_path(), "--source",
                                      "dir:" + image_dir(scratch).string(), "--state-dir", state.string()};
  {
    Child d(args, scratch / "first.log");
    ASSERT_TRUE(d.wait_for_log("mrnavd running", 60000)) << d.output();
    EXPECT_TRUE(fs::exists(marker));
    EXPECT_TRUE(robot.first(4, 1).has_value()) << "ENABLE 1 on a clean first start";
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const int64_t reset = monotonic_ns();
    robot.reset();
    EXPECT_EQ(d.wait_exit(10000), 1) << d.output();
    const std::string log = d.output();
    EXPECT_NE(log.find("robot link lost: the robot's microcontroller reset (packet 0xFF)"), std::string::npos) << log;
    const auto stop = robot.first(11, 0, reset), stop_cmd = robot.first(29, std::nullopt, reset);
    ASSERT_TRUE(stop && stop_cmd) << "no stop sequence after the reset";
    EXPECT_LE(*stop_cmd - reset, 150 * kMs) << "STOP " << ns_to_ms(*stop_cmd - reset) << " ms after the reset";
    EXPECT_TRUE(fs::exists(marker)) << "an unclean exit leaves the marker";
  }
  {
    const int64_t start = monotonic_ns();
    Child d(args, scratch / "second.log");
    ASSERT_TRUE(d.wait_for_log("mrnavd running", 60000)) << d.output();
    EXPECT_NE(d.output().find("the last run did not end cleanly"), std::string::npos) << d.output();
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    EXPECT_FALSE(robot.first(4, 1, start).has_value()) << "ENABLE 1 after an unclean exit, unconfirmed";
    const int64_t confirm = monotonic_ns();
    ::kill(d.pid, SIGUSR2);
    ASSERT_TRUE(d.wait_for_log("motors confirmed by the operator", 5000)) << d.output();
    for (int i = 0; i < 50 && !robot.first(4, 1, confirm); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    EXPECT_TRUE(robot.first(4, 1, confirm).has_value()) << "ENABLE 1 once confirmed";
    ::kill(d.pid, SIGTERM);
    EXPECT_EQ(d.wait_exit(10000), 0) << d.output();
    EXPECT_FALSE(fs::exists(marker)) << "a clean stop removes the marker";
  }
  std::ofstream(marker) << "left by a crash\n";
  Child confirm({kMrnavd, "--config", kShippedConfig, "--state-dir", state.string(), "--confirm-motors"},
                scratch / "confirm.log");
  EXPECT_EQ(confirm.wait_exit(10000), 0) << confirm.output();
  EXPECT_FALSE(fs::exists(marker));
  EXPECT_NE(confirm.output().find("motors confirmed"), std::string::npos) << confirm.output();
}

// systemd's ExecStopPost= helper: after an unclean end (SERVICE_RESULT other than success) it opens the
// port and stops a robot that a killed mrnavd left driving, within 500 ms; after a clean one it sends
// nothing.
TEST(Mrnavd, StopRobotHelperStopsARobotLeftDriving) {
  const fs::path scratch = test::scratch_dir();
  test::FakePioneer robot(robot::open_pty(), {});
  {
    // A session that drives at 0.3 m/s and dies without a stop.
    robot::ArcosClient killed(robot::open_serial(robot.slave_path(), 9600), robot::ArcosClientOptions{});
    MonotonicClock clock;
    ASSERT_TRUE(killed.connect(clock));
    ASSERT_TRUE(killed.send_velocity(0.3, 0.0, clock.now_ns()));
    for (int i = 0; i < 50 && robot.v_mm_s() != 300; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(robot.v_mm_s(), 300);
  // The session's last packets (the rotation after the velocity) may still be in flight: count from
  // when nothing more arrives.
  size_t before = robot.received().size();
  for (int i = 0; i < 20; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    const size_t now = robot.received().size();
    if (now == before) break;
    before = now;
  }
  ::setenv("SERVICE_RESULT", "success", 1);
  Child clean({kStopHelper, "--config", kShippedConfig, "--serial", robot.slave_path()}, scratch / "clean.log");
  EXPECT_EQ(clean.wait_exit(10000), 0) << clean.output();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(robot.received().size(), before) << "nothing sent after a clean stop";
  ::setenv("SERVICE_RESULT", "signal", 1);
  const int64_t t0 = monotonic_ns();
  Child helper({kStopHelper, "--config", kShippedConfig, "--serial", robot.slave_path()}, scratch / "stop.log");
  EXPECT_EQ(helper.wait_exit(10000), 0) << helper.output();
  ::unsetenv("SERVICE_RESULT");
  const auto stop = robot.first(11, 0, t0);
  ASSERT_TRUE(stop) << helper.output();
  EXPECT_LE(*stop - t0, 500 * kMs) << "VEL 0 " << ns_to_ms(*stop - t0) << " ms after the helper started";
  EXPECT_TRUE(robot.first(29, std::nullopt, t0).has_value());
  EXPECT_TRUE(robot.first(2, std::nullopt, t0).has_value()) << "CLOSE";
  EXPECT_EQ(robot.v_mm_s(), 0.0);
}

TEST(Mrnavd, ConfigErrorsAreOneLineAndExitTwo) {
  const fs::path scratch = test::scratch_dir();
  const fs::path bad = scratch / "bad.toml";
  std::ofstream(bad) << "[motor]\ncommand_timeout_ms = 5\n";
  Child d({kMrnavd, "--config", bad.string()}, scratch / "out.log");
  EXPECT_EQ(d.wait_exit(10000), 2);
  EXPECT_EQ(d.output(), "mrnavd: " + bad.string() + ":2: motor.command_timeout_ms: 5 is out of range [20, 2000]\n");

  Child check({kMrnavd, "--check-config", kShippedConfig}, scratch / "check.log");
  EXPECT_EQ(check.wait_exit(10000), 0);
  EXPECT_EQ(check.output(), kShippedConfig + ": ok\n");

  Child src({kMrnavd, "--check-config", kShippedConfig, "--source", "camera0"}, scratch / "src.log");
  EXPECT_EQ(src.wait_exit(10000), 2);
  EXPECT_NE(src.output().find("--source: source 'camera0'"), std::string::npos) << src.output();

  Child baud({kMrnavd, "--check-config", kShippedConfig, "--baud", "4800"}, scratch / "baud.log");
  EXPECT_EQ(baud.wait_exit(10000), 2);

  // A goal file is read before any device is opened (pathways::pathway_for_goal, before the daemon starts):
  // one that is not a goal is a usage error naming the file.
  const fs::path goal = scratch / "goal.json";
  std::ofstream(goal) << "{}";
  Child g({kMrnavd, "--config", kShippedConfig, "--goal", goal.string(), "--serial", "/dev/null"}, scratch / "goal.log");
  EXPECT_EQ(g.wait_exit(30000), 2);
  EXPECT_NE(g.output().find(goal.string() + ": not a goal"), std::string::npos) << g.output();
  Child missing({kMrnavd, "--config", kShippedConfig, "--goal", (scratch / "nope.json").string()}, scratch / "nogoal.log");
  EXPECT_EQ(missing.wait_exit(30000), 2);
  EXPECT_NE(missing.output().find("nope.json: no such file"), std::string::npos) << missing.output();
}

// --record-goal: the goal of every pathway the source's frames allow, from the camera alone (no robot),
// written beside FILE; a source that is not there is a usage error, and nothing is written.
TEST(Mrnavd, RecordsAGoalFromTheSourceAndExits) {
  const auto grove = test::data_file("flow/middlebury-grove3/frame10.png");
  if (!grove) GTEST_FAIL() << "shared data not found (MRNAV_DATA)";
  const fs::path scratch = test::scratch_dir();
  const fs::path goal = scratch / "goal" / "goal.json";
  Child d({kMrnavd, "--config", kShippedConfig, "--source", "dir:" + grove->parent_path().string(), "--record-goal",
           goal.string()},
          scratch / "record.log");
  ASSERT_EQ(d.wait_exit(60000), 0) << d.output();
  EXPECT_NE(d.output().find("mrnavd: goal recorded in " + goal.string() + ": "), std::string::npos) << d.output();
  EXPECT_NE(d.output().find("lines"), std::string::npos) << "the FLF lines of the view: " << d.output();
  EXPECT_TRUE(fs::exists(goal));
  EXPECT_TRUE(fs::exists(scratch / "goal" / "goal.lines.json"));
  EXPECT_TRUE(fs::exists(scratch / "goal" / "goal.view.png"));

  const fs::path nowhere = scratch / "nowhere" / "goal.json";
  Child bad({kMrnavd, "--config", kShippedConfig, "--source", "dir:" + (scratch / "no-such-dir").string(),
             "--record-goal", nowhere.string()},
            scratch / "bad.log");
  EXPECT_EQ(bad.wait_exit(30000), 2);
  EXPECT_NE(bad.output().find("no-such-dir"), std::string::npos) << bad.output();
  EXPECT_FALSE(fs::exists(nowhere.parent_path()));
}

TEST(Mrnavd, NoRobotOnThePortFailsWithTheReason) {
  // A pty nobody answers on: the handshake gives up after its attempts and says so.
  robot::Pty pty = robot::open_pty();
  const fs::path scratch = test::scratch_dir();
  const fs::path cfg = scratch / "quick.toml";
  std::ofstream(cfg) << "[robot]\nsync_timeout_ms = 100\nsync_attempts = 3\n";
  Child d({kMrnavd, "--config", cfg.string(), "--serial", pty.slave_path, "--source", "dir:" + image_dir(scratch).string()},
          scratch / "mrnavd.log");
  EXPECT_EQ(d.wait_exit(60000), 1) << d.output();
  EXPECT_NE(d.output().find("no reply to SYNC0 from the robot"), std::string::npos) << d.output();
}

TEST(Mrnavd, PeriodicSummaryLineAtInfo) {
  const fs::path scratch = test::scratch_dir();
  test::FakePioneer robot(robot::open_pty(), {});
  const fs::path cfg = scratch / "summary.toml";
  std::ofstream(cfg) << "[log]\nsummary_s = 0.5\n";
  Child d({kMrnavd, "--config", cfg.string(), "--serial", robot.slave_path(), "--source", "dir:" + image_dir(scratch).string()},
          scratch / "mrnavd.log");
  ASSERT_TRUE(d.wait_for_log("mrnavd running", 60000)) << d.output();
  std::this_thread::sleep_for(std::chrono::milliseconds(1800));
  ::kill(d.pid, SIGINT);
  EXPECT_EQ(d.wait_exit(10000), 0);
  const std::string log = d.output();
  size_t summaries = 0;
  for (size_t at = log.find("info pipeline: "); at != std::string::npos; at = log.find("info pipeline: ", at + 1)) ++summaries;
  EXPECT_GE(summaries, 2u) << log;
  EXPECT_LE(summaries, 4u) << log;
  EXPECT_NE(log.find("SIGINT received"), std::string::npos) << log;
  EXPECT_NE(log.find("robot: battery 13.0 V"), std::string::npos) << log;
  // Every stage's p50/p99 on the line: the GPU stage's marks and host parts in brackets, the CPU stages.
  const size_t last = log.rfind("info pipeline: ");
  ASSERT_NE(last, std::string::npos);
  const std::string line = log.substr(last, log.find('\n', last) - last);
  for (const char* part : {"stage p50/p99 ms: capture ", "gpu ", "(GPU ", "convert ", "pyramid ", "host: upload ",
                           "record ", "collect ", "matcher ", "controller "})
    EXPECT_NE(line.find(part), std::string::npos) << "no '" << part << "' in: " << line;
}

// --- In process: a pipeline that stops mid-run.

// A source that delivers frames until paused, then nothing (a hung camera or pipeline).
class PausableSource final : public pipeline::FrameSource {
 public:
  explicit PausableSource(std::atomic<bool>& paused) : paused_(paused) {}
  pipeline::CaptureResult capture(pipeline::Frame& f, int timeout_ms) override {
    std::this_thread::sleep_for(std::chrono::milliseconds(std::min(timeout_ms, 50)));
    if (paused_.load()) return {pipeline::CaptureStatus::Timeout, {}};
    f.shape(64, 48, vision::PixelFormat::Grey, 64);
    f.stamp.t_ns = monotonic_ns();
    return {pipeline::CaptureStatus::Frame, {}};
  }
  std::string describe() const override { return "pausable test source"; }

 private:
  std::atomic<bool>& paused_;
};

// A controller that drives forward at 0.2 m/s every frame and remembers when it last did.
class Forward final : public pipeline::Controller {
 public:
  explicit Forward(std::atomic<int64_t>& last) : last_(last) {}
  const char* name() const override { return "forward (test)"; }
  pipeline::MotorCommand update(const pipeline::MatchResult&, const robot::RobotState&, int64_t now) override {
    pipeline::MotorCommand c;
    c.v_mps = 0.2;
    c.issued_ns = now;
    last_.store(now);
    return c;
  }

 private:
  std::atomic<int64_t>& last_;
};

TEST(DaemonInProcess, PipelineStoppedMidRunStopsTheRobotWithin250ms) {
  static std::atomic<bool> paused{false};
  static std::atomic<int64_t> last_command{0};
  pipeline::register_source("sim", [](const pipeline::SourceSpec&, const pipeline::SourceOptions&, const Clock&) {
    return std::make_unique<PausableSource>(paused);
  });
  pipeline::Pathway pathway;  // the caller's: drives forward whatever it sees
  pathway.matcher = std::make_unique<pipeline::NoMatcher>();
  pathway.controller = std::make_unique<Forward>(last_command);
  test::FakePioneer robot(robot::open_pty(), {});
  auto config = pipeline::parse_config(
      "[pipeline]\nwidth = 64\nheight = 48\nlevels = 2\npathway = \"depth-grid\"\n[motor]\nrealtime_priority = 0\n",
      "inprocess.toml");
  pipeline::apply_overrides(config, {.serial = robot.slave_path(), .source = std::string("sim:pausable")});
  MonotonicClock clock;
  daemon::Daemon d(std::move(config), clock, std::move(pathway));
  int status = -1;
  std::thread runner([&] { status = d.run(); });
  for (int i = 0; i < 200 && robot.v_mm_s() != 200; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(robot.v_mm_s(), 200) << "the robot never drove";
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  paused = true;  // the pipeline stops mid-run
  // Frames captured before the pause still become commands, and on a loaded machine that can take longer
  // than any fixed wait: the last command is the one after which none came for 500 ms (a command read
  // too early made the stop look late by the pipeline's backlog).
  int64_t last = last_command.load();
  for (int i = 0; i < 100; ++i) {  // at most 10 s
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const int64_t newest = last_command.load();
    if (newest == last && monotonic_ns() - last > 500 * kMs) break;
    last = newest;
  }
  const auto stop = robot.first(11, 0, last);
  d.request_stop("test over", 0);
  runner.join();
  ASSERT_TRUE(stop) << "no VEL 0 after the pipeline stopped";
  std::printf("VEL 0 reached the robot %.1f ms after the pipeline's last command\n", ns_to_ms(*stop - last));
  EXPECT_LE(*stop - last, 250 * kMs) << "VEL 0 " << ns_to_ms(*stop - last) << " ms after the last command";
  EXPECT_EQ(status, 0);
  EXPECT_EQ(robot.closes(), 1);
  expect_valid_arcos(robot);
}

// A matcher that throws, and a GPU stage that fails its frames: the robot is stopped within 100 ms,
// STOP and CLOSE are sent, and run() returns 1.
class ThrowingMatcher final : public pipeline::Matcher {
 public:
  explicit ThrowingMatcher(std::atomic<int64_t>& throw_at) : throw_at_(throw_at) {}
  const char* name() const override { return "throwing (test)"; }
  pipeline::MatchResult match(const pipeline::GpuOutput&, const robot::RobotState&) override {
    if (armed_.load()) {
      throw_at_.store(monotonic_ns());
      throw std::runtime_error("matcher exploded (test)");
    }
    return {};
  }
  static inline std::atomic<bool> armed_{false};

 private:
  std::atomic<int64_t>& throw_at_;
};

// Frames until `broken`, then frames with no pixels, which the GPU stage fails (one error per frame).
class BreakingSource final : public pipeline::FrameSource {
 public:
  BreakingSource(std::atomic<bool>& broken, std::atomic<int64_t>& broke_at) : broken_(broken), broke_at_(broke_at) {}
  pipeline::CaptureResult capture(pipeline::Frame& f, int timeout_ms) override {
    std::this_thread::sleep_for(std::chrono::milliseconds(std::min(timeout_ms, 20)));
    if (broken_.load()) {
      int64_t zero = 0;
      broke_at_.compare_exchange_strong(zero, monotonic_ns());
      f.shape(0, 0, vision::PixelFormat::Grey, 0);
    } else {
      f.shape(64, 48, vision::PixelFormat::Grey, 64);
    }
    f.stamp.t_ns = monotonic_ns();
    return {pipeline::CaptureStatus::Frame, {}};
  }
  std::string describe() const override { return "breaking test source"; }

 private:
  std::atomic<bool>& broken_;
  std::atomic<int64_t>& broke_at_;
};

struct FaultRun {
  int status = -1;
  std::optional<int64_t> stop;
  bool stop_and_close = false;
};

// Drives at 0.2 m/s, then `fault()` at time returned by `when()`; waits for run() to end.
template <typename Fault>
FaultRun drive_then_fault(test::FakePioneer& robot, Fault fault, std::atomic<int64_t>& when) {
  static std::atomic<int64_t> last_command{0};
  pipeline::Pathway pathway;  // the caller's: drives forward until its matcher throws at when()
  pathway.matcher = std::make_unique<ThrowingMatcher>(when);
  pathway.controller = std::make_unique<Forward>(last_command);
  auto config = pipeline::parse_config(
      "[pipeline]\nwidth = 64\nheight = 48\nlevels = 2\npathway = \"depth-grid\"\n[motor]\nrealtime_priority = 0\n",
      "fault.toml");
  pipeline::apply_overrides(config, {.serial = robot.slave_path(), .source = std::string("sim:breaking")});
  MonotonicClock clock;
  FaultRun out;
  daemon::Daemon d(std::move(config), clock, std::move(pathway));
  std::atomic<int> status{-1};  // the runner's, polled here
  std::thread runner([&] { status = d.run(); });
  for (int i = 0; i < 300 && robot.v_mm_s() != 200; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(robot.v_mm_s(), 200) << "the robot never drove";
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  fault();
  for (int i = 0; i < 1000 && status.load() < 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  if (status.load() < 0) d.request_stop("test gave up", 0);
  runner.join();
  out.status = status.load();
  if (when.load() > 0) out.stop = robot.first(11, 0, when.load());
  out.stop_and_close = robot.first(29, std::nullopt, when.load()) && robot.first(2, std::nullopt, when.load());
  return out;
}

TEST(DaemonInProcess, MatcherThatThrowsStopsTheRobotAndExitsOne) {
  static std::atomic<bool> broken{false};
  static std::atomic<int64_t> broke_at{0}, threw_at{0};
  pipeline::register_source("sim", [](const pipeline::SourceSpec&, const pipeline::SourceOptions&, const Clock&) {
    return std::make_unique<BreakingSource>(broken, broke_at);
  });
  test::FakePioneer robot(robot::open_pty(), {});
  ThrowingMatcher::armed_ = false;
  const FaultRun r = drive_then_fault(robot, [] { ThrowingMatcher::armed_ = true; }, threw_at);
  ThrowingMatcher::armed_ = false;
  ASSERT_GT(threw_at.load(), 0) << "the matcher never threw";
  ASSERT_TRUE(r.stop) << "no VEL 0 after the throw";
  EXPECT_LE(*r.stop - threw_at.load(), 100 * kMs) << "VEL 0 " << ns_to_ms(*r.stop - threw_at.load()) << " ms after";
  EXPECT_TRUE(r.stop_and_close);
  EXPECT_EQ(r.status, 1);
  expect_valid_arcos(robot);
}

TEST(DaemonInProcess, FailingGpuStageStopsTheRobotAndExitsOne) {
  static std::atomic<bool> broken{false};
  static std::atomic<int64_t> broke_at{0};
  pipeline::register_source("sim", [](const pipeline::SourceSpec&, const pipeline::SourceOptions&, const Clock&) {
    return std::make_unique<BreakingSource>(broken, broke_at);
  });
  test::FakePioneer robot(robot::open_pty(), {});
  broken = false;
  const FaultRun r = drive_then_fault(robot, [] { broken = true; }, broke_at);
  broken = false;
  ASSERT_GT(broke_at.load(), 0);
  ASSERT_TRUE(r.stop) << "no VEL 0 after the GPU stage failed";
  // The first failed frame is captured at broke_at and reaches the GPU stage within a frame (20 ms).
  EXPECT_LE(*r.stop - broke_at.load(), 100 * kMs) << "VEL 0 " << ns_to_ms(*r.stop - broke_at.load()) << " ms after";
  EXPECT_TRUE(r.stop_and_close);
  EXPECT_EQ(r.status, 1) << "30 failed frames in a row end the daemon";
  expect_valid_arcos(robot);
}

}  // namespace

// --- In process, with systemd's notification socket: READY after setup, WATCHDOG=1 only while every
// thread makes progress, the robot stopped while a thread is stuck, STOPPING at the end.

class StallableSource final : public pipeline::FrameSource {
 public:
  explicit StallableSource(std::atomic<int>& stall_ms) : stall_ms_(stall_ms) {}
  pipeline::CaptureResult capture(pipeline::Frame& f, int timeout_ms) override {
    if (const int s = stall_ms_.exchange(0); s > 0) std::this_thread::sleep_for(std::chrono::milliseconds(s));
    std::this_thread::sleep_for(std::chrono::milliseconds(std::min(timeout_ms, 40)));
    f.shape(32, 24, vision::PixelFormat::Grey, 32);
    f.stamp.t_ns = monotonic_ns();
    return {pipeline::CaptureStatus::Frame, {}};
  }
  std::string describe() const override { return "stallable test source"; }

 private:
  std::atomic<int>& stall_ms_;
};

// Plays systemd's side of sd_notify(): a datagram socket, read by a thread that stamps each message.
struct NotifySocket {
  int fd = -1;
  std::string path;
  std::mutex mutex;
  std::vector<std::pair<int64_t, std::string>> messages;
  std::atomic<bool> stop{false};
  std::thread reader;

  explicit NotifySocket(const fs::path& dir) : path((dir / "notify.sock").string()) {
    fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    if (path.size() >= sizeof a.sun_path) throw std::runtime_error("notify socket path too long: " + path);
    std::snprintf(a.sun_path, sizeof a.sun_path, "%s", path.c_str());
    if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
      throw std::runtime_error("cannot bind the notify socket " + path);
    reader = std::thread([this] {
      char buf[4096];
      while (!stop) {
        pollfd p{fd, POLLIN, 0};
        if (::poll(&p, 1, 20) <= 0) continue;
        const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
        if (n <= 0) continue;
        std::lock_guard lock(mutex);
        messages.emplace_back(monotonic_ns(), std::string(buf, size_t(n)));
      }
    });
  }
  ~NotifySocket() {
    stop = true;
    reader.join();
    ::close(fd);
  }
  // Messages containing `what` received in [from, to).
  std::vector<int64_t> times(const std::string& what, int64_t from = 0, int64_t to = INT64_MAX) {
    std::lock_guard lock(mutex);
    std::vector<int64_t> out;
    for (const auto& [t, m] : messages)
      if (t >= from && t < to && m.find(what) != std::string::npos) out.push_back(t);
    return out;
  }
};

TEST(DaemonInProcess, SystemdReadyWatchdogOnlyWhileThreadsProgressAndStopping) {
  static std::atomic<int> stall{0};
  pipeline::register_source("sim", [](const pipeline::SourceSpec&, const pipeline::SourceOptions&, const Clock&) {
    return std::make_unique<StallableSource>(stall);
  });
  const fs::path scratch = test::scratch_dir();
  NotifySocket sock(scratch);
  ::setenv("NOTIFY_SOCKET", sock.path.c_str(), 1);
  ::setenv("WATCHDOG_USEC", "400000", 1);  // WATCHDOG=1 every 200 ms
  ::unsetenv("WATCHDOG_PID");
  test::FakePioneer robot(robot::open_pty(), {});
  auto config = pipeline::parse_config(
      "[pipeline]\nwidth = 32\nheight = 24\nlevels = 1\n[motor]\nrealtime_priority = 0\n[watchdog]\nstall_ms = 300\n",
      "notify.toml");
  pipeline::apply_overrides(config, {.serial = robot.slave_path(), .source = std::string("sim:stallable")});
  MonotonicClock clock;
  auto d = std::make_unique<daemon::Daemon>(std::move(config), clock);
  int status = -1;
  std::thread runner([&] { status = d->run(); });
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const int64_t stall_start = monotonic_ns();
  stall = 1200;  // the capture thread is stuck for 1.2 s
  std::this_thread::sleep_for(std::chrono::milliseconds(2200));
  const int64_t stop_at = monotonic_ns();
  d->request_stop("test over", 0);
  runner.join();
  d.reset();
  ::unsetenv("NOTIFY_SOCKET");
  ::unsetenv("WATCHDOG_USEC");

  const auto ready = sock.times("READY=1");
  ASSERT_EQ(ready.size(), 1u);
  EXPECT_GE(sock.times("WATCHDOG=1", ready[0], stall_start).size(), 3u);
  // The capture thread is stuck from stall_start (in its next capture call, within ~50 ms) for 1.2 s.
  // Beyond stall_ms (300 ms) and one main-loop tick, no more WATCHDOG=1 until it moves again.
  const auto during = sock.times("WATCHDOG=1", stall_start + 450 * kMs, stall_start + 1200 * kMs);
  EXPECT_TRUE(during.empty()) << during.size() << " pings while the capture thread was stuck, the first "
                              << ns_to_ms(during.empty() ? 0 : during[0] - stall_start) << " ms in";
  EXPECT_GE(sock.times("WATCHDOG=1", stall_start + 1400 * kMs, stop_at).size(), 2u) << "pings again after the stall";
  EXPECT_EQ(sock.times("STOPPING=1").size(), 1u);
  EXPECT_EQ(status, 0);
  EXPECT_TRUE(robot.first(11, 0, stall_start).has_value());
  expect_valid_arcos(robot);
}

// The watchdog shows that frames and commands flow, not only that the loops run: a source that keeps
// its thread busy but delivers nothing (a camera that went quiet) withholds WATCHDOG=1 and stops the
// robot; the pings come back with the frames.
TEST(DaemonInProcess, WatchdogWithheldWhileNoFramesFlow) {
  static std::atomic<bool> paused{false};
  pipeline::register_source("sim", [](const pipeline::SourceSpec&, const pipeline::SourceOptions&, const Clock&) {
    return std::make_unique<PausableSource>(paused);
  });
  const fs::path scratch = test::scratch_dir();
  NotifySocket sock(scratch);
  ::setenv("NOTIFY_SOCKET", sock.path.c_str(), 1);
  ::setenv("WATCHDOG_USEC", "400000", 1);  // WATCHDOG=1 every 200 ms
  ::unsetenv("WATCHDOG_PID");
  test::FakePioneer robot(robot::open_pty(), {});
  auto config = pipeline::parse_config("[source]\nfps = 20\n[pipeline]\nwidth = 64\nheight = 48\nlevels = 1\n[motor]\n"
                                     "realtime_priority = 0\n[watchdog]\nstall_ms = 300\n",
                                     "flow.toml");
  pipeline::apply_overrides(config, {.serial = robot.slave_path(), .source = std::string("sim:pausable")});
  MonotonicClock clock;
  auto d = std::make_unique<daemon::Daemon>(std::move(config), clock);
  int status = -1;
  std::thread runner([&] { status = d->run(); });
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const int64_t pause_start = monotonic_ns();
  paused = true;
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  paused = false;
  const int64_t pause_end = monotonic_ns();
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const int64_t stop_at = monotonic_ns();
  d->request_stop("test over", 0);
  runner.join();
  d.reset();
  ::unsetenv("NOTIFY_SOCKET");
  ::unsetenv("WATCHDOG_USEC");

  const auto ready = sock.times("READY=1");
  ASSERT_EQ(ready.size(), 1u);
  EXPECT_GE(sock.times("WATCHDOG=1", ready[0], pause_start).size(), 3u);
  // The last frame comes within 50 ms of the pause; beyond stall_ms (300 ms) and a main-loop tick, silence.
  const auto during = sock.times("WATCHDOG=1", pause_start + 450 * kMs, pause_end);
  EXPECT_TRUE(during.empty()) << during.size() << " pings while no frame came, the first "
                              << ns_to_ms(during.empty() ? 0 : during[0] - pause_start) << " ms in";
  EXPECT_GE(sock.times("WATCHDOG=1", pause_end + 200 * kMs, stop_at).size(), 2u) << "pings again with the frames";
  EXPECT_EQ(status, 0);
  expect_valid_arcos(robot);
}

// Each of the flows on its own withholds the watchdog, the motor thread's packets too (writes that
// never go out whole while its loop still runs).
TEST(DaemonWatchdog, EachFlowMustBeRecent) {
  constexpr int64_t now = 10'000 * kMs;
  daemon::FlowTimes fresh;
  fresh.capture = fresh.gpu = fresh.matcher = fresh.motor = fresh.frame = fresh.command = fresh.sent = now - 50 * kMs;
  const daemon::FlowLimits limits{300 * kMs, 300 * kMs, 500 * kMs};
  EXPECT_EQ(daemon::flow_problem(now, fresh, limits), "");
  auto with = [&](int64_t daemon::FlowTimes::*field, int64_t age_ms) {
    daemon::FlowTimes t = fresh;
    t.*field = now - age_ms * kMs;
    return daemon::flow_problem(now, t, limits);
  };
  EXPECT_EQ(with(&daemon::FlowTimes::gpu, 400), "gpu thread made no progress for 400 ms");
  EXPECT_EQ(with(&daemon::FlowTimes::frame, 400), "no frame from the source for 400 ms");
  EXPECT_EQ(with(&daemon::FlowTimes::command, 400), "no command from the pipeline for 400 ms");
  EXPECT_EQ(with(&daemon::FlowTimes::sent, 400), "");
  EXPECT_EQ(with(&daemon::FlowTimes::sent, 600), "nothing went out whole to the robot for 600 ms");
}
