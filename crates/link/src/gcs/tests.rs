//! Protocol tests without sockets ([`GcsCore`]), then a loopback test of the hub.

use super::core::{CoreConfig, Dest, Disposition, GcsCore, Output};
use super::mode::Px4Mode;
use super::streams::Stream;
use super::types::{Request, Setpoint, Snapshot, VehicleCommand};
use crate::sim::{CommandOutcome, FailureCommand, GeoOrigin, Motors};
use fcs::params::ParamStore;
use mavlink::MavHeader;
use mavlink::dialects::common::*;
use std::net::SocketAddr;

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

fn peer() -> SocketAddr {
    "127.0.0.1:14550".parse().unwrap()
}

fn core(links: usize) -> GcsCore {
    GcsCore::new(
        CoreConfig {
            home: GeoOrigin::PX4_SITL_HOME,
            control_dt_s: 0.001,
        },
        ParamStore::new(),
        links,
    )
}

fn run(c: &mut GcsCore, m: MavMessage) -> (Disposition, Vec<Output>) {
    let mut out = Vec::new();
    let d = c.on_message(0, peer(), &GCS, &m, &mut out);
    (d, out)
}

fn long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn acks(out: &[Output]) -> Vec<(MavCmd, MavResult)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Send(_, MavMessage::COMMAND_ACK(a)) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

/// The STATUSTEXTs in `out`, long ones reassembled from their MAVLink 2 chunks (same non-zero
/// `id`, the last one shorter than 50 bytes) as a ground station does.
fn texts(out: &[Output]) -> Vec<String> {
    let mut whole = Vec::new();
    let mut partial: Option<(u16, String)> = None;
    for o in out {
        let Output::Send(_, MavMessage::STATUSTEXT(t)) = o else {
            continue;
        };
        let bytes: Vec<u8> = t.text.iter().copied().take_while(|b| *b != 0).collect();
        let chunk = String::from_utf8(bytes).unwrap_or_default();
        if t.id == 0 {
            whole.push(chunk);
            continue;
        }
        let (id, mut text) = partial.take().unwrap_or((t.id, String::new()));
        assert_eq!(id, t.id, "chunks of two texts interleaved");
        text.push_str(&chunk);
        if chunk.len() < 50 {
            whole.push(text);
        } else {
            partial = Some((id, text));
        }
    }
    assert!(
        partial.is_none(),
        "a chunked text was not finished: {partial:?}"
    );
    whole
}

fn requests(out: &[Output]) -> Vec<Request> {
    out.iter()
        .filter_map(|o| match o {
            Output::Request(r) => Some(r.clone()),
            _ => None,
        })
        .collect()
}

fn vehicle_commands(out: &[Output]) -> Vec<VehicleCommand> {
    requests(out)
        .into_iter()
        .filter_map(|r| match r {
            Request::Command { command, .. } => Some(command),
            _ => None,
        })
        .collect()
}

const NAN: f32 = f32::NAN;

