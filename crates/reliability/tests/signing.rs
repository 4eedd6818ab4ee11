//! MAVLink 2 signing on the GCS links (`autopilot --signing-key FILE`): every frame the
//! autopilot sends is signed with the key; unsigned, badly signed and replayed commands,
//! setpoints and parameter writes are refused (no answer, no effect) and counted; properly
//! signed ones work. pymavlink's side: `tests/python/test_signing.py`.

use link::gcs::SigningKey;
use link::gcs::signing::{LinkSigning, Verdict};
use link::mavlink::dialects::common::{MavCmd, MavMessage};
use reliability::gcs::{ARM, DISARM, GroundStation};
use reliability::hostile::command;
use reliability::scenarios;
use reliability::vehicle::{Pace, ground_autopilot, serving_plant, wait_up};
use std::time::Duration;

const KEY_HEX: &str = "5f1e2d3c4b5a69788796a5b4c3d2e1f00f1e2d3c4b5a69788796a5b4c3d2e1f0";

#[test]
fn a_signed_link_signs_everything_and_refuses_unsigned_badly_signed_and_replayed_frames() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let key_path = d.join("key.hex");
    std::fs::write(&key_path, format!("{KEY_HEX}\n")).unwrap();
    let key = SigningKey::from_hex(KEY_HEX).unwrap();
    let mut gcs = GroundStation::bind();
    gcs.verifier = Some(LinkSigning::new(key.clone(), 0));
    let scenario = scenarios::interactive();
    let (_plant, addr) = serving_plant(d, &scenario, Pace::Lockstep(1.0), &[]);
    let signing = ["--signing-key".to_string(), key_path.display().to_string()];
    let params = d.join("params.txt");
    let mut ap = ground_autopilot(d, "autopilot", addr, &scenario, &gcs, &params, &signing);
    wait_up(&mut gcs, &ap);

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
    gcs.accept(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
    gcs.accept(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, DISARM);
    // A replay: a signed arm is captured as it goes (and answered), the vehicle disarmed
    // again, then the captured frame sent once more.
    gcs.send(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    let captured = gcs.last_sent.clone();
    let r = gcs.wait_for(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
    });
    assert!(r.is_some());
    gcs.accept(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, DISARM);
    gcs.clear();
    gcs.send_raw(&captured);
    let replayed = gcs.wait_for(Duration::from_millis(700), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
    });
    assert!(replayed.is_none(), "a replayed command was answered");
    let hb = gcs.next_heartbeat();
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
    let sigfail = gcs.named_int_max(0, "RX_SIGFAIL");
    ap.interrupt();
    let line = ap.last_log_line("GCS links rx:");
    eprintln!("{line}; RX_SIGFAIL {sigfail:?}");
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
