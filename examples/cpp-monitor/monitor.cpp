// atitude-cpp-monitor: a role that is not in the shipped loop, in C++17 on
// the C role toolkit (atitude.h, docs/c-api.md). Declared in a scenario as
//
//   [roles.monitor]
//   exec = "../target/cpp-monitor/atitude-cpp-monitor"
//   reads = ["estimate"]
//
// it reads every estimate of the run, in order, and logs its own alarms:
// the estimated pointing beyond a limit (each time it goes beyond, and when
// it is back), and the filter's integrity alarm. At the end it logs a
// summary line. It publishes no stream: the library says how far it has
// read, and the lockstep loop waits for it, so it loses nothing however
// late it is scheduled.
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "atitude.h"

namespace {

// the pointing limit, deg (the Rust example monitor's)
constexpr double kLimitDeg = 1.0;
// the double nearest pi, as Rust's std::f64::consts::PI; 180/pi as Rust's
// to_degrees()
constexpr double kPi = 3.14159265358979323846;
constexpr double kToDeg = 180.0 / kPi;

struct Monitor {
    std::uint64_t estimates = 0;
    std::uint64_t beyond = 0;   // estimates beyond the limit
    std::uint64_t alarms = 0;   // alarms logged
    double max_angle_deg = 0.0; // the largest estimated |angle|
    bool was_beyond = false;
};

void alarm(Monitor &m, const char *text) {
    m.alarms++;
    atitude_log(1, text);
}

int step(void *user, const char *topic, const void *msg, std::size_t size, int last) {
    auto &m = *static_cast<Monitor *>(user);
    if (std::strcmp(topic, ATITUDE_TOPIC_ESTIMATE) != 0 || size != sizeof(atitude_estimate)) {
        char text[160];
        std::snprintf(text, sizeof text, "monitor: reads the estimate only, got `%s` (%zu bytes)",
                      topic, size);
        atitude_log(0, text);
        return 1;
    }
    atitude_estimate e;
    std::memcpy(&e, msg, sizeof e);
    if ((e.header.flags & ATITUDE_FLAG_EMPTY) != 0u) return 0;
    double worst = 0.0;
    for (double a : e.angles_rad) worst = std::fmax(worst, std::fabs(a) * kToDeg);
    m.estimates++;
    bool beyond = worst > kLimitDeg;
    if (beyond) m.beyond++;
    m.max_angle_deg = std::fmax(m.max_angle_deg, worst);
    char text[200];
    double t_s = static_cast<double>(e.header.t_sim_ns) * 1e-9;
    if (beyond != m.was_beyond) {
        std::snprintf(text, sizeof text,
                      beyond ? "alarm: pointing beyond %.1f deg at step %" PRIu64 " (t = %.1f s): %.3f deg"
                             : "alarm cleared: pointing within %.1f deg again at step %" PRIu64 " (t = %.1f s): %.3f deg",
                      kLimitDeg, e.header.step, t_s, worst);
        alarm(m, text);
        m.was_beyond = beyond;
    }
    if ((e.status & ATITUDE_STATUS_INTEGRITY_ALARM) != 0u) {
        std::snprintf(text, sizeof text, "alarm: the filter's integrity monitor tripped at step %" PRIu64 " (t = %.1f s)",
                      e.header.step, t_s);
        alarm(m, text);
    }
    if (last) {
        std::snprintf(text, sizeof text,
                      "monitor summary estimates=%" PRIu64 " beyond=%" PRIu64 " alarms=%" PRIu64
                      " max_angle_deg=%.6f limit_deg=%.1f",
                      m.estimates, m.beyond, m.alarms, m.max_angle_deg, kLimitDeg);
        atitude_log(2, text);
    }
    return 0;
}

} // namespace

int main(int argc, char **argv) {
    Monitor m;
    return atitude_monitor_main(argc, argv, nullptr, step, &m);
}