#[test]
fn vehicle_commands_go_to_the_control_loop_with_their_arguments() {
    let mut c = core(1);
    let cases: [(MavMessage, VehicleCommand); 7] = [
        (
            long(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            VehicleCommand::Arm { force: false },
        ),
        (
            long(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            VehicleCommand::Disarm { force: true },
        ),
        (
            long(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [0.0, 0.0, 0.0, NAN, NAN, NAN, 3.5],
            ),
            VehicleCommand::Takeoff {
                altitude_m: Some(3.5),
            },
        ),
        // MAVSDK sends NaN for PX4 (use MIS_TAKEOFF_ALT).
        (
            long(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [0.0, 0.0, 0.0, NAN, NAN, NAN, NAN],
            ),
            VehicleCommand::Takeoff { altitude_m: None },
        ),
        (
            long(
                MavCmd::MAV_CMD_NAV_LAND,
                [0.0, 0.0, 0.0, NAN, NAN, NAN, NAN],
            ),
            VehicleCommand::Land,
        ),
        // MAVSDK's offboard start(): base mode CUSTOM_MODE_ENABLED, main 6.
        (
            long(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            VehicleCommand::SetMode(Px4Mode::OFFBOARD),
        ),
        (
            long(
                MavCmd::MAV_CMD_INJECT_FAILURE,
                [101.0, 5.0, 2.0, 0.3, 0.0, 0.0, 0.0],
            ),
            VehicleCommand::InjectFailure(FailureCommand::Inject {
                motors: Motors::One(1),
                kind: plant::FaultKind::Partial {
                    fraction: 0.30000001192092896,
                },
                ramp_s: 0.0,
            }),
        ),
    ];
    for (m, expect) in cases {
        let (d, out) = run(&mut c, m.clone());
        assert_eq!(d, Disposition::Handled, "{m:?}");
        assert_eq!(vehicle_commands(&out), vec![expect], "{m:?}");
        assert!(
            acks(&out).is_empty(),
            "the control loop answers, not the link: {out:?}"
        );
    }
}

#[test]
fn the_control_loop_answer_goes_back_to_the_sender_as_command_ack() {
    let mut c = core(2);
    let mut out = Vec::new();
    c.on_message(
        1,
        peer(),
        &GCS,
        &long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        &mut out,
    );
    let Request::Command { ticket, .. } = requests(&out)[0] else {
        panic!()
    };
    let mut out = Vec::new();
    c.on_event(
        &super::types::Event::CommandAck {
            ticket,
            outcome: CommandOutcome::Denied,
        },
        &mut out,
    );
    let Output::Send(Dest::Peer { link: 1, peer: p }, MavMessage::COMMAND_ACK(a)) = &out[0] else {
        panic!("{out:?}")
    };
    assert_eq!(*p, peer());
    assert_eq!(
        (a.command, a.result),
        (
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_DENIED
        )
    );
    assert_eq!((a.target_system, a.target_component), (255, 190));
    // A full request queue answers TEMPORARILY_REJECTED instead of leaving the sender waiting.
    let mut out = Vec::new();
    c.request_dropped(
        &Request::Command {
            ticket,
            command: VehicleCommand::Land,
        },
        &mut out,
    );
    assert_eq!(
        acks(&out),
        vec![(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        )]
    );
}

#[test]
fn bad_parameters_are_denied_with_a_reason_and_unknown_commands_unsupported() {
    let mut c = core(1);
    let denied = [
        long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        long(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -2.0],
        ),
        long(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, f32::INFINITY],
        ),
        long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [0.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 300.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [9999.0, 1000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [30.0, NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [12345.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        long(
            MavCmd::MAV_CMD_INJECT_FAILURE,
            [101.0, 1.0, 7.0, 0.0, 0.0, 0.0, 0.0],
        ),
        long(
            MavCmd::MAV_CMD_INJECT_FAILURE,
            [101.0, 5.0, 1.0, 1.5, 0.0, 0.0, 0.0],
        ),
    ];
    for m in denied {
        let (d, out) = run(&mut c, m.clone());
        assert_eq!(d, Disposition::Refused, "{m:?}");
        let a = acks(&out);
        assert_eq!(a.len(), 1, "{m:?}");
        assert_eq!(a[0].1, MavResult::MAV_RESULT_DENIED, "{m:?}");
        assert_eq!(texts(&out).len(), 1, "a DENIED says why: {m:?}");
        assert!(requests(&out).is_empty());
    }
    for m in [
        long(MavCmd::MAV_CMD_DO_SET_SERVO, [1.0; 7]),
        long(MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION, [0.0; 7]),
        // Failure units other than motors are not simulated.
        long(
            MavCmd::MAV_CMD_INJECT_FAILURE,
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    ] {
        let (_, out) = run(&mut c, m.clone());
        assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_UNSUPPORTED, "{m:?}");
    }
}

#[test]
fn command_int_is_handled_like_command_long() {
    let mut c = core(1);
    let m = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: NAN,
        x: 0,
        y: 0,
        z: 4.0,
        command: MavCmd::MAV_CMD_NAV_TAKEOFF,
        target_system: 1,
        target_component: 0,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        current: 0,
        autocontinue: 0,
    });
    let (_, out) = run(&mut c, m);
    assert_eq!(
        vehicle_commands(&out),
        vec![VehicleCommand::Takeoff {
            altitude_m: Some(4.0)
        }]
    );
}

#[test]
fn frames_for_other_systems_or_components_are_ignored_broadcast_is_accepted() {
    let mut c = core(1);
    let mut m = COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: 1.0,
        ..Default::default()
    };
    for (sys, comp, expect) in [
        (2, 1, false),
        (1, 154, false),
        (0, 0, true),
        (1, 0, true),
        (1, 1, true),
    ] {
        m.target_system = sys;
        m.target_component = comp;
        let (d, out) = run(&mut c, MavMessage::COMMAND_LONG(m.clone()));
        assert_eq!(d == Disposition::Handled, expect, "target {sys}/{comp}");
        assert_eq!(out.is_empty(), !expect, "target {sys}/{comp}: {out:?}");
    }
    // Our own frames echoed back by a router are ignored.
    let mut out = Vec::new();
    let own = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    assert_eq!(
        c.on_message(0, peer(), &own, &MavMessage::COMMAND_LONG(m), &mut out),
        Disposition::Ignored
    );
}

#[test]
fn set_message_interval_changes_only_its_link_and_request_message_answers_after_the_ack() {
    let mut c = core(2);
    let mut out = Vec::new();
    // Link 1 asks for ATTITUDE at 100 Hz and turns DF off.
    for (id, us) in [(30.0, 10_000.0), (251.0, -1.0)] {
        c.on_message(
            1,
            peer(),
            &GCS,
            &long(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [id, us, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            &mut out,
        );
    }
    assert_eq!(
        acks(&out),
        vec![
            (
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                MavResult::MAV_RESULT_ACCEPTED
            );
            2
        ]
    );
    assert_eq!(
        c.scheduler(1).unwrap().interval_us(Stream::Attitude),
        Some(10_000)
    );
    assert_eq!(
        c.scheduler(1).unwrap().interval_us(Stream::FaultEstimate),
        None
    );
    assert_eq!(
        c.scheduler(0).unwrap().interval_us(Stream::Attitude),
        Some(50_000)
    );
    assert_eq!(c.snapshot_period_us(), 10_000);

    // One second of snapshots at 1 kHz: count per link.
    let mut counts = [[0usize; 2]; 2];
    for k in 0..1000u64 {
        let mut out = Vec::new();
        c.on_snapshot(
            &Snapshot {
                time_us: k * 1000,
                ..Snapshot::default()
            },
            &mut out,
        );
        for o in out {
            if let Output::Send(Dest::Link(l), m) = o {
                match m {
                    MavMessage::ATTITUDE(_) => counts[l][0] += 1,
                    MavMessage::NAMED_VALUE_FLOAT(_) => counts[l][1] += 1,
                    _ => {}
                }
            }
        }
    }
    assert_eq!(
        counts[0],
        [20, 200],
        "link 0 at defaults: ATTITUDE 20 Hz, DF1..4 50 Hz"
    );
    assert_eq!(counts[1], [100, 0], "link 1 as asked");

    let (_, out) = run(
        &mut c,
        long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    assert!(matches!(
        out[0],
        Output::Send(_, MavMessage::COMMAND_ACK(_))
    ));
    let Output::Send(_, MavMessage::AUTOPILOT_VERSION(v)) = &out[1] else {
        panic!("{out:?}")
    };
    assert!(
        v.capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2)
    );
    assert!(
        v.capabilities
            .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
    );
    let (_, out) = run(
        &mut c,
        long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
    );
    let Output::Send(_, MavMessage::HOME_POSITION(h)) = &out[1] else {
        panic!("{out:?}")
    };
    assert_eq!((h.latitude, h.longitude), (473_977_420, 85_455_940));
}

#[test]
fn heartbeat_follows_the_snapshot_and_is_sent_at_once_on_a_change() {
    let mut c = core(1);
    let mut out = Vec::new();
    let s = Snapshot {
        time_us: 1,
        ..Snapshot::default()
    };
    c.on_snapshot(&s, &mut out);
    out.clear();
    c.on_snapshot(&Snapshot { time_us: 2, ..s }, &mut out);
    assert!(
        !out.iter()
            .any(|o| matches!(o, Output::Send(Dest::All, MavMessage::HEARTBEAT(_))))
    );
    let armed = Snapshot {
        time_us: 3,
        armed: true,
        mode: Px4Mode::AUTO_TAKEOFF,
        ..s
    };
    c.on_snapshot(&armed, &mut out);
    let hb = out
        .iter()
        .find_map(|o| match o {
            Output::Send(Dest::All, MavMessage::HEARTBEAT(h)) => Some(h.clone()),
            _ => None,
        })
        .expect("a heartbeat on arming");
    assert!(
        hb.base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
    );
    assert!(
        hb.base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    );
    assert_eq!(hb.custom_mode, Px4Mode::AUTO_TAKEOFF.custom_mode());
    assert_eq!(
        (hb.mavtype, hb.autopilot),
        (
            MavType::MAV_TYPE_QUADROTOR,
            MavAutopilot::MAV_AUTOPILOT_GENERIC
        )
    );
}

fn param_set(name: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

fn param_values(out: &[Output]) -> Vec<(String, f32, u16, u16)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Send(_, MavMessage::PARAM_VALUE(p)) => Some((
                p.param_id.to_str().unwrap().to_owned(),
                p.param_value,
                p.param_index,
                p.param_count,
            )),
            _ => None,
        })
        .collect()
}

#[test]
fn param_list_and_read_answer_every_declared_parameter() {
    let mut c = core(1);
    let n = fcs::params::PARAMS.len();
    let (_, out) = run(
        &mut c,
        MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        }),
    );
    let v = param_values(&out);
    assert_eq!(v.len(), n);
    for (i, (name, value, index, count)) in v.iter().enumerate() {
        assert_eq!((usize::from(*index), usize::from(*count)), (i, n));
        assert_eq!(Some(*value), ParamStore::new().get(name));
    }
    assert!(v.iter().any(|p| p.0 == "DOBC_EN" && p.1 == 1.0));
    let by_name = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: "CTL_K1_Y".into(),
    });
    assert_eq!(param_values(&run(&mut c, by_name).1)[0].1, 0.1);
    let by_index = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: 0,
        target_system: 1,
        target_component: 1,
        param_id: "".into(),
    });
    assert_eq!(
        param_values(&run(&mut c, by_index).1)[0].0,
        fcs::params::PARAMS[0].name
    );
    let unknown = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: "NO_SUCH".into(),
    });
    assert!(
        run(&mut c, unknown).1.is_empty(),
        "MAVLink: unknown parameters are not answered"
    );
}

