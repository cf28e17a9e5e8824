//! `/can/error`: CAN error frames written as the recorder and the runtime
//! write them, counted by class by `lfd log info`.

mod common;

use common::{TempDir, meta};
use lfd_log::{
    CAN_ERROR_SCHEMA_JSON, CAN_ERROR_SCHEMA_NAME, CAN_ERROR_TOPIC, CanErrorRecord, LogWriter,
    WriterOptions, info,
};
use lfd_rmp::ErrorFrame;
use lfd_rmp::error_frame::{class, controller};

#[test]
fn log_info_counts_error_frames_by_class() {
    let dir = TempDir::new("can-error");
    let path = dir.path("errors.mcap");
    let mut w = LogWriter::create(&path, &meta(), WriterOptions::default()).expect("create");
    w.add_interface("can0");
    let frames = [
        (class::BUS_OFF, 0),
        (class::CONTROLLER, controller::TX_PASSIVE),
        (class::CONTROLLER, controller::TX_WARNING),
        (class::LOST_ARBITRATION | class::PROTOCOL, 0),
        (class::BUS_OFF | class::RESTARTED, 0),
    ];
    for (k, (class_bits, byte1)) in frames.into_iter().enumerate() {
        let e = ErrorFrame {
            iface: 0,
            time_ns: 1_000 + k as u64,
            class_bits,
            data: [0, byte1, 0, 0, 0, 0, 0, 0],
        };
        w.write_json(
            CAN_ERROR_TOPIC,
            CAN_ERROR_SCHEMA_NAME,
            CAN_ERROR_SCHEMA_JSON,
            e.time_ns,
            &CanErrorRecord::new(0, &e),
        )
        .expect("write");
    }
    w.finish().expect("finish");
    let got = info(&path).expect("info");
    let counts: Vec<(&str, u64)> = got
        .can_errors
        .iter()
        .map(|(k, v)| (k.as_str(), *v))
        .collect();
    assert_eq!(
        counts,
        [
            ("bus_off", 2),
            ("controller", 2),
            ("controller_tx_passive", 1),
            ("controller_tx_warning", 1),
            ("lost_arbitration", 1),
            ("protocol", 1),
            ("restarted", 1),
        ]
    );
    let text = got.to_string();
    assert!(
        text.contains("can errors  bus_off=2 controller=2"),
        "{text}"
    );
}
