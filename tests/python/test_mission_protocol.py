"""The MAVLink mission protocol with pymavlink against real processes (``sil up``): upload and
download of MISSION_ITEM_INT (every field back as sent), clear, set current, the re-sent
request of an unanswered item, each refusal with its exact MAV_MISSION_RESULT and STATUSTEXT,
the previous mission kept after a refusal, and MAV_CMD_MISSION_START refused while disarmed
or without a mission."""

import math

import pytest

from ftquad_gcs import GcsError, mavlink, text_of

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
#: Wall-clock wait for one answer [s]. Answers come within milliseconds on an idle machine;
#: with seven builds on two cores the GCS thread was seen starved for over 3 s, so 10 s.
ANSWER_S = 10.0
REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def home(v):
    """Home (degE7) from GLOBAL_POSITION_INT on the ground: the vehicle sits at home."""
    g = v.wait("GLOBAL_POSITION_INT", 5)
    return g.lat, g.lon


def north_e7(metres: float) -> int:
    """degE7 of latitude for `metres` north (flat earth, WGS-84 equatorial radius, as the
    autopilot converts)."""
    return round(math.degrees(metres / 6_378_137.0) * 1e7)


def item(seq, command, x=0, y=0, z=0.0, p=(0.0, 0.0, 0.0, 0.0), frame=REL_INT, current=0, autocontinue=1):
    return dict(seq=seq, frame=frame, command=command, current=current, autocontinue=autocontinue,
                param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z)


def square(lat, lon):
    """Takeoff to 5 m, two waypoints (hold 1 s, radius 0.5 m), a speed change, land."""
    return [
        item(0, mavlink.MAV_CMD_NAV_TAKEOFF, z=5.0, p=(0.0, 0.0, 0.0, math.nan)),
        item(1, mavlink.MAV_CMD_NAV_WAYPOINT, lat + north_e7(20.0), lon, 5.0, (1.0, 0.5, 0.0, math.nan)),
        item(2, mavlink.MAV_CMD_DO_CHANGE_SPEED, p=(1.0, 3.0, -1.0, 0.0), frame=mavlink.MAV_FRAME_MISSION),
        item(3, mavlink.MAV_CMD_NAV_WAYPOINT, lat + north_e7(20.0), lon + 321, 6.5, (0.0, 0.75, 0.0, 0.0)),
        item(4, mavlink.MAV_CMD_NAV_LAND, lat, lon, 0.0),
    ]


def send_item(v, it):
    v.send("mission_item_int_send", 1, 1, it["seq"], it["frame"], it["command"], it["current"],
           it["autocontinue"], it["param1"], it["param2"], it["param3"], it["param4"], it["x"], it["y"],
           it["z"], MISSION)


def upload(v, items, answer=True):
    """MISSION_COUNT, then each requested item: the MISSION_ACK. The autopilot asks for every
    item with MISSION_REQUEST_INT, in order."""
    m = v.mark()
    v.send("mission_count_send", 1, 1, len(items), MISSION)
    for it in items:
        # (A re-sent request for the previous item may still be on its way: skip it.)
        req = v.wait(["MISSION_REQUEST_INT", "MISSION_ACK"], ANSWER_S,
                     lambda r, s=it["seq"]: r.get_type() == "MISSION_ACK" or r.seq == s, since=m)
        if req.get_type() == "MISSION_ACK":
            return req
        assert req.seq == it["seq"], (req.seq, it["seq"])
        m = v.mark()
        send_item(v, it)
    return v.wait("MISSION_ACK", ANSWER_S, since=m)


def download(v):
    """As a ground station downloads: each request is sent again if unanswered (as QGC does)."""
    def ask(send, types, cond):
        for _ in range(3):
            m = v.mark()
            send()
            try:
                return v.wait(types, ANSWER_S / 3, cond, since=m)
            except GcsError:
                continue
        raise GcsError(f"no {types} after 3 requests")
    n = ask(lambda: v.send("mission_request_list_send", 1, 1, MISSION), "MISSION_COUNT",
            lambda c: c.mission_type == MISSION).count
    got = []
    for seq in range(n):
        got.append(ask(lambda s=seq: v.send("mission_request_int_send", 1, 1, s, MISSION), "MISSION_ITEM_INT",
                       lambda i, s=seq: i.seq == s))
    v.send("mission_ack_send", 1, 1, mavlink.MAV_MISSION_ACCEPTED, MISSION)
    return got


