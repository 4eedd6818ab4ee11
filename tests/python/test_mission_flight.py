"""An uploaded mission flown by the real processes (``sil up``) from pymavlink: the square
(takeoff to 5 m, 5 m/s, four corners 20 m apart with a 0.5 m acceptance radius, return to
launch) uploaded with MISSION_ITEM_INT, started with MAV_CMD_MISSION_START, a 30 % loss of
motor 1 injected at mid-mission; every MISSION_ITEM_REACHED in order, each corner reached inside
its radius, MISSION_CURRENT active then complete, and the vehicle lands home and disarms."""

import math
from pathlib import Path

from conftest import free_udp_port
from ftquad_gcs import Vehicle, mavlink
from test_mission_protocol import ANSWER_S, home, item, north_e7, text_since, upload

#: Wall-clock bound of the whole flight [s]: about 50 s of sim time at the tests' 5× speed is
#: about 10 s; 120 s leaves room for a loaded machine.
FLIGHT_S = 120.0


def east_e7(metres: float, lat_e7: int) -> int:
    """degE7 of longitude for `metres` east at latitude `lat_e7` (the autopilot's flat earth)."""
    return round(math.degrees(metres / (6_378_137.0 * math.cos(math.radians(lat_e7 * 1e-7)))) * 1e7)


CORNERS = [(20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0)]


def square_mission(lat, lon):
    items = [
        item(0, mavlink.MAV_CMD_NAV_TAKEOFF, z=5.0, p=(0.0, 0.0, 0.0, math.nan)),
        item(1, mavlink.MAV_CMD_DO_CHANGE_SPEED, p=(1.0, 5.0, -1.0, 0.0), frame=mavlink.MAV_FRAME_MISSION),
    ]
    for k, (n, e) in enumerate(CORNERS):
        items.append(item(2 + k, mavlink.MAV_CMD_NAV_WAYPOINT, lat + north_e7(n), lon + east_e7(e, lat), 5.0,
                          (0.0, 0.5, 0.0, math.nan)))
    items.append(item(6, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    return items


def test_the_square_mission_is_flown_through_a_motor_loss_and_lands_home(vehicle):
    v = vehicle
    lat, lon = home(v)
    items = square_mission(lat, lon)
    assert upload(v, items).type == mavlink.MAV_MISSION_ACCEPTED
    v.arm()
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_MISSION_START, 0, 0) == mavlink.MAV_RESULT_ACCEPTED, v.statustexts()[-3:]
    v.wait_mode("AUTO.MISSION", ANSWER_S, since=m)
    active = v.wait("MISSION_CURRENT", ANSWER_S,
                    lambda c: c.mission_state == mavlink.MISSION_STATE_ACTIVE, since=m)
    assert active.total == len(items)

    # Mid-mission: once the second corner (item 3) is reached, 30 % of motor 1 is lost.
    v.wait("MISSION_ITEM_REACHED", FLIGHT_S, lambda r: r.seq == 3, since=m)
    f = v.mark()
    assert v.inject_failure(1, 0.3) == mavlink.MAV_RESULT_ACCEPTED
    v.wait_disarmed(timeout=FLIGHT_S, since=f)

    reached = v.since(m, "MISSION_ITEM_REACHED")
    assert [r.seq for r in reached] == list(range(len(items))), [r.seq for r in reached]
    # Each corner reached inside its 0.5 m radius: the position sent last before its
    # MISSION_ITEM_REACHED (the vehicle is at rest there: legs fly rest to rest).
    positions = v.since(m, ["LOCAL_POSITION_NED", "MISSION_ITEM_REACHED"])
    last = None
    for msg in positions:
        if msg.get_type() == "LOCAL_POSITION_NED":
            last = (msg.x, msg.y)
        elif 2 <= msg.seq <= 5:
            n, e = CORNERS[msg.seq - 2]
            d = math.hypot(last[0] - n, last[1] - e)
            # 0.5 m radius + the distance flown between two telemetry samples near rest.
            assert d <= 0.6, f"corner {msg.seq}: reached {d:.2f} m away"
    # The horizontal reference is reported while the mission flies: POSITION_TARGET_LOCAL_NED
    # with x, y not masked, close to the vehicle (the reference leads it by the tracking error,
    # millimetres here; 1 m allows for the two messages being sampled apart at 5 m/s).
    targets = [t for t in v.since(m, "POSITION_TARGET_LOCAL_NED")
               if not t.type_mask & mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE]
    assert len(targets) > 50, len(targets)
    far = max(abs(t.x) + abs(t.y) for t in targets)
    assert far > 19.0, f"the targets never left home: {far:.1f} m"
    pos = v.latest("LOCAL_POSITION_NED")
    tgt = targets[-1]
    assert math.hypot(tgt.x - pos.x, tgt.y - pos.y) < 1.0, (tgt, pos)
    # Felt: the observer's estimate of motor 1's loss (30 % of ≈ 4.4 N at hover ≈ −1.3 N),
    # from the DF1 telemetry after the injection.
    df1 = [x.value for x in v.since(f, "NAMED_VALUE_FLOAT") if x.name.rstrip("\x00") == "DF1"]
    assert df1 and min(df1) < -1.0, f"DF1 reached only {min(df1, default=0.0):.2f} N"
    # Handled: the mission completed, the return landed home.
    assert v.wait("MISSION_CURRENT", ANSWER_S,
                  lambda c: c.mission_state == mavlink.MISSION_STATE_COMPLETE, since=f)
    p = v.latest("LOCAL_POSITION_NED")
    assert math.hypot(p.x, p.y) < 0.5, f"landed at ({p.x:.2f}, {p.y:.2f}) m"
    text_since(v, m, "mission complete")


def test_mission_start_from_an_item_and_a_bad_item_number(vehicle):
    v = vehicle
    lat, lon = home(v)
    items = square_mission(lat, lon)
    assert upload(v, items).type == mavlink.MAV_MISSION_ACCEPTED
    v.arm()
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_MISSION_START, 9, 0) == mavlink.MAV_RESULT_DENIED
    assert text_since(v, m, "MISSION_START") == "MISSION_START: param1 (first item) = 9 is outside -1..=6"
    v.wait_armed(True, ANSWER_S)
    assert v.mode() != "AUTO.MISSION"
    # From item 1 (skip the takeoff item: the first corner's climb takes off).
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_MISSION_START, 1, 0) == mavlink.MAV_RESULT_ACCEPTED
    v.wait("MISSION_ITEM_REACHED", FLIGHT_S, lambda r: r.seq == 2, since=m)
    assert [r.seq for r in v.since(m, "MISSION_ITEM_REACHED")] == [1, 2]
    # A mission set-current while flying goes there: back to the last corner (home).
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 5) == mavlink.MAV_RESULT_ACCEPTED
    v.wait("MISSION_ITEM_REACHED", FLIGHT_S, lambda r: r.seq == 5, since=m)
    # Items 2..4 skipped; the return (6) may follow at once (it is reached as it starts).
    seqs = [r.seq for r in v.since(m, "MISSION_ITEM_REACHED")]
    assert seqs[0] == 5 and set(seqs) <= {5, 6}, seqs
    p = v.latest("LOCAL_POSITION_NED")
    assert math.hypot(p.x, p.y) < 0.6