#[test]
fn param_set_applies_persists_and_tells_everyone_and_refusals_send_the_old_value() {
    let mut c = core(2);
    let (d, out) = run(&mut c, param_set("DOBC_A2", 25.0));
    assert_eq!(d, Disposition::Handled);
    let i = fcs::params::index_of("DOBC_A2").unwrap();
    assert_eq!(
        requests(&out),
        vec![Request::Param {
            index: i,
            value: 25.0
        }]
    );
    let text = out
        .iter()
        .find_map(|o| match o {
            Output::PersistParams(t) => Some(t.clone()),
            _ => None,
        })
        .expect("persisted");
    assert_eq!(
        ParamStore::from_text(&text).unwrap().0.get("DOBC_A2"),
        Some(25.0)
    );
    assert!(out.iter().any(|o| matches!(o, Output::Send(Dest::All, MavMessage::PARAM_VALUE(p)) if p.param_value == 25.0)));
    assert_eq!(c.params().get("DOBC_A2"), Some(25.0));

    // Refusals: out of range, not finite, not an option, inconsistent with another
    // parameter, and a gain the loop cannot run (gain·dt > 0.5 at dt = 1 ms means a gain
    // above 500, the declared max; a slower loop below).
    for (name, v) in [
        ("DOBC_A2", 1e6),
        ("DOBC_A2", f32::NAN),
        ("DOBC_EN", 0.5),
        ("FS_TILT_MAX", 0.2),
    ] {
        let (d, out) = run(&mut c, param_set(name, v));
        assert_eq!(d, Disposition::Refused, "{name}={v}");
        assert!(requests(&out).is_empty(), "{name}={v}");
        let pv = param_values(&out);
        assert_eq!(pv.len(), 1);
        assert_eq!(
            Some(pv[0].1),
            c.params().get(name),
            "old value sent back: {name}={v}"
        );
        assert!(texts(&out)[0].contains(name), "{:?}", texts(&out));
    }
    assert_eq!(c.params().get("DOBC_A2"), Some(25.0));

    let mut slow = GcsCore::new(
        CoreConfig {
            home: GeoOrigin::PX4_SITL_HOME,
            control_dt_s: 0.02,
        },
        ParamStore::new(),
        1,
    );
    // One bound, dobc::MAX_GAIN_DT = 0.5, for the observer and the law's gains alike.
    for (name, v) in [("DOBC_A1", 30.0), ("CTL_K1_R", 30.0), ("CTL_K2_H", 30.0)] {
        let (d, out) = run(&mut slow, param_set(name, v));
        assert_eq!(d, Disposition::Refused, "{name}·dt = {} > 0.5", v * 0.02);
        assert!(
            texts(&out)[0].contains("every gain × loop period must be ≤ 0.5"),
            "{:?}",
            texts(&out)
        );
    }
    assert_eq!(slow.params().get("DOBC_A1"), Some(10.0));
    let (d, _) = run(&mut slow, param_set("DOBC_A1", 20.0));
    assert_ne!(d, Disposition::Refused, "a·dt = 0.4 is within the bound");
    assert_eq!(slow.params().get("DOBC_A1"), Some(20.0));
}

fn attitude(q: [f32; 4], mask: AttitudeTargetTypemask) -> MavMessage {
    MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        time_boot_ms: 0,
        q,
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust: 0.5,
        target_system: 1,
        target_component: 1,
        type_mask: mask,
        thrust_body: [0.0; 3],
    })
}

#[test]
fn attitude_setpoints_become_euler_references_and_non_finite_ones_are_refused_with_a_text() {
    let mut c = core(1);
    let q = nalgebra::UnitQuaternion::from_euler_angles(0.1, -0.05, 0.2);
    let qf = [q.w as f32, q.i as f32, q.j as f32, q.k as f32];
    let (_, out) = run(&mut c, attitude(qf, AttitudeTargetTypemask::empty()));
    let Request::Setpoint {
        setpoint:
            Setpoint::Attitude {
                roll_rad,
                pitch_rad,
                yaw_rad,
                thrust,
                ..
            },
        ..
    } = requests(&out)[0]
    else {
        panic!("{out:?}")
    };
    assert!(
        (roll_rad - 0.1).abs() < 1e-6
            && (pitch_rad + 0.05).abs() < 1e-6
            && (yaw_rad - 0.2).abs() < 1e-6
    );
    assert_eq!(thrust, Some(0.5));

    let bad = attitude([f32::NAN, 0.0, 0.0, 0.0], AttitudeTargetTypemask::empty());
    let (d, out) = run(&mut c, bad.clone());
    assert_eq!(d, Disposition::Refused);
    assert!(requests(&out).is_empty());
    // 53 bytes: sent as two MAVLink 2 chunks, whole once joined (it used to end "…is not fin").
    assert_eq!(
        texts(&out),
        ["SET_ATTITUDE_TARGET refused: q[0] = NaN is not finite"]
    );
    // A flood of bad setpoints is not a flood of texts: the next within 1 s is silent.
    let (_, out) = run(&mut c, bad);
    assert!(texts(&out).is_empty());
    let (d, _) = run(
        &mut c,
        attitude([0.5, 0.0, 0.0, 0.0], AttitudeTargetTypemask::empty()),
    );
    assert_eq!(
        d,
        Disposition::Refused,
        "a quaternion of norm 0.5 is not an attitude"
    );
}

#[test]
fn position_setpoints_give_altitude_and_yaw_in_local_ned_only() {
    let mut c = core(1);
    let mut d = SET_POSITION_TARGET_LOCAL_NED_DATA {
        z: -3.0,
        yaw: 0.5,
        type_mask: PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    };
    let (_, out) = run(&mut c, MavMessage::SET_POSITION_TARGET_LOCAL_NED(d.clone()));
    assert_eq!(
        requests(&out)[0],
        Request::Setpoint {
            origin: super::types::Origin {
                link: 0,
                peer: peer(),
                system_id: 255,
                component_id: 190
            },
            setpoint: Setpoint::Position {
                altitude_m: Some(3.0),
                climb_rate_m_s: None,
                yaw_rad: Some(0.5),
                yaw_rate_rad_s: None
            },
        }
    );
    d.z = f32::INFINITY;
    assert_eq!(
        run(&mut c, MavMessage::SET_POSITION_TARGET_LOCAL_NED(d.clone())).0,
        Disposition::Refused
    );
    d.z = -3.0;
    d.coordinate_frame = MavFrame::MAV_FRAME_BODY_FRD;
    assert_eq!(
        run(&mut c, MavMessage::SET_POSITION_TARGET_LOCAL_NED(d)).0,
        Disposition::Refused
    );
}