def same_float(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


def assert_same(got, want):
    assert len(got) == len(want)
    for g, w in zip(got, want):
        for k in ("seq", "frame", "command", "autocontinue", "x", "y"):
            assert getattr(g, k) == w[k], (k, g, w)
        for k in ("param1", "param2", "param3", "param4", "z"):
            assert same_float(getattr(g, k), w[k]), (k, g, w)
        assert g.mission_type == MISSION
    # The current item (0 after an upload) is flagged on download.
    assert [g.current for g in got] == [1] + [0] * (len(got) - 1)


def text_since(v, m, contains, timeout=ANSWER_S):
    """The whole STATUSTEXT containing `contains` received after `m`: a single one (id 0), or
    the last chunk of a long one, whose text the helper replaced by the joined whole (earlier
    chunks are 50 bytes, the joined text longer)."""
    def whole(t):
        text = text_of(t.text)
        return contains in text and (getattr(t, "id", 0) == 0 or len(text.encode()) > 50)
    msg = v.wait("STATUSTEXT", timeout, whole, since=m)
    return text_of(msg.text)


def test_upload_then_download_gives_every_field_back_and_clear_empties_it(vehicle):
    v = vehicle
    lat, lon = home(v)
    items = square(lat, lon)
    ack = upload(v, items)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
    assert_same(download(v), items)
    # MISSION_CURRENT (once a second) counts the items.
    cur = v.wait("MISSION_CURRENT", ANSWER_S, lambda c: c.total == len(items))
    assert cur.seq == 0
    # The legacy MISSION_REQUEST is answered with MISSION_ITEM_INT, as PX4 does.
    m = v.mark()
    v.send("mission_request_send", 1, 1, 3, MISSION)
    got = v.wait("MISSION_ITEM_INT", ANSWER_S, lambda i: i.seq == 3, since=m)
    assert (got.x, got.y, got.z) == (items[3]["x"], items[3]["y"], items[3]["z"])
    # An item beyond the list does not exist.
    m = v.mark()
    v.send("mission_request_int_send", 1, 1, 9, MISSION)
    assert v.wait("MISSION_ACK", ANSWER_S, since=m).type == mavlink.MAV_MISSION_INVALID_SEQUENCE

    m = v.mark()
    v.send("mission_clear_all_send", 1, 1, MISSION)
    assert v.wait("MISSION_ACK", ANSWER_S, since=m).type == mavlink.MAV_MISSION_ACCEPTED
    assert download(v) == []


def test_set_current_by_message_and_by_command(vehicle):
    v = vehicle
    lat, lon = home(v)
    assert upload(v, square(lat, lon)).type == mavlink.MAV_MISSION_ACCEPTED
    m = v.mark()
    v.send("mission_set_current_send", 1, 1, 3)
    assert v.wait("MISSION_CURRENT", ANSWER_S, lambda c: c.seq == 3, since=m).total == 5
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == mavlink.MAV_RESULT_ACCEPTED
    v.wait("MISSION_CURRENT", ANSWER_S, lambda c: c.seq == 1, since=m)
    assert [g.current for g in download(v)] == [0, 1, 0, 0, 0]
    # Out of the list: refused, the current item stays.
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 7) == mavlink.MAV_RESULT_DENIED
    assert text_since(v, m, "DO_SET_MISSION_CURRENT") == \
        "DO_SET_MISSION_CURRENT: item 7 not in the mission of 5 items"
    m = v.mark()
    v.send("mission_set_current_send", 1, 1, 5)
    assert text_since(v, m, "MISSION_SET_CURRENT") == "MISSION_SET_CURRENT 5: not in the mission of 5 items"
    assert v.wait("MISSION_CURRENT", ANSWER_S, since=m).seq == 1


def test_an_unanswered_request_is_sent_again(vehicle):
    """PX4 re-sends MISSION_REQUEST_INT every 250 ms (wall clock) while the item does not come."""
    v = vehicle
    lat, lon = home(v)
    items = square(lat, lon)[:2]
    m = v.mark()
    v.send("mission_count_send", 1, 1, len(items), MISSION)
    first = v.wait("MISSION_REQUEST_INT", ANSWER_S, since=m)
    again = v.wait("MISSION_REQUEST_INT", ANSWER_S, since=v.mark())
    assert first.seq == again.seq == 0
    # Then answered: the transfer completes.
    m = v.mark()
    send_item(v, items[0])
    assert v.wait("MISSION_REQUEST_INT", ANSWER_S, lambda r: r.seq == 1, since=m)
    m = v.mark()
    send_item(v, items[1])
    assert v.wait("MISSION_ACK", ANSWER_S, since=m).type == mavlink.MAV_MISSION_ACCEPTED


