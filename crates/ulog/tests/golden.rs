//! The bytes the writer produces, checked against the ULog file format (version 1) record by
//! record, and read back.

use ulog::{Field, Format, Level, Type, WriteError, Writer, read};

const POINT: Format = Format {
    name: "point",
    fields: &[
        Field::scalar("timestamp", Type::U64, "us"),
        Field::array("xy", Type::F32, 2, "m"),
        Field::scalar("ok", Type::Bool, ""),
    ],
};

/// A header, flag bits, one info, one float parameter, one format, one subscription, one data
/// record, one logged string and a sync record, byte for byte.
fn expected() -> Vec<u8> {
    let mut e = Vec::new();
    // Header: magic "ULog" 0x01 0x12 0x35, version 1, start timestamp 1000 µs.
    e.extend_from_slice(&[0x55, 0x4c, 0x6f, 0x67, 0x01, 0x12, 0x35, 0x01]);
    e.extend_from_slice(&1000u64.to_le_bytes());
    // 'B': 40 bytes of zeros (no compat, no incompat flags, no appended data).
    e.extend_from_slice(&[40, 0, b'B']);
    e.extend_from_slice(&[0; 40]);
    // 'I': key "char[2] ab" (10 bytes), value "hi".
    e.extend_from_slice(&[13, 0, b'I', 10]);
    e.extend_from_slice(b"char[2] abhi");
    // 'P': key "float K" (7 bytes), value 0.5f32 = 0x3f000000.
    e.extend_from_slice(&[12, 0, b'P', 7]);
    e.extend_from_slice(b"float K");
    e.extend_from_slice(&[0x00, 0x00, 0x00, 0x3f]);
    // 'F': "point:uint64_t timestamp;float[2] xy;bool ok;" (45 bytes).
    let f = b"point:uint64_t timestamp;float[2] xy;bool ok;";
    assert_eq!(f.len(), 45);
    e.extend_from_slice(&[45, 0, b'F']);
    e.extend_from_slice(f);
    // 'A': multi_id 0, msg_id 0, "point".
    e.extend_from_slice(&[8, 0, b'A', 0, 0, 0]);
    e.extend_from_slice(b"point");
    // 'D': msg_id 0, timestamp 2000, xy = (1.0, -2.0) as f32, ok = 1: 2 + 8 + 8 + 1 = 19.
    e.extend_from_slice(&[19, 0, b'D', 0, 0]);
    e.extend_from_slice(&2000u64.to_le_bytes());
    e.extend_from_slice(&[0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0x00, 0xc0, 0x01]);
    // 'L': level '4' (warning), timestamp 3000, "low".
    e.extend_from_slice(&[12, 0, b'L', b'4']);
    e.extend_from_slice(&3000u64.to_le_bytes());
    e.extend_from_slice(b"low");
    // 'S': the sync magic.
    e.extend_from_slice(&[8, 0, b'S', 0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12]);
    e
}

fn written() -> Vec<u8> {
    let mut w = Writer::new(Vec::new(), 1000).unwrap();
    w.info("ab", "hi").unwrap();
    w.param_f32("K", 0.5).unwrap();
    w.format(&POINT).unwrap();
    let id = w.subscribe("point", 0).unwrap();
    w.data(id, |e| {
        e.u64(2000).f32s(&[1.0, -2.0]).bool(true);
    })
    .unwrap();
    w.log(Level::Warning, 3000, "low").unwrap();
    w.sync().unwrap();
    w.into_inner().unwrap()
}

#[test]
fn every_record_has_the_bytes_the_format_specifies() {
    let got = written();
    let want = expected();
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g, w, "byte {i} differs");
    }
    assert_eq!(got.len(), want.len());
}

#[test]
fn the_reader_gets_back_what_was_written() {
    let log = read(&written()).unwrap();
    assert_eq!(log.start_timestamp_us, 1000);
    assert_eq!(log.info["ab"], "hi");
    assert_eq!(log.parameter("K"), Some(0.5));
    let t = log.topic("point").unwrap();
    assert_eq!(t.columns, ["timestamp", "xy[0]", "xy[1]", "ok"]);
    assert_eq!(t.rows, vec![vec![2000.0, 1.0, -2.0, 1.0]]);
    assert_eq!(log.messages[0].level, b'4');
    assert_eq!(log.messages[0].text, "low");
    assert_eq!(log.syncs, 1);
    assert!(!log.truncated);
}

#[test]
fn a_file_cut_inside_a_record_reads_up_to_the_last_complete_one() {
    let bytes = written();
    // Cut inside the logged string (the last 11 bytes are the sync record, the 12 before the
    // logged string's payload).
    let cut = &bytes[..bytes.len() - 11 - 5];
    let log = read(cut).unwrap();
    assert!(log.truncated);
    assert_eq!(log.topic("point").unwrap().rows.len(), 1);
    assert!(log.messages.is_empty());
}

#[test]
fn records_reach_the_output_whole_when_the_buffer_fills() {
    // A 64-byte buffer holds the header (16) and flag bits (43) only: every later record is
    // handed over alone, so the output always ends on a record boundary.
    let mut w = Writer::with_buffer(Vec::new(), 0, 64).unwrap();
    w.format(&POINT).unwrap();
    let id = w.subscribe("point", 0).unwrap();
    for k in 0..10u64 {
        w.data(id, |e| {
            e.u64(k).f32s(&[0.0, 0.0]).bool(false);
        })
        .unwrap();
        assert!(w.buffered() <= 64);
    }
    let log = read(&w.into_inner().unwrap()).unwrap();
    assert_eq!(log.topic("point").unwrap().rows.len(), 10);
}

#[test]
fn misuse_is_refused_with_a_reason() {
    let mut w = Writer::new(Vec::new(), 0).unwrap();
    const NO_TIMESTAMP: Format = Format {
        name: "bad",
        fields: &[Field::scalar("x", Type::F32, "m")],
    };
    assert!(matches!(
        w.format(&NO_TIMESTAMP),
        Err(WriteError::Misuse(_))
    ));
    w.format(&POINT).unwrap();
    assert!(matches!(w.subscribe("nope", 0), Err(WriteError::Misuse(_))));
    let id = w.subscribe("point", 0).unwrap();
    // A definition after the first subscription would not be read by PX4 tools.
    assert!(matches!(w.info("late", "x"), Err(WriteError::Misuse(_))));
    // An encoder that writes too little: refused, and the record is padded to its size so the
    // file stays readable.
    let err = w.data(id, |e| {
        e.u64(1);
    });
    assert!(matches!(
        err,
        Err(WriteError::WrongSize {
            written: 8,
            expected: 17,
            ..
        })
    ));
    let log = read(&w.into_inner().unwrap()).unwrap();
    assert_eq!(log.topic("point").unwrap().rows.len(), 1);
}

#[test]
fn every_ftquad_topic_is_a_valid_format_with_a_unique_name() {
    let mut w = Writer::new(Vec::new(), 0).unwrap();
    for f in ulog::schema::FLIGHT_TOPICS
        .iter()
        .chain(ulog::schema::TRUTH_TOPICS)
    {
        w.format(f).unwrap();
    }
    for f in ulog::schema::FLIGHT_TOPICS {
        w.subscribe(f.name, 0).unwrap();
    }
}
