#!/usr/bin/env python3
"""atitude controller role in Python: a PD law on the estimate.

    tau_i = -J_i (kp a_i + kd da_i/dt),   kp = wn^2, kd = 2 zeta wn

with the small angles a (roll, pitch, yaw) of the estimate and their rates
from the paper's kinematics (docs/conventions.md):
    da_x = w_x - w0 a_z,   da_y = w_y - w0,   da_z = w_z + w0 a_x
where w is the estimator's calibrated body rate. The torque is clamped to
the wheels' limit. It takes part in lockstep like the Rust controller:
one command per control instant, a FLAG_EMPTY|FLAG_LAST marker at the last
step if that is not a control instant, then exit 0.

Selected by a scenario (launch/python-controller.toml):
    [roles.controller]
    exec = "../examples/python/pd-controller"
"""

import argparse
import math
import sys

import atitude_component as ac
import atitude_msgs as m

MU_EARTH_M3_S2 = 3.986004418e14
R_EARTH_M = 6378137.0


def pd_torque(est, j, w0, kp, kd):
    """The PD torque in B (N m) from an Estimate."""
    a = est.angles_rad
    w = est.rate_cal_b_rps
    da = (w[0] - w0 * a[2], w[1] - w0, w[2] + w0 * a[0])
    return [-j[i] * (kp * a[i] + kd * da[i]) for i in range(3)]


def run(args) -> None:
    sc = ac.load_scenario(args.scenario)
    comp = ac.Component("controller", args.domain, sc)
    rate_hz = sc["plant"]["rate_hz"]
    ctl = max(1, round(sc["controller"]["period_s"] * rate_hz))
    n_steps = round(sc["duration_s"] * rate_hz)
    j = sc["spacecraft"]["nominal_inertia_kgm2"]
    tau_max = sc["spacecraft"]["max_torque_nm"]
    w0 = math.sqrt(MU_EARTH_M3_S2 / (R_EARTH_M + sc["orbit"]["altitude_km"] * 1e3) ** 3)
    kp = args.bandwidth_rad_s ** 2
    kd = 2.0 * args.damping * args.bandwidth_rad_s

    est_in = comp.input("atitude/estimate")
    cmd_out = comp.output("atitude/command")
    print(
        f"controller (Python PD, wn {args.bandwidth_rad_s} rad/s, zeta {args.damping}) "
        f"started in domain {args.domain}, {n_steps} steps, control every {ctl}",
        file=sys.stderr,
    )
    comp.announce_until_first(est_in)
    while True:
        est = comp.next_message(est_in)
        h = est.header
        last = bool(h.flags & m.FLAG_LAST)
        cmd = m.Command()
        cmd.header.step = h.step
        cmd.header.t_sim_ns = h.t_sim_ns
        cmd.header.t_origin_mono_ns = h.t_origin_mono_ns
        if h.step % ctl == 0:
            tau = pd_torque(est, j, w0, kp, kd)
            for i in range(3):
                cmd.torque_unsat_b_nm[i] = tau[i]
                cmd.torque_b_nm[i] = max(-tau_max, min(tau_max, tau[i]))
                if abs(tau[i]) > tau_max:
                    cmd.saturated |= 1 << i
            cmd.header.flags = h.flags & m.FLAG_LAST
            cmd_out.publish(cmd)
        elif last:
            cmd.header.flags = m.FLAG_EMPTY | m.FLAG_LAST
            cmd_out.publish(cmd)
        # one notification per batch: when nothing more is waiting
        if last or not est_in.queue:
            cmd_out.flush()
        if last:
            if h.step != n_steps:
                raise ac.ComponentError(f"FLAG_LAST at step {h.step}, expected {n_steps}")
            print(
                f"controller finished: {cmd_out.seq} commands; estimates lost {est_in.lost}, "
                f"estimator restarts {est_in.restarts}",
                file=sys.stderr,
            )
            return


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", required=True, help="the run's scenario file (the launcher passes it)")
    p.add_argument("--domain", required=True, help="iceoryx2 domain of the run (the launcher passes it)")
    p.add_argument("--bandwidth-rad-s", type=float, default=0.1, help="closed-loop natural frequency wn, rad/s [0.1]")
    p.add_argument("--damping", type=float, default=0.9, help="damping ratio zeta [0.9]")
    args = p.parse_args()
    ac.main_with("controller", lambda: run(args))


if __name__ == "__main__":
    main()