/// What MAVSDK 4 sends (src/mavsdk/plugins/offboard/offboard_impl.cpp): `set_velocity_ned`
/// in `MAV_FRAME_LOCAL_NED` ignoring position, acceleration and yaw rate; `set_velocity_body`
/// in `MAV_FRAME_BODY_NED` ignoring position, acceleration and yaw; `set_position_velocity_ned`
/// ignoring acceleration and yaw rate.
fn mavsdk_mask(ignore: &[PositionTargetTypemask]) -> PositionTargetTypemask {
    ignore
        .iter()
        .fold(PositionTargetTypemask::empty(), |m, b| m | *b)
}

#[test]
fn velocity_setpoints_give_climb_and_yaw_rates_by_type_mask_and_frame() {
    use super::core::decode_position_setpoint as decode;
    use PositionTargetTypemask as M;
    let pos = [
        M::POSITION_TARGET_TYPEMASK_X_IGNORE,
        M::POSITION_TARGET_TYPEMASK_Y_IGNORE,
        M::POSITION_TARGET_TYPEMASK_Z_IGNORE,
    ];
    let acc = [
        M::POSITION_TARGET_TYPEMASK_AX_IGNORE,
        M::POSITION_TARGET_TYPEMASK_AY_IGNORE,
        M::POSITION_TARGET_TYPEMASK_AZ_IGNORE,
    ];
    let with = |extra: M| mavsdk_mask(&pos) | mavsdk_mask(&acc) | extra;
    let sp = |frame, type_mask, z, vz, yaw, yaw_rate| SET_POSITION_TARGET_LOCAL_NED_DATA {
        z,
        vx: 3.0, // not controlled: ignored
        vz,
        afx: 9.0,
        yaw,
        yaw_rate,
        type_mask,
        target_system: 1,
        target_component: 1,
        coordinate_frame: frame,
        ..Default::default()
    };
    let position = |altitude_m, climb_rate_m_s, yaw_rad, yaw_rate_rad_s| Setpoint::Position {
        altitude_m,
        climb_rate_m_s,
        yaw_rad,
        yaw_rate_rad_s,
    };
    let ned = MavFrame::MAV_FRAME_LOCAL_NED;
    #[allow(deprecated)] // what MAVSDK sends
    let (body, body_offset) = (
        MavFrame::MAV_FRAME_BODY_NED,
        MavFrame::MAV_FRAME_BODY_OFFSET_NED,
    );
    // set_velocity_ned(0, 0, -1, 28.6°): climb at 1 m/s, yaw 0.5 rad.
    let velocity_ned = with(M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE);
    assert_eq!(
        decode(&sp(ned, velocity_ned, 0.0, -1.0, 0.5, 0.0)),
        Ok(position(None, Some(1.0), Some(0.5), None))
    );
    // set_velocity_body(0, 0, 0.5, 7.16°/s): descend at 0.5 m/s, turn at 0.125 rad/s; the
    // same in BODY_OFFSET_NED (values exact in f32).
    let velocity_body = with(M::POSITION_TARGET_TYPEMASK_YAW_IGNORE);
    for frame in [body, body_offset] {
        assert_eq!(
            decode(&sp(frame, velocity_body, 0.0, 0.5, 0.0, 0.125)),
            Ok(position(None, Some(-0.5), None, Some(0.125))),
            "{frame:?}"
        );
    }
    // set_position_velocity_ned: z wins (vz is PX4's feed-forward); yaw wins over yaw rate.
    let pos_vel = mavsdk_mask(&acc) | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
    assert_eq!(
        decode(&sp(ned, pos_vel, -4.0, -1.0, 0.25, 0.0)),
        Ok(position(Some(4.0), None, Some(0.25), None))
    );
    assert_eq!(
        decode(&sp(ned, mavsdk_mask(&acc), -4.0, -1.0, 0.25, 0.375)),
        Ok(position(Some(4.0), None, Some(0.25), None))
    );
    // Everything masked: nothing to follow (the stream stays alive).
    let all = with(
        M::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | M::POSITION_TARGET_TYPEMASK_YAW_IGNORE
            | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
    );
    assert_eq!(
        decode(&sp(ned, all, f32::NAN, f32::NAN, f32::NAN, f32::NAN)),
        Ok(position(None, None, None, None)),
        "masked fields are not read, even non-finite"
    );
    // Refused: non-finite fields that are used, a position in a body frame, other frames.
    for (d, why) in [
        (sp(ned, velocity_ned, 0.0, f32::NAN, 0.0, 0.0), "vz is NaN"),
        (
            sp(body, velocity_body, 0.0, 0.0, 0.0, f32::INFINITY),
            "yaw_rate is inf",
        ),
        (
            sp(body, mavsdk_mask(&acc), -3.0, 0.0, 0.0, 0.0),
            "z in a body frame",
        ),
        (
            sp(
                MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
                velocity_ned,
                0.0,
                -1.0,
                0.0,
                0.0,
            ),
            "frame 7 unsupported",
        ),
        (
            sp(
                MavFrame::MAV_FRAME_BODY_FRD,
                velocity_body,
                0.0,
                -1.0,
                0.0,
                0.0,
            ),
            "frame 12 unsupported",
        ),
    ] {
        assert_eq!(decode(&d), Err(why.to_owned()));
    }
    // On the wire: the refusal is a STATUSTEXT that fits its 50 bytes.
    let mut c = core(1);
    let (disposition, out) = run(
        &mut c,
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp(ned, velocity_ned, 0.0, f32::NAN, 0.0, 0.0)),
    );
    assert_eq!(disposition, Disposition::Refused);
    assert!(requests(&out).is_empty());
    assert_eq!(texts(&out), vec!["SET_POSITION_TARGET refused: vz is NaN"]);
}

#[test]
fn timesync_requests_are_answered_on_the_autopilot_clock() {
    let mut c = core(1);
    let mut out = Vec::new();
    c.on_snapshot(
        &Snapshot {
            time_us: 2_500_000,
            ..Snapshot::default()
        },
        &mut out,
    );
    let (_, out) = run(
        &mut c,
        MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            target_system: 0,
            target_component: 0,
        }),
    );
    let Output::Send(Dest::Peer { .. }, MavMessage::TIMESYNC(t)) = &out[0] else {
        panic!("{out:?}")
    };
    assert_eq!((t.tc1, t.ts1), (2_500_000_000, 42));
    let (_, out) = run(
        &mut c,
        MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 7,
            ts1: 42,
            target_system: 0,
            target_component: 0,
        }),
    );
    assert!(out.is_empty(), "answers to others are not answered");
}

