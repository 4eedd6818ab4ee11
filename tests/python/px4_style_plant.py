"""A small plant simulator that speaks PX4's simulator protocol, written with pymavlink only.

It stands in for third-party simulators (Gazebo's and jMAVSim's PX4 bridges): a TCP server
that, once the autopilot has connected, sends each step ``HIL_SENSOR`` and
``HIL_STATE_QUATERNION`` (attitude quaternion, body rates, lat/lon/alt in degE7/mm, NED
velocity in cm/s: PX4's integer units), waits for ``HIL_ACTUATOR_CONTROLS`` (lockstep), reads
``controls[0..4]`` as *normalised rotor speed* (thrust = F_max · u², as a rotor model with
thrust ∝ ω² expects), and integrates the quadrotor over the step. It shares no code with
ftquad: the dynamics are the paper's small-angle model written out again here,

    φ̈ = l (F4 − F2) / Ix,  θ̈ = l (F3 − F1) / Iy,  ψ̈ = (d/c)(−F1 + F2 − F3 + F4) / Iz,
    ḧ = (F1 + F2 + F3 + F4) cos φ cos θ / m − g        (“+” frame: 1 rear, 2 right, 3 front, 4 left),

(Ix = Iy = Iz, so the gyroscopic terms vanish) integrated by RK4 with the command held.
When the run is over it closes the connection, as a simulator that quits does.

Run alone: ``python px4_style_plant.py --port 4560 --rate-hz 250 --duration 6``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home: lat, lon [deg], alt [m]
EARTH_RADIUS_M = 6_378_137.0


@dataclass
class Vehicle:
    mass_kg: float = 2.0
    arm_m: float = 0.2
    inertia_kg_m2: float = 1.2416
    drag_coeff: float = 7.5e-7
    thrust_coeff: float = 3.13e-5
    gravity_m_s2: float = 9.81
    force_max_n: float = 9.81


@dataclass
class Result:
    steps: int = 0
    time_mismatches: int = 0
    not_armed: int = 0
    not_lockstep: int = 0
    controls: list = field(default_factory=list)  # per step, motors 1..4
    h_m: list = field(default_factory=list)
    phi_rad: list = field(default_factory=list)
    theta_rad: list = field(default_factory=list)
    psi_rad: list = field(default_factory=list)
    wall_s: float = 0.0


def deriv(v: Vehicle, x: list[float], f: list[float]) -> list[float]:
    phi, theta, _psi, _h, dphi, dtheta, dpsi, dh = x
    l, i, k = v.arm_m, v.inertia_kg_m2, v.drag_coeff / v.thrust_coeff
    return [
        dphi, dtheta, dpsi, dh,
        l * (f[3] - f[1]) / i,
        l * (f[2] - f[0]) / i,
        k * (-f[0] + f[1] - f[2] + f[3]) / i,
        sum(f) * math.cos(phi) * math.cos(theta) / v.mass_kg - v.gravity_m_s2,
    ]


def rk4(v: Vehicle, x: list[float], f: list[float], dt: float) -> list[float]:
    k1 = deriv(v, x, f)
    k2 = deriv(v, [a + dt / 2 * b for a, b in zip(x, k1)], f)
    k3 = deriv(v, [a + dt / 2 * b for a, b in zip(x, k2)], f)
    k4 = deriv(v, [a + dt * b for a, b in zip(x, k3)], f)
    return [a + dt / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


def quaternion(phi: float, theta: float, psi: float) -> list[float]:
    """Body FRD → NED, ZYX Euler angles: w, x, y, z."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def body_rates(phi: float, theta: float, dphi: float, dtheta: float, dpsi: float) -> tuple[float, float, float]:
    return (
        dphi - dpsi * math.sin(theta),
        dtheta * math.cos(phi) + dpsi * math.sin(phi) * math.cos(theta),
        -dtheta * math.sin(phi) + dpsi * math.cos(phi) * math.cos(theta),
    )


