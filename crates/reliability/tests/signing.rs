//! MAVLink 2 signing on the GCS links (`autopilot --signing-key FILE`): every frame the
//! autopilot sends is signed with the key; unsigned, badly signed and replayed commands,
//! setpoints and parameter writes are refused (no answer, no effect) and counted; properly
//! signed ones work. pymavlink's side: `tests/python/test_signing.py`.

use link::gcs::SigningKey;
use link::gcs::signing::{LinkSigning, Verdict};
use link::mavlink::dialects::common::{MavCmd, MavMessage, MavResult};
use reliability::gcs::GroundStation;
use reliability::hostile::command;
use reliability::procs::{start_autopilot, start_plant};
use reliability::scenarios;
use std::time::Duration;

fn s(v: &str) -> String {
    v.to_string()
}

const KEY_HEX: &str = "5f1e2d3c4b5a69788796a5b4c3d2e1f00f1e2d3c4b5a69788796a5b4c3d2e1f0";
const ARM: [f32; 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
const DISARM: [f32; 7] = [0.0; 7];

#[test]
fn a_signed_link_signs_everything_and_refuses_unsigned_badly_signed_and_replayed_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let key_path = d.join("key.hex");
    std::fs::write(&key_path, format!("{KEY_HEX}\n")).unwrap();
    let key = SigningKey::from_hex(KEY_HEX).unwrap();
    let mut gcs = GroundStation::bind();
    gcs.verifier = Some(LinkSigning::new(key.clone(), 0));
    let (_plant, addr) = start_plant(
        d,
        "plant",
        &[
            s("--sim"),
            s("udpin:127.0.0.1:0"),
            s("--scenario"),
            scenarios::interactive().display().to_string(),
            s("--serve"),
            s("--speed"),
            s("1"),
            s("--peer-timeout"),
            s("0"),
        ],
    )
    .unwrap();
    let mut ap = start_autopilot(
        d,
        "autopilot",
        &[
            s("--sim"),
            format!("udpout:{addr}"),
            s("--scenario"),
            scenarios::interactive().display().to_string(),
            s("--ground"),
            s("--gcs"),
            gcs.url(),
            s("--params"),
            d.join("params.txt").display().to_string(),
            s("--signing-key"),
            key_path.display().to_string(),
        ],
    )
    .unwrap();
    assert!(
        gcs.wait_vehicle(Duration::from_secs(20)),
        "{}",
        ap.log_text()
    );
    let up = gcs.wait_for(Duration::from_secs(20), |m| {
        matches!(m, MavMessage::SYS_STATUS(s) if s.onboard_control_sensors_health.bits() & 1 == 1)
    });
    assert!(up.is_some(), "{}", ap.log_text());

    // Unsigned: an arm command and a parameter write get no answer and change nothing.
    let r = gcs.command_ack(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        ARM,
        Duration::from_millis(700),
    );
    assert_eq!(r, None, "an unsigned command was answered");
    gcs.param_set("MPC_LAND_SPEED", 0.9);
    let unsigned_list = gcs.param_list(Duration::from_millis(700));
    assert!(
        unsigned_list.is_none(),
        "an unsigned parameter request was answered"
    );

    // Signed with another key: the same.
    gcs.signing = Some(LinkSigning::new(SigningKey::new([9; 32]), 0));
    let r = gcs.command_ack(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        ARM,
        Duration::from_millis(700),
    );
    assert_eq!(r, None, "a badly signed command was answered");

    // Signed with the key: answered. Parameters are as they were (the unsigned write failed).
    gcs.signing = Some(LinkSigning::new(key.clone(), 0));
    let params = gcs
        .param_list(Duration::from_secs(5))
        .expect("signed parameter list");
    assert_ne!(
        params["MPC_LAND_SPEED"], 0.9,
        "the unsigned PARAM_SET was applied"
    );
    let r = gcs.command_ack(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        ARM,
        Duration::from_secs(3),
    );
    assert_eq!(
        r,
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "{:?}",
        gcs.status_texts()
    );
    let r = gcs.command_ack(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        DISARM,
        Duration::from_secs(3),
    );
    assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
    // A replay: a signed arm is captured as it goes (and answered), the vehicle disarmed
    // again, then the captured frame sent once more.
    gcs.send(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    let captured = gcs.last_sent.clone();
    let r = gcs.wait_for(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
    });
    assert!(r.is_some());
    let r = gcs.command_ack(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        DISARM,
        Duration::from_secs(3),
    );
    assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
    gcs.clear();
    gcs.send_raw(&captured);
    let replayed = gcs.wait_for(Duration::from_millis(700), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
    });
    assert!(replayed.is_none(), "a replayed command was answered");
    let hb = gcs
        .wait_for(Duration::from_secs(3), |m| {
            matches!(m, MavMessage::HEARTBEAT(_))
        })
        .unwrap();
    let MavMessage::HEARTBEAT(hb) = hb.message else {
        unreachable!()
    };
    assert_eq!(
        hb.base_mode.bits() & 0x80,
        0,
        "the replay armed the vehicle"
    );

    // Everything the autopilot sent was signed with the key, and fresh.
    gcs.pump();
    let v = &gcs.incoming;
    eprintln!("frames from the signed autopilot: {v:?}");
    assert!(v.get(&Verdict::Accept).copied().unwrap_or(0) > 50, "{v:?}");
    assert_eq!(
        v.len(),
        1,
        "unsigned, badly signed or replayed frames from the autopilot: {v:?}"
    );

    // Counted, by reason, in telemetry and in the exit log.
    let _ = gcs.wait_for(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::NAMED_VALUE_INT(_))
    });
    let named = |name: &str| {
        gcs.received
            .iter()
            .filter_map(|r| match &r.message {
                MavMessage::NAMED_VALUE_INT(x)
                    if x.name
                        .to_str()
                        .is_ok_and(|s| s.trim_end_matches('\0') == name) =>
                {
                    Some(x.value)
                }
                _ => None,
            })
            .max()
    };
    ap.signal("INT");
    assert!(
        ap.wait_exit(Duration::from_secs(10))
            .is_some_and(|s| s.success()),
        "{}",
        ap.log_text()
    );
    let log = ap.log_text();
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("GCS links rx:"))
        .unwrap_or("")
        .to_string();
    eprintln!("{line}; RX_SIGFAIL {:?}", named("RX_SIGFAIL"));
    let count = |what: &str| -> u64 {
        line.split(", ")
            .find(|p| p.ends_with(what))
            .and_then(|p| p.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    };
    assert!(count("unsigned") >= 3, "{line}");
    assert!(count("bad signature") >= 1, "{line}");
    assert!(count("replayed") >= 1, "{line}");
}