def test_a_plan_file_given_to_sil_up_is_flown_on_arming(start_sim, tmp_path):
    """``sil up --mission scenarios/square.plan``: AUTO.MISSION is selected on the ground, so
    arming flies the shipped square (takeoff, 5 m/s, four corners held 1 s, land at home)."""
    plan = Path(__file__).resolve().parents[2] / "scenarios" / "square.plan"
    port = free_udp_port()
    sim = start_sim([f"udpout:127.0.0.1:{port}"], extra=["--mission", str(plan)])
    with Vehicle.connect(f"udpin:127.0.0.1:{port}") as v:
        v.wait_heartbeat(timeout=20)
        v.wait("SYS_STATUS", 20, lambda s: s.onboard_control_sensors_health & 1)
        v.wait_mode("AUTO.MISSION", ANSWER_S)
        assert not v.armed()
        cur = v.wait("MISSION_CURRENT", ANSWER_S, lambda c: c.total > 0)
        assert cur.mission_state == mavlink.MISSION_STATE_NOT_STARTED, sim.log()
        m = v.mark()
        v.arm()
        v.wait_disarmed(timeout=FLIGHT_S, since=m)
        assert [r.seq for r in v.since(m, "MISSION_ITEM_REACHED")] == list(range(cur.total))
        p = v.latest("LOCAL_POSITION_NED")
        assert math.hypot(p.x, p.y) < 0.5, f"landed at ({p.x:.2f}, {p.y:.2f}) m"
    assert sim.stop() == 0, sim.log()
    # The flight ULog has the mission: dobc_position rows with the item flown and each reached.
    from pyulog import ULog
    pos = next(d for d in ULog(str(sim.log_dir / "flight.ulg"), ["dobc_position"]).data_list).data
    # (The last item, the land, is reached at touchdown, where the position loop stops: it has
    # no row.)
    reached = sorted({int(r) for r in pos["waypoint_reached"] if r >= 0})
    assert reached == list(range(cur.total - 1)), reached
    assert max(abs(pos["pos_ne_ref[0]"]).max(), abs(pos["pos_ne_ref[1]"]).max()) > 19.0
