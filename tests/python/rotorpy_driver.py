"""Flies RotorPy's PX4 preset through RotorPy's own PX4Multirotor against an ftquad autopilot.

RotorPy is only configured here, never patched: its vehicle file
`rotorpy.vehicles.px4_sihsim_quadx_params` as shipped, `PX4Multirotor` as shipped (it is the TCP
server on `--port` and blocks until the autopilot's first HEARTBEAT), RK45 instead of its
default Radau (3x faster, docs/sim-link.md). A rotor fault is made as RotorPy models thrust:
`PX4Multirotor.compute_body_wrench` is given rotor i's speed scaled by sqrt(1 - fraction), which
with this preset (k_d = k_flap = k_h = 0) scales that rotor's thrust coefficient k_eta and yaw
coefficient k_m by (1 - fraction) exactly.

    python rotorpy_driver.py --port 4560 --duration 4 --dt 0.002 \
        --fault-motor 2 --fault-fraction 0.3 --fault-start 2 --out truth.csv

writes one CSV row per step: t_s, RotorPy's state in NED (north_m, east_m, down_m, yaw_rad),
the rotor speeds and the thrust of each rotor as RotorPy applied it, the `time_usec` RotorPy
sent (`sample_time_usec`) and that of the HIL_ACTUATOR_CONTROLS it flew the step on
(`answer_time_usec`, empty when none came in its 10 ms and it applied zero rotor speed), read by
watching what its connection's `recv_match` returned (observed, not changed).
"""

import argparse
import csv
import math
import sys

import numpy as np
from rotorpy.vehicles.px4_multirotor import PX4Multirotor
from rotorpy.vehicles.px4_sihsim_quadx_params import quad_params
from scipy.spatial.transform import Rotation


class FaultyPX4Multirotor(PX4Multirotor):
    """PX4Multirotor whose rotors can lose a fraction of their thrust coefficient."""

    def __init__(self, *args, **kwargs):
        self.thrust_scale = np.ones(quad_params["num_rotors"])
        super().__init__(*args, **kwargs)

    def compute_body_wrench(self, body_rates, rotor_speeds, body_airspeed_vector):
        # T_i = k_eta (s_i w_i)^2 = (s_i^2 k_eta) w_i^2, and M_yaw likewise with k_m.
        return super().compute_body_wrench(
            body_rates, rotor_speeds * np.sqrt(self.thrust_scale), body_airspeed_vector
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--duration", type=float, required=True, help="simulated seconds")
    ap.add_argument("--dt", type=float, required=True, help="step [s] (the scenario's 1/rate_hz)")
    ap.add_argument("--altitude", type=float, default=1.0, help="start altitude [m], at hover")
    ap.add_argument("--fault-motor", type=int, default=0, help="1..4, 0 = none")
    ap.add_argument("--fault-fraction", type=float, default=0.0)
    ap.add_argument("--fault-start", type=float, default=math.inf)
    ap.add_argument("--seed", type=int, default=1, help="numpy's seed (RotorPy's IMU noise)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    np.random.seed(a.seed)  # RotorPy draws its IMU noise from numpy's global generator

    n = quad_params["num_rotors"]
    hover_rad_s = math.sqrt(quad_params["mass"] * 9.81 / (n * quad_params["k_eta"]))
    # RotorPy's world frame is ENU and its body FLU: identity attitude faces east.
    initial = {
        "x": np.array([0.0, 0.0, a.altitude]),
        "v": np.zeros(3),
        "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(n, hover_rad_s),
    }
    vehicle = FaultyPX4Multirotor(
        quad_params,
        initial_state=initial,
        mavlink_url=f"tcpin:127.0.0.1:{a.port}",
        integrator_kwargs={"method": "RK45"},
    )
    answers = []  # the HIL_ACTUATOR_CONTROLS each step flew on (None: none in time)
    recv_match = vehicle.conn.recv_match

    def watched_recv_match(*args, **kwargs):
        msg = recv_match(*args, **kwargs)
        if kwargs.get("type") == "HIL_ACTUATOR_CONTROLS":
            answers.append(msg)
        return msg

    vehicle.conn.recv_match = watched_recv_match
    steps = int(round(a.duration / a.dt))
    state = {k: np.array(v, dtype=float) for k, v in initial.items()}
    with open(a.out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["t_s", "north_m", "east_m", "down_m", "yaw_rad"]
            + [f"omega{i + 1}_rad_s" for i in range(n)]
            + [f"thrust{i + 1}_n" for i in range(n)]
            + ["sample_time_usec", "answer_time_usec"]
        )
        for k in range(steps + 1):
            t = k * a.dt
            if a.fault_motor and t >= a.fault_start - 1e-9:
                vehicle.thrust_scale[a.fault_motor - 1] = 1.0 - a.fault_fraction
            x = state["x"]
            # FLU body in ENU -> heading from north, clockwise (NED yaw).
            fwd = Rotation.from_quat(state["q"]).apply([1.0, 0.0, 0.0])
            yaw_ned = math.atan2(fwd[0], fwd[1])
            omega = state["rotor_speeds"]
            thrust = quad_params["k_eta"] * vehicle.thrust_scale * omega**2
            row = [f"{t:.6f}", x[1], x[0], -x[2], yaw_ned] + list(omega) + list(thrust)
            # Samples t_0 ..= t_N, as plant-sim sends them: the autopilot ends after t_N.
            sample_usec = int(vehicle.t * 1e6)  # what PX4Multirotor.step stamps this sample
            state = vehicle.step(state, {"cmd_motor_speeds": np.zeros(n)}, a.dt)
            msg = answers[-1] if answers else None
            answers.clear()
            w.writerow(row + [sample_usec, "" if msg is None else msg.time_usec])
    vehicle.conn.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