fn mission_acks(out: &[Output]) -> Vec<(MavMissionResult, MavMissionType)> {
    out.iter()
        .filter_map(|o| match o {
            Output::Send(Dest::Peer { .. }, MavMessage::MISSION_ACK(a)) => {
                assert_eq!((a.target_system, a.target_component), (255, 190));
                Some((a.mavtype, a.mission_type))
            }
            _ => None,
        })
        .collect()
}

#[test]
#[allow(deprecated)] // checks that the deprecated MISSION_REQUEST is not sent either
fn the_mission_protocol_answers_empty_lists_and_refuses_fence_uploads_with_a_reason() {
    // QGroundControl downloads the mission, fence and rally lists on connect; an autopilot that
    // stays silent gets retries and a "mission transfer failed" error. We store none: each
    // list is empty, clearing is accepted, an upload is refused before any item is requested.
    let mut c = core(1);
    for mission_type in [
        MavMissionType::MAV_MISSION_TYPE_MISSION,
        MavMissionType::MAV_MISSION_TYPE_FENCE,
        MavMissionType::MAV_MISSION_TYPE_RALLY,
    ] {
        let (d, out) = run(
            &mut c,
            MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                mission_type,
            }),
        );
        assert_eq!(d, Disposition::Handled);
        let [Output::Send(Dest::Peer { .. }, MavMessage::MISSION_COUNT(n))] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert_eq!((n.count, n.mission_type), (0, mission_type));
        assert_eq!((n.target_system, n.target_component), (255, 190));

        let (d, out) = run(
            &mut c,
            MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
                target_system: 1,
                target_component: 1,
                mission_type,
            }),
        );
        assert_eq!(d, Disposition::Handled);
        assert_eq!(
            mission_acks(&out),
            [(MavMissionResult::MAV_MISSION_ACCEPTED, mission_type)]
        );
    }

    // Fence and rally points have no storage (missions do: gcs::mission's tests).
    let upload = |count| {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            opaque_id: 0,
        })
    };
    let (d, out) = run(&mut c, upload(3));
    assert_eq!(d, Disposition::Refused);
    assert_eq!(
        mission_acks(&out),
        [(
            MavMissionResult::MAV_MISSION_UNSUPPORTED,
            MavMissionType::MAV_MISSION_TYPE_FENCE
        )]
    );
    assert_eq!(texts(&out), ["mission upload refused: no mission storage"]);
    assert!(
        !out.iter().any(|o| matches!(
            o,
            Output::Send(
                _,
                MavMessage::MISSION_REQUEST_INT(_) | MavMessage::MISSION_REQUEST(_)
            )
        )),
        "no item may be requested for a refused upload: {out:?}"
    );
    // An empty upload is how some tools clear: accepted.
    let (d, out) = run(&mut c, upload(0));
    assert_eq!(d, Disposition::Handled);
    assert_eq!(
        mission_acks(&out)[0].0,
        MavMissionResult::MAV_MISSION_ACCEPTED
    );

    // An item of the empty list does not exist.
    let (d, out) = run(
        &mut c,
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: 0,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }),
    );
    assert_eq!(d, Disposition::Refused);
    assert_eq!(
        mission_acks(&out)[0].0,
        MavMissionResult::MAV_MISSION_INVALID_SEQUENCE
    );
    // The same for the deprecated MISSION_REQUEST, with its mission type echoed.
    let (d, out) = run(
        &mut c,
        MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
            seq: 0,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        }),
    );
    assert_eq!(d, Disposition::Refused);
    assert_eq!(
        mission_acks(&out),
        [(
            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
            MavMissionType::MAV_MISSION_TYPE_FENCE
        )]
    );
}

/// A `FILE_TRANSFER_PROTOCOL` request: header fields, then `data`.
fn ftp_request(seq: u16, session: u8, opcode: u8, offset: u32, data: &[u8]) -> MavMessage {
    let mut payload = [0u8; 251];
    payload[0..2].copy_from_slice(&seq.to_le_bytes());
    payload[2] = session;
    payload[3] = opcode;
    payload[4] = u8::try_from(data.len()).unwrap();
    payload[8..12].copy_from_slice(&offset.to_le_bytes());
    payload[12..12 + data.len()].copy_from_slice(data);
    MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: 1,
        target_component: 1,
        payload,
    })
}

/// The one FTP answer in `out`: (destination, target system, target component, payload).
fn ftp_answer(out: &[Output]) -> (Dest, u8, u8, [u8; 251]) {
    let answers: Vec<_> = out
        .iter()
        .filter_map(|o| match o {
            Output::Send(dest, MavMessage::FILE_TRANSFER_PROTOCOL(f)) => {
                Some((*dest, f.target_system, f.target_component, f.payload))
            }
            _ => None,
        })
        .collect();
    assert_eq!(answers.len(), 1, "{out:?}");
    assert_eq!(out.len(), 1, "nothing but the answer: {out:?}");
    answers[0]
}

