"""Fixtures: a simulated vehicle (``sil up`` → plant-sim + autopilot) on free loopback ports.

Binaries come from ``FTQUAD_BIN_DIR`` (default ``target/debug``; ``scripts/test`` builds them).
Every process is started in its own session and stopped at teardown by its PID (SIGINT, then
SIGKILL of its process group if it does not stop), whatever the test did.
"""

from __future__ import annotations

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
sys.path.insert(0, str(HERE))

from ftquad_gcs import Vehicle  # noqa: E402

BIN_DIR = Path(os.environ.get("FTQUAD_BIN_DIR", ROOT / "target" / "debug"))
#: Lockstep speed factor for the tests (sim seconds per wall second). 5 keeps the suite short
#: on a 2-core machine; the debug build sustains about 8x (measured, docs/ground-station.md).
SPEED = float(os.environ.get("FTQUAD_TEST_SPEED", "5"))


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def binary(name: str) -> Path:
    p = BIN_DIR / name
    if not p.exists():
        pytest.fail(f"{p} not found: build with `cargo build --workspace --bins` or set FTQUAD_BIN_DIR")
    return p


class Sim:
    """``sil up`` running on free ports, with the log directory and parameter file in ``tmp``."""

    def __init__(self, tmp: Path, gcs_urls: list[str], speed: float = SPEED, extra: list[str] | None = None,
                 params: Path | None = None):
        self.tmp = tmp
        self.log_dir = tmp / "logs"
        self.params = params or (tmp / "params.txt")
        self.gcs_urls = gcs_urls
        args = [str(binary("sil")), "up", "--speed", str(speed), "--sim", "udpin:127.0.0.1:0",
                "--log-dir", str(self.log_dir), "--params", str(self.params), "--bin-dir", str(BIN_DIR)]
        for u in gcs_urls:
            args += ["--gcs", u]
        args += extra or []
        self.stderr_path = tmp / f"sil-up-{int(time.time() * 1000)}.log"
        self._stderr = open(self.stderr_path, "wb")
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=self._stderr, stderr=subprocess.STDOUT,
                                     start_new_session=True, cwd=tmp)

    def log(self) -> str:
        self._stderr.flush()
        return self.stderr_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (as Ctrl-C), wait; SIGKILL the process group if it does not stop."""
        if self.proc.poll() is None:
            try:
                os.kill(self.proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait(5)
        self._stderr.close()
        return self.proc.returncode


@pytest.fixture
def start_sim(tmp_path):
    """``start_sim(gcs_urls=None, **kw)`` → :class:`Sim`; every sim started is stopped at teardown."""
    started: list[Sim] = []

    def start(gcs_urls=None, **kw) -> Sim:
        if gcs_urls is None:
            gcs_urls = [f"udpout:127.0.0.1:{free_udp_port()}"]
        s = Sim(tmp_path, gcs_urls, **kw)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


def listen_url(udpout_url: str) -> str:
    """The pymavlink URL that receives what an autopilot ``udpout:`` link sends."""
    assert udpout_url.startswith("udpout:")
    return "udpin:" + udpout_url[len("udpout:"):]


@pytest.fixture
def vehicle(start_sim):
    """A fresh simulated vehicle, disarmed on the ground, and a pymavlink ground station on it."""
    port = free_udp_port()
    sim = start_sim([f"udpout:127.0.0.1:{port}"])
    v = Vehicle.connect(f"udpin:127.0.0.1:{port}")
    try:
        v.wait_heartbeat(timeout=20)
        # Ready once the plant's state flows (sensors healthy, prearm checks can pass).
        v.wait("SYS_STATUS", 20, lambda m: m.onboard_control_sensors_health & 1)
    except Exception:
        v.close()
        raise AssertionError(f"vehicle did not come up; sil up said:\n{sim.log()}")
    v.sim = sim
    yield v
    v.close()
