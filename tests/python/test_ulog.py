"""The ULogs of a flight, read by PX4's own tools (pyulog's ulog_info, ulog_messages, ulog2csv,
ulog_params): every topic present, at the rates docs/logs.md gives, with the values of the CSV
logs; and a log cut by SIGKILL still reads up to its last complete record.
"""

from __future__ import annotations

import csv
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pyulog import ULog

from conftest import BIN_DIR, ROOT, binary

PAPER = ROOT / "scenarios" / "paper.toml"
TOOLS = Path(sys.executable).parent
#: The paper scenario: 1000 Hz control loop, 25 s, motor 1 loses thrust from 8 s.
RATE_HZ = 1000
STEPS = 25001

OWN_TOPICS = ["dobc_state", "dobc_reference", "dobc_observer", "dobc_control"]
PX4_TOPICS = ["vehicle_attitude", "vehicle_attitude_setpoint", "vehicle_local_position",
              "vehicle_local_position_setpoint", "actuator_motors", "vehicle_status", "sensor_combined",
              "failure_detector_status"]


def tool(name: str, *args: str) -> str:
    out = subprocess.run([str(TOOLS / name), *args], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, f"{name} {args}: {out.stderr}"
    return out.stdout


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    """`sil run` of the paper scenario with every log (ULog and CSV), both controllers."""
    out = tmp_path_factory.mktemp("ulog") / "r"
    p = subprocess.run([str(binary("sil")), "run", str(PAPER), "--out", str(out), "--logs", "all"],
                       capture_output=True, text=True, timeout=600, env={**os.environ, "FTQUAD_BIN_DIR": str(BIN_DIR)})
    assert p.returncode == 0, p.stdout + p.stderr
    return out


def test_ulog_info_lists_every_topic_at_its_rate(run: Path):
    info = tool("ulog_info", str(run / "dobc" / "flight.ulg"))
    for t in OWN_TOPICS + PX4_TOPICS:
        assert f" {t} (0," in info, f"{t} missing from ulog_info:\n{info}"
    log = ULog(str(run / "dobc" / "flight.ulg"))
    by_name = {d.name: d for d in log.data_list}
    # The observer's topics at every control step, timestamps 1 ms apart.
    for t in OWN_TOPICS:
        ts = by_name[t].data["timestamp"]
        assert len(ts) == STEPS, t
        assert set(int(d) for d in (ts[1:] - ts[:-1])) == {1_000_000 // RATE_HZ}, t
    # PX4's topics at 100 Hz, the status topics at 10 Hz and at every change.
    for t in ["vehicle_attitude", "vehicle_local_position", "actuator_motors", "sensor_combined"]:
        ts = by_name[t].data["timestamp"]
        assert len(ts) == 2501 and set(int(d) for d in (ts[1:] - ts[:-1])) == {10_000}, t
    assert len(by_name["vehicle_status"].data["timestamp"]) >= 251
    assert log.msg_info_dict["sys_name"] == "ftquad"
    truth = tool("ulog_info", str(run / "dobc" / "truth.ulg"))
    assert " plant_truth (0," in truth and " vehicle_local_position_groundtruth (0," in truth


def test_statustext_are_logged_messages_and_parameters_are_in_the_header(run: Path):
    messages = tool("ulog_messages", str(run / "dobc" / "flight.ulg"))
    # The detector flags motor 1 after its 8 s onset (docs/fault-detection.md).
    assert "CRITICAL: motor 1: thrust loss" in messages, messages
    params = tool("ulog_params", str(run / "dobc" / "flight.ulg"))
    values = dict(line.split(",", 1) for line in params.splitlines() if "," in line)
    assert float(values["DOBC_EN"]) == 1.0
    params_bs = tool("ulog_params", str(run / "backstepping" / "flight.ulg"))
    assert "DOBC_EN,0" in params_bs


def read_csv(path: Path) -> dict[str, list[float]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], rows[1:]
    return {name: [float(r[i]) for r in rows] for i, name in enumerate(header)}


def test_ulog2csv_values_match_the_csv_flight_log(run: Path, tmp_path: Path):
    tool("ulog2csv", str(run / "dobc" / "flight.ulg"), "-o", str(tmp_path), "-m", "dobc_observer,dobc_control")
    observer = read_csv(tmp_path / "flight_dobc_observer_0.csv")
    control = read_csv(tmp_path / "flight_dobc_control_0.csv")
    flight = read_csv(run / "dobc" / "flight.csv")
    assert len(observer["timestamp"]) == len(flight["t_s"]) == STEPS
    # The fault on motor 1 was felt: its estimate reaches > 0.5 N of thrust loss.
    assert min(flight["df_hat1_n"]) < -0.5
    # Both carry the same doubles and both print the shortest decimal that reads back to them:
    # measured equal at every step of both runs, so compared exactly.
    for ulog_col, csv_col, table in [("df_hat[0]", "df_hat1_n", observer), ("df_hat[1]", "df_hat2_n", observer),
                                     ("s1[3]", "s1_h_m", observer), ("force[0]", "f1_n", control)]:
        assert table[ulog_col] == flight[csv_col], ulog_col
    for k in range(0, STEPS, 997):
        assert observer["timestamp"][k] == round(flight["t_s"][k] * 1e6)


def records_end(path: Path) -> tuple[int, int]:
    """Walks the ULog records from the end of the 16-byte header: (offset reached, size)."""
    data = path.read_bytes()
    at = 16
    while at + 3 <= len(data):
        size, = struct.unpack_from("<H", data, at)
        if at + 3 + size > len(data):
            break
        at += 3 + size
    return at, len(data)


def test_a_log_cut_by_sigkill_reads_up_to_its_last_record(tmp_path: Path):
    log = tmp_path / "flight.ulg"
    plant = subprocess.Popen([str(binary("plant-sim")), "--sim", "udpin:127.0.0.1:0", "--scenario", str(PAPER),
                              "--speed", "5"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                             start_new_session=True)
    autopilot = None
    try:
        line = plant.stdout.readline()
        assert line.startswith("plant-sim: listening on "), line
        addr = line.split()[-1]
        autopilot = subprocess.Popen([str(binary("autopilot")), "--sim", f"udpout:{addr}", "--scenario", str(PAPER),
                                      "--gcs", "none", "--ulog", str(log)], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, start_new_session=True)
        # Past the fault onset at 8 s (sim time) at 5x: about 2 s of wall time.
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (not log.exists() or log.stat().st_size < 4_000_000):
            time.sleep(0.05)
        os.kill(autopilot.pid, signal.SIGKILL)
        autopilot.wait(10)
    finally:
        for p in [autopilot, plant]:
            if p is not None and p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(10)
    assert autopilot.returncode == -signal.SIGKILL
    reached, size = records_end(log)
    # Records are handed to the file whole: the file ends on a record boundary.
    assert reached == size, f"torn record: {size - reached} bytes after the last complete one"
    ulog = ULog(str(log))
    ts = next(d for d in ulog.data_list if d.name == "dobc_observer").data["timestamp"]
    assert len(ts) > 8 * RATE_HZ, "killed before the fault onset"
    assert set(int(d) for d in (ts[1:] - ts[:-1])) == {1000}