#[test]
fn ftp_requests_get_a_nak_at_once_so_tools_fall_back() {
    const ACK: u8 = 128;
    const NAK: u8 = 129;
    let mut c = core(1);

    // MAVProxy's first request on connect: OpenFileRO of the parameter file (session 0, its
    // sequence number running).
    let (d, out) = run(&mut c, ftp_request(41, 0, 4, 0, b"@PARAM/param.pck"));
    assert_eq!(d, Disposition::Refused);
    let (dest, sys, comp, p) = ftp_answer(&out);
    assert_eq!(
        dest,
        Dest::Peer {
            link: 0,
            peer: peer()
        }
    );
    assert_eq!((sys, comp), (255, 190), "addressed to the sender");
    assert_eq!(u16::from_le_bytes([p[0], p[1]]), 42, "seq_number + 1");
    assert_eq!(p[2], 0, "session");
    assert_eq!(p[3], NAK);
    assert_eq!(p[4], 1, "size: the error code alone");
    assert_eq!(p[5], 4, "req_opcode = OpenFileRO");
    assert_eq!(p[12], MavFtpErr::MAV_FTP_ERR_FILENOTFOUND as u8);
    assert!(p[13..].iter().all(|&b| b == 0), "no data beyond the code");

    // Every opcode, by what a server without files answers (and seq 0xFFFF wraps to 0).
    for (opcode, want) in [
        (0u8, None),                                       // None: always ACKed
        (1, Some(MavFtpErr::MAV_FTP_ERR_INVALIDSESSION)),  // TerminateSession
        (2, None),                                         // ResetSessions: nothing to reset
        (3, Some(MavFtpErr::MAV_FTP_ERR_EOF)),             // ListDirectory: no entries
        (5, Some(MavFtpErr::MAV_FTP_ERR_INVALIDSESSION)),  // ReadFile
        (6, Some(MavFtpErr::MAV_FTP_ERR_UNKNOWNCOMMAND)),  // CreateFile
        (7, Some(MavFtpErr::MAV_FTP_ERR_INVALIDSESSION)),  // WriteFile
        (14, Some(MavFtpErr::MAV_FTP_ERR_FILENOTFOUND)),   // CalcFileCRC32
        (15, Some(MavFtpErr::MAV_FTP_ERR_INVALIDSESSION)), // BurstReadFile
        (16, Some(MavFtpErr::MAV_FTP_ERR_UNKNOWNCOMMAND)), // ListDirectoryWithTime
        (99, Some(MavFtpErr::MAV_FTP_ERR_UNKNOWNCOMMAND)), // undefined
    ] {
        let (d, out) = run(&mut c, ftp_request(u16::MAX, 3, opcode, 77, b"/"));
        let (_, _, _, p) = ftp_answer(&out);
        assert_eq!(u16::from_le_bytes([p[0], p[1]]), 0, "opcode {opcode}");
        assert_eq!(
            (p[2], p[5]),
            (3, opcode),
            "opcode {opcode}: session, req_opcode"
        );
        assert_eq!(
            u32::from_le_bytes([p[8], p[9], p[10], p[11]]),
            77,
            "offset kept"
        );
        match want {
            None => {
                assert_eq!(
                    (d, p[3], p[4]),
                    (Disposition::Handled, ACK, 0),
                    "opcode {opcode}"
                );
            }
            Some(e) => {
                assert_eq!(d, Disposition::Refused, "opcode {opcode}");
                assert_eq!((p[3], p[4], p[12]), (NAK, 1, e as u8), "opcode {opcode}");
            }
        }
    }

    // Another server's ACK or NAK is not a request: not answered (no loop between servers).
    for opcode in [ACK, NAK] {
        let (d, out) = run(&mut c, ftp_request(5, 0, opcode, 0, &[1]));
        assert_eq!(d, Disposition::Ignored);
        assert!(out.is_empty(), "{out:?}");
    }
    // For another system: not ours.
    let mut other = ftp_request(5, 0, 4, 0, b"x");
    if let MavMessage::FILE_TRANSFER_PROTOCOL(f) = &mut other {
        f.target_system = 2;
    }
    assert_eq!(run(&mut c, other).0, Disposition::NotForUs);

    // A declared size beyond the 239 data bytes: InvalidDataSize.
    let mut big = ftp_request(9, 0, 4, 0, b"x");
    if let MavMessage::FILE_TRANSFER_PROTOCOL(f) = &mut big {
        f.payload[4] = 255;
    }
    let (d, out) = run(&mut c, big);
    let (_, _, _, p) = ftp_answer(&out);
    assert_eq!(d, Disposition::Refused);
    assert_eq!(
        (p[3], p[12]),
        (NAK, MavFtpErr::MAV_FTP_ERR_INVALIDDATASIZE as u8)
    );

    // Truncated payloads (MAVLink 2 drops trailing zeros; a sender may cut the header short)
    // and garbage: each decodes (zero-filled) and is answered or ignored, never a panic.
    let full = {
        let MavMessage::FILE_TRANSFER_PROTOCOL(f) = ftp_request(7, 1, 4, 0, b"@PARAM/param.pck")
        else {
            unreachable!()
        };
        let mut v = vec![f.target_network, f.target_system, f.target_component];
        v.extend_from_slice(&f.payload);
        v
    };
    for len in 0..=full.len() {
        let m =
            <MavMessage as mavlink::Message>::parse(mavlink::MavlinkVersion::V2, 110, &full[..len])
                .expect("MAVLink 2 zero-fills a short payload");
        let (d, out) = run(&mut c, m);
        let (_, _, _, p) = ftp_answer(&out);
        // The opcode is payload byte 3 (frame byte 6): cut before it, the request reads as
        // opcode None (ACKed); from there on it is the OpenFileRO, refused.
        if len <= 6 {
            assert_eq!(
                (d, p[3], p[5]),
                (Disposition::Handled, ACK, 0),
                "{len} bytes"
            );
        } else {
            assert_eq!(
                (d, p[3], p[5]),
                (Disposition::Refused, NAK, 4),
                "{len} bytes"
            );
        }
    }
    let mut x: u32 = 0x1234_5678;
    for _ in 0..2000 {
        let mut payload = [0u8; 251];
        for b in &mut payload {
            // xorshift32: deterministic garbage
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            *b = x as u8;
        }
        let m = MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
            target_network: payload[0],
            target_system: 1,
            target_component: payload[1] & 1,
            payload,
        });
        let (d, out) = run(&mut c, m);
        let op = payload[3];
        if op == ACK || op == NAK {
            assert_eq!(d, Disposition::Ignored);
        } else {
            let (_, _, _, p) = ftp_answer(&out);
            assert_eq!(p[5], op);
        }
    }
}

mod loopback {
    use super::super::hub::{Gcs, GcsConfig};
    use super::super::types::{Request, Snapshot, VehicleCommand};
    use crate::endpoint::Endpoint;
    use crate::frame::{Encoder, Parsed, parse_frame};
    use crate::sim::{CommandOutcome, GeoOrigin};
    use fcs::params::ParamStore;
    use mavlink::dialects::common::*;
    use std::net::UdpSocket;
    use std::time::{Duration, Instant};

    fn recv_until(
        s: &UdpSocket,
        deadline: Duration,
        mut want: impl FnMut(&MavMessage) -> bool,
    ) -> bool {
        let end = Instant::now() + deadline;
        let mut buf = [0u8; 2048];
        s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        while Instant::now() < end {
            if let Ok(n) = s.recv(&mut buf) {
                let mut at = 0;
                while at < n {
                    let (used, p) = parse_frame(&buf[at..n]);
                    if let Parsed::Frame(f) = p
                        && want(&f.message)
                    {
                        return true;
                    }
                    if used == 0 {
                        break;
                    }
                    at += used;
                }
            }
        }
        false
    }