class Px4StylePlant:
    """The TCP server. ``port`` is bound at construction (0 = a free port)."""

    def __init__(self, rate_hz: float, duration_s: float, port: int = 0, vehicle: Vehicle | None = None,
                 answer_timeout_s: float = 10.0):
        self.vehicle = vehicle or Vehicle()
        self.dt_s = 1.0 / rate_hz
        self.steps = round(duration_s * rate_hz)
        self.answer_timeout_s = answer_timeout_s
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", port))
        self.listener.listen(1)
        self.port = self.listener.getsockname()[1]
        self.result = Result()

    def _send(self, conn: socket.socket, mav: mavlink2.MAVLink, msg) -> None:
        conn.sendall(msg.pack(mav))

    def _sample(self, conn, mav, t_us: int, x: list[float], thrust_n: float) -> None:
        v = self.vehicle
        phi, theta, psi, h, dphi, dtheta, dpsi, dh = x
        p, q, r = body_rates(phi, theta, dphi, dtheta, dpsi)
        az = -thrust_n / v.mass_kg  # specific force along body z (no drag in this model)
        alt_m = HOME[2] + h
        pressure_hpa = 1013.25 * (1.0 - 0.0065 * alt_m / 288.15) ** 5.2559
        self._send(conn, mav, mav.hil_sensor_encode(
            t_us, 0.0, 0.0, az, p, q, r, 0.21, 0.0, 0.42, pressure_hpa, 0.0, alt_m, 15.0, 0x1FFF, 0))
        self._send(conn, mav, mav.hil_state_quaternion_encode(
            t_us, quaternion(phi, theta, psi), p, q, r,
            round(HOME[0] * 1e7), round(HOME[1] * 1e7), round(alt_m * 1000.0),
            0, 0, round(-dh * 100.0), 0, 0, 0, 0, round(az / 9.80665 * 1000.0)))

    def _answer(self, conn, mav):
        deadline = time.monotonic() + self.answer_timeout_s
        while not self.pending:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no HIL_ACTUATOR_CONTROLS from the autopilot")
            conn.settimeout(left)
            data = conn.recv(4096)
            if not data:
                raise ConnectionError("the autopilot closed the connection")
            msgs = mav.parse_buffer(data) or []
            self.pending.extend(m for m in msgs if m.get_type() == "HIL_ACTUATOR_CONTROLS")
        return self.pending.pop(0)

    def serve(self, accept_timeout_s: float = 30.0) -> Result:
        """Accepts the autopilot, flies ``steps`` steps in lockstep, closes the connection."""
        self.listener.settimeout(accept_timeout_s)
        conn, _ = self.listener.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=51)
        mav.robust_parsing = True
        self.pending: list = []
        v, res = self.vehicle, self.result
        x = [0.0] * 8
        thrust = v.mass_kg * v.gravity_m_s2
        start = time.monotonic()
        try:
            for k in range(self.steps + 1):
                t_us = round(k * self.dt_s * 1e6)
                self._sample(conn, mav, t_us, x, thrust)
                a = self._answer(conn, mav)
                if a.time_usec != t_us:
                    res.time_mismatches += 1
                armed = bool(a.mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
                res.not_armed += not armed
                res.not_lockstep += not (a.flags & 1)
                u = [min(max(c, 0.0), 1.0) for c in a.controls[:4]]
                forces = [v.force_max_n * c * c if armed else 0.0 for c in u]  # rotor speed → thrust
                res.controls.append(u)
                res.h_m.append(x[3])
                res.phi_rad.append(x[0])
                res.theta_rad.append(x[1])
                res.psi_rad.append(x[2])
                res.steps += 1
                if k < self.steps:
                    x = rk4(v, x, forces, self.dt_s)
                    thrust = sum(forces)
        finally:
            res.wall_s = time.monotonic() - start
            conn.close()
            self.listener.close()
        return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=4560)
    ap.add_argument("--rate-hz", type=float, default=250.0)
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--out", help="write the result as JSON here")
    args = ap.parse_args()
    plant = Px4StylePlant(args.rate_hz, args.duration, args.port)
    print(f"px4_style_plant: listening on 127.0.0.1:{plant.port}", flush=True)
    res = plant.serve()
    print(f"px4_style_plant: {res.steps} steps in {res.wall_s:.2f} s, final h {res.h_m[-1]:.4f} m", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(res.__dict__, f)


if __name__ == "__main__":
    main()
