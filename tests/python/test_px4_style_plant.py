"""The autopilot flies a plant that speaks PX4's simulator protocol over TCP.

``px4_style_plant.py`` (pymavlink only, no ftquad code) is the TCP server; the autopilot
connects with ``--sim tcpout:…``, takes ``HIL_STATE_QUATERNION`` (integer cm/s and mm) as its
state, and sends ``HIL_ACTUATOR_CONTROLS`` as normalised rotor speed because the scenario's
vehicle says so (``output = "normalized_rotor_speed"``).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import threading
from pathlib import Path

import pytest

from px4_style_plant import Px4StylePlant

ROOT = Path(__file__).resolve().parents[2]
BIN_DIR = Path(os.environ.get("FTQUAD_BIN_DIR", ROOT / "target" / "debug"))

RATE_HZ = 250.0
TRACKING_TOLERANCE_RAD = 1.5e-4  # measured 2.8e-5 rad (see the test)
DURATION_S = 6.0

# The paper's vehicle and gains on its model; climb to 2 m over 3 s (quintic smoothstep) and hold,
# while rolling, pitching and yawing gently (so each rotor pair's sign, and the yaw torque's,
# is exercised against an independent model).
SCENARIO = f"""
name = "px4-style-climb"
output = "normalized_rotor_speed"
[vehicle]
preset = "paper"
[plant]
model = "paper"
[controller]
k1 = [2.0, 2.0, 0.1, 2.0]
k2 = [2.0, 2.0, 0.1, 2.0]
a = [10.0, 10.0, 10.0, 10.0]
rate_hz = {RATE_HZ}
[sim]
duration_s = {DURATION_S}
[initial]
h_m = 0.0
[reference.phi_rad]
terms = [{{ amp = 0.05, sin = {{ omega_rad_s = 1.0 }} }}]
[reference.theta_rad]
terms = [{{ amp = 0.05, sin = {{ omega_rad_s = 0.7 }} }}]
[reference.psi_rad]
terms = [{{ amp = 0.05 }}, {{ amp = -0.05, cos = {{ omega_rad_s = 0.5 }} }}]
[reference.h_m]
terms = [{{ amp = 2.0, smoothstep = {{ start_s = 0.0, duration_s = 3.0 }} }}]
"""


def reference(t: float) -> tuple[float, float, float]:
    return 0.05 * math.sin(t), 0.05 * math.sin(0.7 * t), 0.05 * (1.0 - math.cos(0.5 * t))


def test_autopilot_flies_a_px4_style_tcp_plant_with_rotor_speed_outputs(tmp_path: Path) -> None:
    autopilot_bin = BIN_DIR / "autopilot"
    if not autopilot_bin.exists():
        pytest.fail(f"{autopilot_bin} not found: build with `cargo build --workspace --bins` or set FTQUAD_BIN_DIR")
    scenario = tmp_path / "climb.toml"
    scenario.write_text(SCENARIO)
    plant = Px4StylePlant(RATE_HZ, DURATION_S)
    outcome: dict = {}

    def serve() -> None:
        try:
            outcome["result"] = plant.serve(accept_timeout_s=30.0)
        except Exception as e:  # reported by the test below
            outcome["error"] = e

    server = threading.Thread(target=serve, daemon=True)
    server.start()
    summary = tmp_path / "autopilot.json"
    proc = subprocess.Popen(
        [str(autopilot_bin), "--sim", f"tcpout:127.0.0.1:{plant.port}", "--scenario", str(scenario),
         "--summary", str(summary), "--flight-log", str(tmp_path / "flight.csv")],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        server.join(timeout=120)
        assert not server.is_alive(), "the plant did not finish"
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "error" not in outcome, f"plant: {outcome.get('error')!r}\nautopilot:\n{stderr}"
    assert proc.returncode == 0, stderr
    res = outcome["result"]
    n = round(DURATION_S * RATE_HZ) + 1

    # Lockstep as PX4 does it: one answer per sample, for that sample, armed, lockstep flag.
    assert res.steps == n
    assert (res.time_mismatches, res.not_armed, res.not_lockstep) == (0, 0, 0)
    s = json.loads(summary.read_text())
    assert s["state_source"] == "hil_state_quaternion", s
    assert s["steps"] == n and s["clock_gaps"] == 0, s

    # The outputs are rotor speeds: hovering takes F_H = m g / 4 = F_max / 2 per rotor, i.e.
    # u = sqrt(1/2) = 0.707 (normalised force would be 0.5). Over the last second (held at 2 m).
    last = res.controls[-int(RATE_HZ):]
    mean_u = sum(sum(u) for u in last) / (4 * len(last))
    assert abs(mean_u - math.sqrt(0.5)) < 0.01, mean_u

    # It climbed to 2 m and holds it, and tracks the attitude references. Tolerances: the
    # state reaches the autopilot as mm, cm/s and f32 (HIL_STATE_QUATERNION), so the observer
    # sees a quantised ḣ. Measured: final |e_h| 1.6e-3 m, over the last second max |e_h|
    # 2.0e-3 m; over the last 3 s max |e_φ| 2.8e-5, |e_θ| 1.2e-5, |e_ψ| 1.9e-5 rad. Limits are
    # 3-5x those. A wrong sign on any rotor pair or on the yaw torque diverges instead.
    hold = int(RATE_HZ)
    assert abs(res.h_m[-1] - 2.0) < 5e-3, res.h_m[-1]
    assert max(abs(h - 2.0) for h in res.h_m[-hold:]) < 8e-3
    dt = 1.0 / RATE_HZ
    worst = [0.0, 0.0, 0.0]
    for k in range(n - 3 * hold, n):
        ref = reference(k * dt)
        got = (res.phi_rad[k], res.theta_rad[k], res.psi_rad[k])
        worst = [max(w, abs(g - r)) for w, g, r in zip(worst, got, ref)]
    print("max |e| over the last 3 s (phi, theta, psi) [rad]:", worst, "final e_h", res.h_m[-1] - 2.0)
    assert max(map(abs, res.phi_rad)) > 0.04, "it rolled"
    assert all(w < TRACKING_TOLERANCE_RAD for w in worst), worst
