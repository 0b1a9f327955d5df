//! Rust → Python → Rust over every message type: the Python side (`fmimic_sim.protocol`)
//! decodes each sample, unpacks and repacks its poses and arrays through numpy, re-encodes it,
//! and the Rust side must decode exactly the message it sent.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fmimic_shared::protocol::samples::{self, AnyMessage};

#[test]
fn every_message_type_round_trips_through_python() {
    let dir = std::env::temp_dir().join(format!("fmimic-roundtrip-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sent = samples::all();
    for m in &sent {
        std::fs::write(dir.join(format!("{}.cbor", m.name())), m.encode().unwrap()).unwrap();
    }

    let out = fmimic::env::python_module("fmimic_sim.protocol")
        .arg("roundtrip")
        .arg(&dir)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot start {} (run infra/setup.sh): {e}",
                fmimic::env::python().display()
            )
        });
    assert!(
        out.status.success(),
        "python round trip failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );

    for m in &sent {
        let bytes = std::fs::read(dir.join(format!("{}.py.cbor", m.name()))).unwrap();
        let back = AnyMessage::decode(m.name(), &bytes)
            .unwrap()
            .unwrap_or_else(|e| panic!("{}: {e}", m.name()));
        assert_eq!(&back, m, "{} changed through Python", m.name());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn python_refuses_what_rust_refuses() {
    let dir = std::env::temp_dir().join(format!("fmimic-refuse-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A NaN pose written by a careless sender: Rust's encode refuses it, so write it raw.
    let mut req = match &samples::all()[0] {
        AnyMessage::RobotRequest(r) => r.clone(),
        _ => unreachable!(),
    };
    if let fmimic_shared::protocol::RobotCommand::MoveTo {
        world_from_gripper, ..
    } = &mut req.command
    {
        world_from_gripper.translation.vector.y = f64::INFINITY;
    }
    let mut bytes = Vec::new();
    ciborium::into_writer(&req, &mut bytes).unwrap();
    std::fs::write(dir.join("RobotRequest.cbor"), bytes).unwrap();
    let out = fmimic::env::python_module("fmimic_sim.protocol")
        .arg("roundtrip")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("command.move_to.world_from_gripper: non-finite"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