    #[test]
    fn udpin_serves_every_peer_commands_round_trip_and_the_tlog_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let params_path = dir.path().join("params.txt");
        let (gcs, mut port) = Gcs::start(GcsConfig {
            links: vec![Endpoint::parse("udpin:127.0.0.1:0").unwrap()],
            home: GeoOrigin::PX4_SITL_HOME,
            control_dt_s: 0.001,
            params: ParamStore::new(),
            params_path: Some(params_path.clone()),
            tlog_dir: Some(dir.path().to_path_buf()),
            peer_timeout: Duration::from_secs(30),
            signing: None,
            mission: None,
        })
        .unwrap();
        let addr = gcs.local_addrs()[0];
        let a = UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut enc = Encoder::new(255, 190);
        let mut frame = |m: &MavMessage| {
            let mut v = Vec::new();
            enc.encode(m, &mut v);
            v
        };
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            ..Default::default()
        });
        a.send_to(&frame(&hb), addr).unwrap();
        b.send_to(&frame(&hb), addr).unwrap();
        // The control loop: publish snapshots at 1 kHz of "autopilot time" for a while and
        // answer the arm command.
        let arm = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        std::thread::sleep(Duration::from_millis(50));
        b.send_to(&frame(&arm), addr).unwrap();
        b.send_to(
            &frame(&MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value: 0.0,
                target_system: 1,
                target_component: 1,
                param_id: "DOBC_EN".into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            })),
            addr,
        )
        .unwrap();
        let control = std::thread::spawn(move || {
            let mut got = Vec::new();
            for k in 0..400u64 {
                while let Some(r) = port.try_recv() {
                    if let Request::Command {
                        ticket,
                        command: VehicleCommand::Arm { .. },
                    } = r
                    {
                        port.ack(ticket, CommandOutcome::Accepted);
                    }
                    got.push(r);
                }
                let t = k * 1000;
                if port.snapshot_due(t) {
                    port.publish(Snapshot {
                        time_us: t,
                        ..Snapshot::default()
                    });
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            got
        });
        let sees_attitude = |s: &UdpSocket| {
            recv_until(s, Duration::from_secs(3), |m| {
                matches!(m, MavMessage::ATTITUDE(_))
            })
        };
        assert!(
            recv_until(
                &b,
                Duration::from_secs(3),
                |m| matches!(m, MavMessage::COMMAND_ACK(k)
                if k.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && k.result == MavResult::MAV_RESULT_ACCEPTED)
            ),
            "the arm command is answered by the control loop"
        );
        assert!(sees_attitude(&a), "peer a gets telemetry");
        assert!(sees_attitude(&b), "peer b gets telemetry too");
        let got = control.join().unwrap();
        assert!(got.iter().any(|r| matches!(
            r,
            Request::Command {
                command: VehicleCommand::Arm { force: false },
                ..
            }
        )));
        let en = fcs::params::index_of("DOBC_EN").unwrap();
        assert!(got.contains(&Request::Param {
            index: en,
            value: 0.0
        }));
        let tlogs = gcs.tlogs().to_vec();
        gcs.stop();
        let (saved, _) = super::super::persist::load_params(&params_path).unwrap();
        assert_eq!(saved.get("DOBC_EN"), Some(0.0), "the change is persisted");
        // The tlog: 8-byte big-endian µs timestamp then a frame, record after record, and it
        // holds what was sent and what was received.
        let bytes = std::fs::read(&tlogs[0]).unwrap();
        let (mut at, mut n, mut sent_att, mut got_hb) = (0, 0, false, false);
        let t0 = u64::from_be_bytes(bytes[0..8].try_into().unwrap());
        assert!(t0 > 1_600_000_000_000_000, "Unix µs: {t0}");
        while at < bytes.len() {
            at += 8;
            let (used, p) = parse_frame(&bytes[at..]);
            let Parsed::Frame(f) = p else {
                panic!("record {n} at byte {at}: {p:?}")
            };
            sent_att |= matches!(f.message, MavMessage::ATTITUDE(_));
            got_hb |=
                matches!(f.message, MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS);
            at += used;
            n += 1;
        }
        assert!(sent_att && got_hb && n > 20, "{n} records");
    }
}

#[test]
#[allow(deprecated)] // SET_MODE is deprecated, and still sent by older tools
fn the_set_mode_message_is_handled_as_do_set_mode() {
    let mut c = core(1);
    let m = MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: Px4Mode::AUTO_LAND.custom_mode(),
        target_system: 1,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    });
    let (_, out) = run(&mut c, m);
    assert_eq!(
        vehicle_commands(&out),
        vec![VehicleCommand::SetMode(Px4Mode::AUTO_LAND)]
    );
    let Request::Command { ticket, .. } = requests(&out)[0] else {
        panic!()
    };
    assert_eq!(ticket.command_id(), MavCmd::MAV_CMD_DO_SET_MODE as u16);
}

/// A COMMAND_LONG frame with a raw command id (possibly one the dialect does not know).
fn raw_command_long(command: u16, target_system: u8, target_component: u8) -> Vec<u8> {
    // Build a known command, then patch the id and fix the checksum.
    let m = long(MavCmd::MAV_CMD_DO_SET_SERVO, [1.0; 7]);
    let mut bytes = Vec::new();
    crate::frame::Encoder::new(255, 190).encode(&m, &mut bytes);
    let len = usize::from(bytes[1]);
    bytes[10 + 28..10 + 30].copy_from_slice(&command.to_le_bytes());
    bytes[10 + 30] = target_system;
    bytes[10 + 31] = target_component;
    let crc = mavlink::calculate_crc(
        &bytes[1..10 + len],
        <MavMessage as mavlink::Message>::extra_crc(76),
    );
    bytes[10 + len..10 + len + 2].copy_from_slice(&crc.to_le_bytes());
    bytes
}

#[test]
fn a_command_id_the_dialect_does_not_know_is_answered_unsupported_by_number() {
    use crate::frame::{DropReason, Parsed, parse_frame};
    let mut c = core(1);
    let frame = raw_command_long(42_999, 1, 1);
    assert!(
        matches!(parse_frame(&frame).1, Parsed::Dropped(DropReason::Decode)),
        "not decodable"
    );
    let mut out = Vec::new();
    assert!(c.on_undecodable(0, peer(), &frame, &mut out));
    let [Output::SendRawAck(Dest::Peer { .. }, ack)] = out.as_slice() else {
        panic!("{out:?}")
    };
    assert_eq!(
        (ack.command, ack.result),
        (42_999, MavResult::MAV_RESULT_UNSUPPORTED)
    );
    // The answer is a valid COMMAND_ACK frame carrying that number (pymavlink reads it so).
    let bytes = ack.encode(7);
    let (used, parsed) = parse_frame(&bytes);
    assert_eq!(used, bytes.len());
    // Our dialect cannot name 42999 either, so it does not decode here; check the fields.
    assert!(
        matches!(parsed, Parsed::Dropped(DropReason::Decode)),
        "{parsed:?}"
    );
    assert_eq!(u16::from_le_bytes([bytes[10], bytes[11]]), 42_999);
    assert_eq!(bytes[12], MavResult::MAV_RESULT_UNSUPPORTED as u8);
    assert_eq!(
        (bytes[4], bytes[5], bytes[6]),
        (7, 1, 1),
        "sequence, system, component"
    );
    // For another system: not answered.
    let mut out = Vec::new();
    assert!(!c.on_undecodable(0, peer(), &raw_command_long(42_999, 5, 1), &mut out));
    assert!(out.is_empty());
    // A known command id patched into the frame decodes normally; the raw path is only for
    // frames that do not decode.
    assert!(matches!(
        parse_frame(&raw_command_long(400, 1, 1)).1,
        Parsed::Frame(_)
    ));
}