# Each refusal: the item (number 1 of two), the MAV_MISSION_RESULT and the STATUSTEXT.
REFUSALS = [
    ("unsupported item", dict(command=mavlink.MAV_CMD_NAV_LOITER_UNLIM), mavlink.MAV_MISSION_UNSUPPORTED,
     "mission item 1: command 17 unsupported"),
    ("bad frame", dict(frame=mavlink.MAV_FRAME_LOCAL_NED), mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
     "mission item 1: frame 1 unsupported"),
    ("NaN altitude", dict(z=math.nan), mavlink.MAV_MISSION_INVALID_PARAM7,
     "mission item 1: param7 altitude not finite"),
    ("negative hold", dict(param1=-1.0), mavlink.MAV_MISSION_INVALID_PARAM1,
     "mission item 1: param1 hold time < 0 or not finite"),
    ("latitude out of range", dict(x=910_000_000), mavlink.MAV_MISSION_INVALID_PARAM5_X,
     "mission item 1: param5 latitude beyond +-90 deg"),
]


@pytest.mark.parametrize("name,change,result,text", REFUSALS, ids=[r[0] for r in REFUSALS])
def test_a_refused_item_is_named_and_the_previous_mission_kept(vehicle, name, change, result, text):
    v = vehicle
    lat, lon = home(v)
    before = square(lat, lon)
    assert upload(v, before).type == mavlink.MAV_MISSION_ACCEPTED
    bad = item(1, mavlink.MAV_CMD_NAV_WAYPOINT, lat + north_e7(5.0), lon, 5.0)
    bad.update(change)
    m = v.mark()
    ack = upload(v, [item(0, mavlink.MAV_CMD_NAV_TAKEOFF, z=3.0), bad])
    assert ack.type == result, (ack, v.statustexts()[-3:])
    assert text_since(v, m, "mission item") == text
    assert_same(download(v), before)


def test_a_waypoint_beyond_the_home_distance_limit_is_refused(vehicle):
    v = vehicle
    lat, lon = home(v)
    assert v.param_set("GF_MAX_HOR_DIST", 50.0) == 50.0
    # 49 m north: inside.
    ok = [item(0, mavlink.MAV_CMD_NAV_WAYPOINT, lat + north_e7(49.0), lon, 5.0)]
    assert upload(v, ok).type == mavlink.MAV_MISSION_ACCEPTED
    m = v.mark()
    far = [item(0, mavlink.MAV_CMD_NAV_WAYPOINT, lat + north_e7(80.0), lon, 5.0)]
    assert upload(v, far).type == mavlink.MAV_MISSION_INVALID_PARAM5_X
    assert text_since(v, m, "mission item") == "mission item 0: 80 m from home > 50 m"
    assert_same(download(v), ok)


def test_mission_start_is_refused_without_a_mission_and_while_disarmed(vehicle):
    v = vehicle
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_MISSION_START, 0, 0) == mavlink.MAV_RESULT_DENIED
    assert text_since(v, m, "MISSION_START") == "MISSION_START: no mission uploaded"
    lat, lon = home(v)
    assert upload(v, square(lat, lon)).type == mavlink.MAV_MISSION_ACCEPTED
    m = v.mark()
    assert v.command(mavlink.MAV_CMD_MISSION_START, 0, 0) == mavlink.MAV_RESULT_DENIED
    assert text_since(v, m, "refused") == "refused: not armed"
    assert not v.armed()


def test_fence_and_rally_uploads_keep_their_refusal(vehicle):
    v = vehicle
    m = v.mark()
    v.send("mission_count_send", 1, 1, 2, mavlink.MAV_MISSION_TYPE_FENCE)
    ack = v.wait("MISSION_ACK", ANSWER_S, since=m)
    assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_UNSUPPORTED, mavlink.MAV_MISSION_TYPE_FENCE)
    with pytest.raises(GcsError):
        v.wait("MISSION_REQUEST_INT", 0.5, since=m)
