"""The parameter protocol: list, read, set, refusal with the old value, persistence across a
restart, and a change applied in flight (DOBC_EN)."""

import math

from conftest import free_udp_port
from ftquad_gcs import Vehicle, text_of

#: docs/interface.md's table: name → default.
SPEC_DEFAULTS = {
    "DOBC_EN": 1, "DOBC_A1": 10, "DOBC_A2": 10, "DOBC_A3": 10, "DOBC_A4": 10,
    "CTL_K1_R": 2, "CTL_K1_P": 2, "CTL_K1_Y": 0.1, "CTL_K1_H": 2,
    "CTL_K2_R": 2, "CTL_K2_P": 2, "CTL_K2_Y": 0.1, "CTL_K2_H": 2,
}


def test_list_read_set_and_refusals(vehicle):
    v = vehicle
    params = v.param_list()
    # Every parameter of the spec at its default (f32 on the wire).
    for name, default in SPEC_DEFAULTS.items():
        assert math.isclose(params[name], default, rel_tol=1e-6), (name, params.get(name))
    assert len(params) >= 40, "every tunable is declared (fcs::params)"
    assert all(len(n) <= 16 for n in params)
    assert math.isclose(v.param_get("CTL_K1_Y"), 0.1, rel_tol=1e-6)

    assert v.param_set("DOBC_A2", 25.0) == 25.0
    assert v.param_get("DOBC_A2") == 25.0
    # Refused: out of range, not finite, not one of an enumeration's values. The answer
    # carries the old value, and a STATUSTEXT says why.
    for name, bad in (("DOBC_A2", 1e6), ("DOBC_A2", math.nan), ("DOBC_EN", 0.5), ("CTL_K1_R", -1.0)):
        m = v.mark()
        old = v.param_get(name)
        assert v.param_set(name, bad) == old, (name, bad)
        text = v.wait_statustext(f"{name}=", since=m)
        assert "refused" in text, text
    # Valid alone but inconsistent with another parameter (tilt limit above the failsafe's).
    assert v.param_set("MPC_TILTMAX_AIR", 1.2) == params["MPC_TILTMAX_AIR"]
    assert v.param_get("DOBC_A2") == 25.0


def test_parameters_persist_across_a_restart(start_sim, tmp_path):
    params = tmp_path / "params.txt"
    port = free_udp_port()
    sim = start_sim([f"udpout:127.0.0.1:{port}"], params=params)
    with Vehicle.connect(f"udpin:127.0.0.1:{port}") as v:
        v.wait_heartbeat(timeout=20)
        assert v.param_set("DOBC_A3", 20.0) == 20.0
        assert v.param_set("MIS_TAKEOFF_ALT", 3.25) == 3.25
    assert sim.stop() == 0
    text = params.read_text()
    assert "DOBC_A3 20\n" in text and "MIS_TAKEOFF_ALT 3.25\n" in text and "# crc32 " in text
    # No temporary file left next to it (written atomically: temp + fsync + rename).
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".params")) == []

    port = free_udp_port()
    start_sim([f"udpout:127.0.0.1:{port}"], params=params)
    with Vehicle.connect(f"udpin:127.0.0.1:{port}") as v:
        v.wait_heartbeat(timeout=20)
        assert v.param_get("DOBC_A3") == 20.0
        assert v.param_get("MIS_TAKEOFF_ALT") == 3.25
        assert v.param_get("DOBC_A1") == 10.0


def test_dobc_en_switches_the_law_in_flight(vehicle):
    """With plain backstepping (DOBC_EN = 0) a 30 % loss on motor 2 leaves a steady altitude
    error; switching DOBC_EN to 1 in flight removes it."""
    v = vehicle
    v.arm()
    v.takeoff(2.5)
    v.wait_altitude(2.5, tol_m=0.02, timeout=30)
    v.wait_mode("ALTCTL", timeout=30)
    assert v.param_set("DOBC_EN", 0.0) == 0.0
    v.inject_failure(motor=2, fraction=0.3)
    v.sleep_sim(6.0)
    sag = 2.5 - v.altitude_m()
    # The observer still runs as a monitor: the loss is estimated but not compensated.
    assert v.df()[1] < -1.0, v.df()
    # Backstepping's steady error for this loss (dobc::bounds::backstepping_steady_state):
    # measured 0.20..0.23 m from 2 s to 8 s after onset; the DOBC holds within 0.02 m.
    assert sag > 0.1, f"backstepping should sag under the loss, sag {sag:.3f} m"
    m = v.mark()
    assert v.param_set("DOBC_EN", 1.0) == 1.0
    v.sleep_sim(6.0)
    assert abs(2.5 - v.altitude_m()) < 0.02, v.altitude_m()
    alts = [-p.z for p in v.since(m, "LOCAL_POSITION_NED")]
    assert max(alts) < 2.5 + 0.05, "no overshoot worth the name when the compensation comes in"
