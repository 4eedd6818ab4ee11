"""A campaign on a real Slurm cluster: munged, slurmctld and slurmd from the Debian packages,
configured under a temporary directory on free ports, started and stopped by PID here. A 4-shard
array job runs ``scripts/slurm/sweep.sbatch``; ``sil sweep merge`` joins the shards; the merged
table must be the single-process table byte for byte (Parquet holds the float bits, so this is
bit for bit on every metric).

``scripts/test`` installs ``slurm-wlm`` and ``munge`` when they are missing. Without them (or
without root, which this configuration needs) the test is skipped on a developer's machine and
FAILS when ``CI=true``.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from conftest import ROOT, binary

CAMPAIGN = """
name = "slurm-test"
scenario = "paper"
samples = 10
seed = 11

[set]
"sim.duration_s" = 4.0
fault = [{ motor = 1, kind = "partial", start_s = 2.0, ramp_s = 0.0 }]

[[vary]]
key = "fault[0].motor"
choice = [1, 2, 3, 4]

[[vary]]
key = "fault[0].fraction"
uniform = [0.05, 0.6]

[[vary]]
key = "fault[0].start_s"
uniform = [1.5, 3.0]

[[criteria]]
controller = "dobc"
metric = "tracking.post_fault.h_m.max_abs"
max = 0.05

[[criteria]]
controller = "backstepping"
metric = "tracking.post_fault.h_m.max_abs"
max = 0.05
"""

TOOLS = ["munged", "slurmctld", "slurmd", "sbatch", "sinfo"]


def _tool(name: str) -> str | None:
    return shutil.which(name) or next(
        (str(p) for p in (Path("/usr/sbin") / name, Path("/usr/bin") / name) if p.exists()), None)


def _require_slurm() -> dict[str, str]:
    found = {t: _tool(t) for t in TOOLS}
    missing = [t for t, p in found.items() if p is None]
    problem = None
    if missing:
        problem = f"Slurm/munge not installed (missing {missing}); scripts/test installs slurm-wlm and munge"
    elif os.geteuid() != 0:
        problem = "the single-node Slurm of this test runs its daemons as root"
    if problem:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true: {problem}")
        pytest.skip(problem)
    return found  # type: ignore[return-value]


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Daemons:
    """The processes this test started, stopped by PID (SIGTERM, then SIGKILL) in reverse."""

    def __init__(self) -> None:
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, args: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen:
        out = open(log, "wb")
        p = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, env=env,
                             start_new_session=True)
        self.procs.append((name, p))
        return p

    def stop(self) -> None:
        for _name, p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)


def _wait(what: str, cond, timeout: float, logs: list[Path]) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.3)
    text = "\n".join(f"--- {p}:\n{p.read_text(errors='replace')[-3000:]}" for p in logs if p.exists())
    pytest.fail(f"timed out waiting for {what}\n{text}")


def test_a_four_shard_array_job_merges_into_the_single_process_table(tmp_path: Path) -> None:
    tools = _require_slurm()
    sil = binary("sil")
    tmp_path.chmod(0o700)  # munged refuses a socket directory others can write to
    d = tmp_path / "slurm"
    for sub in ["state", "spool", "log", "munge"]:
        (d / sub).mkdir(parents=True)
    (d / "munge").chmod(0o700)
    key = d / "munge" / "munge.key"
    key.write_bytes(os.urandom(1024))
    key.chmod(0o400)
    sock = d / "munge" / "munge.socket"
    host = socket.gethostname().split(".")[0]
    cpus = os.cpu_count() or 1
    ctld_port, slurmd_port = _free_tcp_port(), _free_tcp_port()
    conf = d / "slurm.conf"
    conf.write_text(f"""ClusterName=ftquadtest
SlurmctldHost={host}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket={sock}
CredType=cred/munge
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/log/slurmctld.log
SlurmdLogFile={d}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
SlurmctldPort={ctld_port}
SlurmdPort={slurmd_port}
NodeName={host} CPUs={cpus} State=UNKNOWN
PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP
""")
    env = dict(os.environ, SLURM_CONF=str(conf))
    logs = [d / "log" / "munged.log", d / "log" / "slurmctld.log", d / "log" / "slurmd.log",
            d / "log" / "slurmctld.out", d / "log" / "slurmd.out"]
    daemons = Daemons()
    try:
        daemons.start("munged", [tools["munged"], "--foreground", "--force", f"--socket={sock}",
                                 f"--key-file={key}", f"--pid-file={d}/munge/munged.pid",
                                 f"--seed-file={d}/munge/munged.seed", f"--log-file={d}/log/munged.log"],
                      d / "log" / "munged.out", env)
        _wait("munged's socket", sock.exists, 20, logs + [d / "log" / "munged.out"])
        daemons.start("slurmctld", [tools["slurmctld"], "-D", "-i", "-f", str(conf)], d / "log" / "slurmctld.out", env)
        daemons.start("slurmd", [tools["slurmd"], "-D", "-f", str(conf)], d / "log" / "slurmd.out", env)

        def node_idle() -> bool:
            r = subprocess.run([tools["sinfo"], "-h", "-N", "-o", "%T"], env=env, capture_output=True, text=True)
            return r.returncode == 0 and r.stdout.strip().startswith("idle")

        _wait("the node to be idle in sinfo", node_idle, 60, logs)

        campaign = tmp_path / "c.toml"
        campaign.write_text(CAMPAIGN)
        single = tmp_path / "single"
        r = subprocess.run([str(sil), "sweep", str(campaign), "--out", str(single), "--jobs", "1"],
                           capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr

        shards = tmp_path / "shards"
        r = subprocess.run([tools["sbatch"], "--wait", "--array=0-3", f"--output={tmp_path}/task-%a.out",
                            f"--chdir={tmp_path}", "--export=ALL,SIL=" + str(sil),
                            str(ROOT / "scripts" / "slurm" / "sweep.sbatch"), str(campaign), str(shards)],
                           capture_output=True, text=True, env=env, timeout=300)
        outs = "\n".join(p.read_text(errors="replace") for p in sorted(tmp_path.glob("task-*.out")))
        assert r.returncode == 0, f"sbatch: {r.stdout}\n{r.stderr}\n{outs}"
        # Each task saw its own index through SLURM_ARRAY_TASK_ID and wrote its own shard.
        assert sorted(p.name for p in shards.glob("shard-*.parquet")) == [f"shard-{k}-of-4.parquet" for k in range(4)]
        for k in range(4):
            assert f"shard {k} of 4" in outs, outs

        r = subprocess.run([str(sil), "sweep", "merge", str(shards)], capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
        assert "merged 4 shards (10 samples)" in r.stdout, r.stdout
        merged = (shards / "samples.parquet").read_bytes()
        assert merged == (single / "samples.parquet").read_bytes(), "merged table differs from the single-process one"
        assert (shards / "summary.json").read_text() == (single / "summary.json").read_text()
    finally:
        daemons.stop()