#[test]
fn horizontal_setpoints_take_x_y_or_vx_vy_by_type_mask_and_refuse_half_pairs() {
    use super::core::decode_horizontal_setpoint as decode;
    use PositionTargetTypemask as M;
    let sp = |mask: M, frame: MavFrame, x: f32, y: f32, vx: f32, vy: f32| {
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            x,
            y,
            vx,
            vy,
            type_mask: mask,
            coordinate_frame: frame,
            ..Default::default()
        }
    };
    let ned = MavFrame::MAV_FRAME_LOCAL_NED;
    let ignore_v = M::POSITION_TARGET_TYPEMASK_VX_IGNORE
        | M::POSITION_TARGET_TYPEMASK_VY_IGNORE
        | M::POSITION_TARGET_TYPEMASK_VZ_IGNORE;
    let ignore_p = M::POSITION_TARGET_TYPEMASK_X_IGNORE
        | M::POSITION_TARGET_TYPEMASK_Y_IGNORE
        | M::POSITION_TARGET_TYPEMASK_Z_IGNORE;
    // set_position_ned north/east.
    assert_eq!(
        decode(&sp(ignore_v, ned, 2.0, 6.0, 9.0, 9.0)),
        Ok(Some(Setpoint::Horizontal {
            pos_ne_m: Some([2.0, 6.0]),
            vel_m_s: None,
            body_frame: false
        }))
    );
    // set_velocity_ned vx/vy.
    assert_eq!(
        decode(&sp(ignore_p, ned, 9.0, 9.0, 0.5, -1.0)),
        Ok(Some(Setpoint::Horizontal {
            pos_ne_m: None,
            vel_m_s: Some([0.5, -1.0]),
            body_frame: false
        }))
    );
    // Everything horizontal masked: no horizontal part (altitude-only setpoints as before).
    assert_eq!(
        decode(&sp(ignore_p | ignore_v, ned, 0.0, 0.0, 0.0, 0.0)),
        Ok(None)
    );
    // Refusals name the field.
    assert_eq!(
        decode(&sp(ignore_v, ned, f32::NAN, 1.0, 0.0, 0.0)),
        Err("x is NaN".into())
    );
    assert_eq!(
        decode(&sp(
            ignore_v | M::POSITION_TARGET_TYPEMASK_Y_IGNORE,
            ned,
            1.0,
            0.0,
            0.0,
            0.0
        )),
        Err("x and y must be given together".into())
    );
    #[allow(deprecated)]
    let body = MavFrame::MAV_FRAME_BODY_NED;
    assert_eq!(
        decode(&sp(ignore_v, body, 1.0, 1.0, 0.0, 0.0)),
        Err("x, y in a body frame".into())
    );
    // A refused horizontal part refuses the whole message: no request at all.
    let mut c = core(1);
    let mut d = sp(ignore_v, ned, f32::NAN, 1.0, 0.0, 0.0);
    d.target_system = 1;
    d.target_component = 1;
    let (disp, out) = run(&mut c, MavMessage::SET_POSITION_TARGET_LOCAL_NED(d));
    assert_eq!(disp, Disposition::Refused);
    assert!(requests(&out).is_empty());
}

#[test]
fn reposition_and_return_to_launch_are_decoded_around_home_and_bad_fields_named() {
    let mut c = core(1);
    let home = crate::sim::GeoOrigin::PX4_SITL_HOME;
    // COMMAND_INT, MAV_FRAME_GLOBAL, 10 m north of home (degE7 exact), 4 m above it (AMSL).
    let north_e7 = (10.0f64 / 6_371_000.0).to_degrees() * 1e7;
    let x = home.lat_e7 + north_e7.round() as i32;
    let m = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: -1.0,
        param2: 1.0,
        param3: 0.0,
        param4: NAN,
        x,
        y: home.lon_e7,
        z: 492.0,
        command: MavCmd::MAV_CMD_DO_REPOSITION,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        current: 0,
        autocontinue: 0,
    });
    let (_, out) = run(&mut c, m);
    let [
        VehicleCommand::Reposition {
            pos_ne_m: Some(p),
            alt_m: Some(h),
            yaw_rad: None,
            speed_m_s: None,
            change_mode: true,
        },
    ] = vehicle_commands(&out)[..]
    else {
        panic!("{out:?}")
    };
    // degE7 resolution is 1.1 cm in latitude.
    assert!((p[0] - 10.0).abs() < 0.011 && p[1].abs() < 1e-9, "{p:?}");
    assert!((h - 4.0).abs() < 1e-9);
    // NaN latitude and longitude keep the point, NaN altitude keeps the altitude.
    let (_, out) = run(
        &mut c,
        long(
            MavCmd::MAV_CMD_DO_REPOSITION,
            [-1.0, 1.0, 0.0, NAN, NAN, NAN, NAN],
        ),
    );
    assert_eq!(
        vehicle_commands(&out),
        vec![VehicleCommand::Reposition {
            pos_ne_m: None,
            alt_m: None,
            yaw_rad: None,
            speed_m_s: None,
            change_mode: true
        }]
    );
    let (_, out) = run(&mut c, long(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7]));
    assert_eq!(vehicle_commands(&out), vec![VehicleCommand::ReturnToLaunch]);
    for (p, want) in [
        (
            [-1.0, 1.0, 0.0, NAN, 95.0, 8.5, 490.0],
            "DO_REPOSITION: param5 (latitude) = 95 deg outside -90..90",
        ),
        (
            [-1.0, 1.0, 0.0, NAN, 47.0, -181.0, 490.0],
            "DO_REPOSITION: param6 (longitude) = -181 deg outside -180..180",
        ),
        (
            [-1.0, 1.0, 0.0, NAN, NAN, 8.5, 490.0],
            "DO_REPOSITION: param5 and param6 (latitude, longitude): both or neither NaN",
        ),
        (
            [-1.0, 1.0, 0.0, f32::INFINITY, NAN, NAN, NAN],
            "DO_REPOSITION: param4 (yaw) = inf",
        ),
        (
            [-1.0, 1.0, 0.0, NAN, NAN, NAN, f32::INFINITY],
            "DO_REPOSITION: param7 (altitude) = inf m",
        ),
    ] {
        let (d, out) = run(&mut c, long(MavCmd::MAV_CMD_DO_REPOSITION, p));
        assert_eq!(d, Disposition::Refused, "{p:?}");
        assert_eq!(acks(&out)[0].1, MavResult::MAV_RESULT_DENIED);
        assert_eq!(texts(&out), vec![want.to_string()]);
        assert!(requests(&out).is_empty());
    }
}

#[test]
#[allow(deprecated)] // the _INT frames are what MAVSDK and QGroundControl send
fn global_int_position_targets_map_to_local_ned_around_home() {
    use PositionTargetTypemask as M;
    let home = crate::sim::GeoOrigin::PX4_SITL_HOME;
    let d = SET_POSITION_TARGET_GLOBAL_INT_DATA {
        lat_int: home.lat_e7,
        lon_int: home.lon_e7 + 1000,
        alt: 5.0,
        type_mask: M::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | M::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | M::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
        coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        ..Default::default()
    };
    let local = super::core::global_to_local_setpoint(&home, &d).unwrap();
    let east = home
        .to_ned_m(home.lat_e7, home.lon_e7 + 1000, home.alt_mm)
        .y;
    assert!(local.x.abs() < 1e-6 && (f64::from(local.y) - east).abs() < 1e-4);
    assert_eq!(local.z, -5.0);
    let mut bad = d.clone();
    bad.lat_int = 910_000_000;
    assert_eq!(
        super::core::global_to_local_setpoint(&home, &bad).unwrap_err(),
        "lat_int (latitude) = 91 deg outside -90..90"
    );
    bad = d;
    bad.coordinate_frame = MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT;
    assert!(
        super::core::global_to_local_setpoint(&home, &bad)
            .unwrap_err()
            .contains("unsupported")
    );
}
