"""The autopilot flies the real RotorPy: its PX4 preset through its own PX4Multirotor.

``rotorpy_driver.py`` configures RotorPy (vehicle file and simulator class as shipped, RK45) and
is the TCP server PX4Multirotor is; the autopilot connects with ``--sim tcpout:…`` and
``scenarios/rotorpy.toml``, nothing else. The flight: 4 simulated seconds hovering at 1 m from
a start facing east; at 2 s rotor 2 loses 30 % of its thrust coefficient.

Checked: how many RotorPy steps flew zero rotor speed because an answer missed RotorPy's 10 ms
wait, and an answer withheld only after such a miss; the heading stays where it started
(the yaw reference is relative to the heading at arming); the altitude holds; the detector names
motor 2 after the loss and nothing before it; no common-mode warning (F_max derived from
RotorPy's rotor_speed_max and k_eta agrees with the plant).
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
BIN_DIR = Path(os.environ.get("FTQUAD_BIN_DIR", ROOT / "target" / "debug"))
SCENARIO = ROOT / "scenarios" / "rotorpy.toml"

try:
    import rotorpy  # noqa: F401

    HAVE_ROTORPY = True
except ImportError:
    HAVE_ROTORPY = False

DT_S = 0.002  # scenarios/rotorpy.toml: rate_hz = 500
DURATION_S = 4.0
FAULT_MOTOR, FAULT_FRACTION, FAULT_START_S = 2, 0.3, 2.0
# RotorPy's geodetic origin (PX4Multirotor.enu_to_geodetic's defaults): h is then RotorPy's z.
ORIGIN = "40.0,-74.3,0"


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc: subprocess.Popen) -> None:
    """SIGINT, then SIGKILL by PID if it does not stop."""
    if proc.poll() is None:
        try:
            os.kill(proc.pid, signal.SIGINT)
            proc.wait(10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.kill(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(5)


def test_rotorpy_px4_preset_hovers_and_the_lost_rotor_is_named(tmp_path: Path) -> None:
    if not HAVE_ROTORPY:
        # scripts/test installs it (tests/python/requirements-rotorpy.txt); CI must run this.
        if os.environ.get("CI") == "true":
            pytest.fail("rotorpy is not installed in the test venv")
        pytest.skip("rotorpy not installed: pip install -r tests/python/requirements-rotorpy.txt")
    autopilot = BIN_DIR / "autopilot"
    if not autopilot.exists():
        pytest.fail(f"{autopilot} not found: build with `cargo build --workspace --bins` or set FTQUAD_BIN_DIR")
    port = free_tcp_port()
    truth = tmp_path / "rotorpy.csv"
    driver_log = open(tmp_path / "driver.log", "wb")
    driver = subprocess.Popen(
        [sys.executable, str(HERE / "rotorpy_driver.py"), "--port", str(port), "--duration", str(DURATION_S),
         "--dt", str(DT_S), "--fault-motor", str(FAULT_MOTOR), "--fault-fraction", str(FAULT_FRACTION),
         "--fault-start", str(FAULT_START_S), "--out", str(truth)],
        stdin=subprocess.DEVNULL, stdout=driver_log, stderr=subprocess.STDOUT)
    summary, ulog = tmp_path / "autopilot.json", tmp_path / "flight.ulg"
    ap_log = open(tmp_path / "autopilot.log", "wb")
    ap = subprocess.Popen(
        [str(autopilot), "--sim", f"tcpout:127.0.0.1:{port}", "--scenario", str(SCENARIO), "--origin", ORIGIN,
         "--gcs", "none", "--connect-timeout", "60", "--summary", str(summary), "--ulog", str(ulog),
         "--flight-log", str(tmp_path / "flight.csv")],
        stdin=subprocess.DEVNULL, stdout=ap_log, stderr=subprocess.STDOUT)
    try:
        driver_rc = driver.wait(timeout=300)
        ap_rc = ap.wait(timeout=30)
    finally:
        stop(driver)
        stop(ap)
        driver_log.close()
        ap_log.close()
    logs = f"driver:\n{(tmp_path / 'driver.log').read_text()}\nautopilot:\n{(tmp_path / 'autopilot.log').read_text()}"
    assert driver_rc == 0, logs
    assert ap_rc == 0, logs

    rows = list(csv.DictReader(truth.open()))
    n = round(DURATION_S / DT_S)
    assert len(rows) == n + 1, logs
    s = json.loads(summary.read_text())
    assert s["state_source"] == "hil_state_quaternion" and s["rates"] == "gyro", s
    assert s["unmatched_states"] == 0 and s["clock_gaps"] == 0, s

    # Lockstep: RotorPy flew each step on the answer to its own sample, except where an answer
    # missed RotorPy's 10 ms wait (it then flies zero rotor speed for that step and, since it
    # takes the oldest answer queued, the late one on the next step and onwards). The autopilot
    # withholds one answer whenever RotorPy's next sample was already there as it answered,
    # which ends such a shift. Measured with 2001 steps: on a quiet machine no miss; with six
    # other builds running (load 16 on 2 cores) 1-5 misses, and up to 213 under the worst of it
    # (then 6 cm altitude error: still inside the bounds below).
    missed = [k for k, r in enumerate(rows) if r["answer_time_usec"] == ""]
    late = [k for k, r in enumerate(rows)
            if r["answer_time_usec"] not in ("", r["sample_time_usec"])]
    print(f"{len(missed)} steps missed the 10 ms wait, {len(late)} flew an older answer; "
          f"{s['answers_withheld']} answers withheld")
    assert len(missed) <= 0.15 * n, missed
    assert s["answers_withheld"] <= len(missed) + 1, s

    t = [float(r["t_s"]) for r in rows]
    h = [-float(r["down_m"]) for r in rows]
    yaw = [float(r["yaw_rad"]) for r in rows]
    thrust = [float(r[f"thrust{FAULT_MOTOR}_n"]) for r in rows]
    before = [k for k, tk in enumerate(t) if tk < FAULT_START_S]
    after = [k for k, tk in enumerate(t) if tk >= FAULT_START_S]

    # The fault was felt: rotor 2 gives 30 % less thrust than its speed would give.
    omega = [float(r[f"omega{FAULT_MOTOR}_rad_s"]) for r in rows]
    k = after[len(after) // 2]
    assert abs(thrust[k] / (5e-6 * omega[k] ** 2) - (1 - FAULT_FRACTION)) < 1e-9

    # Heading: RotorPy starts facing east (pi/2 from north); no yaw step to north.
    yaw_err = max(abs(y - math.pi / 2) for y in yaw)
    # Altitude: the hover before the fault, and after it.
    e_before = max(abs(h[k] - 1.0) for k in before)
    e_after = max(abs(h[k] - 1.0) for k in after)
    print(f"max |yaw - pi/2| {yaw_err:.2e} rad, max |e_h| before {e_before:.2e} m, after {e_after:.2e} m")
    # Measured on a quiet machine (no missed step): max |yaw - pi/2| 1.2e-2 rad (after the loss),
    # max |e_h| 5.4e-5 m before the loss and 2.1e-2 m after. Zero-rotor-speed steps (missed
    # answers, above) knock the hover: with 213 of them 8.6e-2 rad, 6.2e-2 m and 4.3e-2 m.
    quiet = not missed
    assert yaw_err < (0.03 if quiet else 0.15), yaw_err
    assert e_before < (1e-3 if quiet else 0.1), e_before
    assert e_after < (0.05 if quiet else 0.1), e_after

    # The detector: motor 2 named after the loss, nothing before it, no common-mode warning.
    from pyulog import ULog

    texts = [(m.timestamp * 1e-6, m.message) for m in ULog(str(ulog)).logged_messages]
    motor_texts = [(tm, m) for tm, m in texts if m.startswith("motor ") or m.startswith("all 4 motors")]
    assert motor_texts, texts
    assert all(tm >= FAULT_START_S for tm, _ in motor_texts), motor_texts
    assert motor_texts[0][1].startswith(f"motor {FAULT_MOTOR}: thrust loss"), motor_texts
    assert all(m.startswith(f"motor {FAULT_MOTOR}:") for _, m in motor_texts), motor_texts
    detection_s = motor_texts[0][0] - FAULT_START_S
    print(f"motor {FAULT_MOTOR} named {detection_s * 1e3:.0f} ms after the loss: {motor_texts[0][1]}")
    # Measured 168 ms ("motor 2: thrust loss 25 % (1.0 N)", the estimate still converging).
    assert detection_s < 0.5, detection_s
