//! The rules of `docs/PROTOCOL.md` that a peer written from the spec alone
//! depends on, each checked against the code: the order of the frame
//! checks, the byte-stream rules, the sequence counters, the varint limits,
//! and the mission file's layout and its checks of the incident sites.

use runtime::frame::{
    self, CRC_LEN, FrameError, FrameKind, HEADER_LEN, Header, MAX_ENCODED, MAX_FRAME, MAX_PAYLOAD,
    SequenceGuard,
};
use runtime::message::{DecisionReason, NodeSet, VehicleOutput};

fn output() -> VehicleOutput {
    VehicleOutput {
        t: 3,
        decision: None,
        next: None,
        reason: DecisionReason::Policy,
        predicted: NodeSet::default(),
        changes: heapless::Vec::new(),
    }
}

fn raw_frame() -> Vec<u8> {
    let mut raw = [0u8; MAX_FRAME];
    let header = Header {
        kind: FrameKind::Output,
        vehicle: 1,
        seq: 3,
    };
    let n = frame::encode(header, &output(), &mut raw).unwrap();
    raw[..n].to_vec()
}

fn check(bytes: &[u8]) -> FrameError {
    frame::decode::<VehicleOutput>(bytes).unwrap_err()
}

#[test]
fn the_frame_checks_come_in_the_documented_order() {
    let good = raw_frame();
    // 1. Fewer than 13 bytes.
    assert_eq!(check(&good[..12]), FrameError::Truncated { len: 12 });
    // 2. A declared length above 6144 is refused before the frame's length
    //    is compared with it.
    let mut large = good[..HEADER_LEN + CRC_LEN].to_vec();
    large[7..9].copy_from_slice(&7000u16.to_le_bytes());
    assert_eq!(check(&large), FrameError::TooLarge);
    let mut at_limit = large.clone();
    at_limit[7..9].copy_from_slice(&(MAX_PAYLOAD as u16).to_le_bytes());
    assert_eq!(check(&at_limit), FrameError::Truncated { len: 13 });
    // 3. Exactly 13 + n bytes.
    assert_eq!(
        check(&good[..good.len() - 1]),
        FrameError::Truncated {
            len: good.len() - 1
        }
    );
    let mut longer = good.clone();
    longer.push(0);
    assert_eq!(
        check(&longer),
        FrameError::TrailingBytes {
            len: good.len() + 1
        }
    );
    // 4. The CRC before the version: a changed version byte with the old CRC.
    let mut version = good.clone();
    version[0] = 2;
    assert!(matches!(check(&version), FrameError::BadChecksum { .. }));
}

#[test]
fn byte_stream_pieces_get_the_documented_errors() {
    let mut scratch = [0u8; MAX_FRAME];
    // An empty piece: two 0x00 in a row, or nothing before the delimiter.
    assert_eq!(
        frame::unstuff(&[], &mut scratch).unwrap_err(),
        FrameError::Truncated { len: 0 }
    );
    assert_eq!(
        frame::unstuff(&[0], &mut scratch).unwrap_err(),
        FrameError::Truncated { len: 0 }
    );
    // Not COBS: the code byte 0x05 announces four bytes, one follows.
    assert_eq!(
        frame::unstuff(&[0x05, 0x01, 0x00], &mut scratch).unwrap_err(),
        FrameError::BadEncoding
    );
    // A piece that decodes to more than the frame buffer.
    let long = vec![0x11u8; MAX_FRAME + 10];
    let mut encoded = vec![0u8; MAX_ENCODED + 64];
    let n = cobs::encode(&long, &mut encoded);
    assert_eq!(
        frame::unstuff(&encoded[..n], &mut scratch).unwrap_err(),
        FrameError::TooLarge
    );
}

#[test]
fn sequence_counters_follow_the_documented_rules() {
    // The first frame is accepted whatever its counter.
    let mut guard = SequenceGuard::new();
    assert_eq!(guard.accept(0xdead_beef), Ok(0));
    // Equal: a replay.
    assert_eq!(
        guard.accept(0xdead_beef),
        Err(FrameError::Repeated { seq: 0xdead_beef })
    );
    // Ahead by exactly 2^31: reordered.
    let half = 0xdead_beefu32.wrapping_add(1 << 31);
    assert_eq!(
        guard.accept(half),
        Err(FrameError::Reordered {
            last: 0xdead_beef,
            found: half
        })
    );
    // Ahead by 2^31 - 1, across the wrap: newer, with 2^31 - 2 lost.
    let newest = 0xdead_beefu32.wrapping_add((1 << 31) - 1);
    assert_eq!(guard.accept(newest), Ok((1 << 31) - 2));
    // Ahead by one: nothing lost.
    assert_eq!(guard.accept(newest.wrapping_add(1)), Ok(0));
}

#[test]
fn varints_are_accepted_up_to_the_documented_length() {
    // Longer than the shortest form is accepted, up to the type's limit.
    assert_eq!(postcard::from_bytes::<u16>(&[0x80, 0x00]), Ok(0));
    assert_eq!(postcard::from_bytes::<u16>(&[0x80, 0x80, 0x00]), Ok(0));
    assert!(postcard::from_bytes::<u16>(&[0x80, 0x80, 0x80, 0x00]).is_err());
    assert_eq!(
        postcard::from_bytes::<u32>(&[0x80, 0x80, 0x80, 0x80, 0x00]),
        Ok(0)
    );
    assert!(postcard::from_bytes::<u32>(&[0x80, 0x80, 0x80, 0x80, 0x80, 0x00]).is_err());
    let ten = [0x80u8, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x00];
    assert_eq!(postcard::from_bytes::<u64>(&ten), Ok(0));
    let eleven = [
        0x80u8, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x00,
    ];
    assert!(postcard::from_bytes::<u64>(&eleven).is_err());
    // A value that does not fit the type.
    assert!(postcard::from_bytes::<u16>(&[0xff, 0xff, 0x7f]).is_err());
    // In a frame: an over-long varint makes the payload malformed. The
    // output's `t` (first field) written in four bytes.
    let good = raw_frame();
    let mut payload = vec![0x83u8, 0x80, 0x80, 0x00];
    payload.extend_from_slice(&good[HEADER_LEN + 1..good.len() - CRC_LEN]);
    let mut bad = good[..HEADER_LEN].to_vec();
    bad[7..9].copy_from_slice(&(payload.len() as u16).to_le_bytes());
    bad.extend_from_slice(&payload);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR).checksum(&bad);
    bad.extend_from_slice(&crc.to_le_bytes());
    assert_eq!(check(&bad), FrameError::Malformed);
}

/// A mission file assembled from the table of `docs/PROTOCOL.md` alone: a
/// row of three nodes joined by two lanes, one assignment, then the
/// perception radius, K and the incident sites given by `tail`.
fn spec_mission(tail: &[u8]) -> Vec<u8> {
    let mut body = vec![0xc5, 0x88, 0xb5, 0x9a, 0x05, 0x02];
    let mut put = |bytes: &[u8]| body.extend_from_slice(bytes);
    // width 3, height 1, steps 10, service_steps 2, carry_capacity 5,
    // load_steps 1 (varints, each one byte here).
    put(&[3, 1, 10, 2, 5, 1]);
    // initial_severity, growth, tau, spread_rate, rescue_rate,
    // extinguish_below: f32 little endian.
    for value in [10.0f32, 0.04, 100.0, 0.5, 3.0, 0.5] {
        put(&value.to_le_bytes());
    }
    // One category, flammability 0.5.
    put(&[1]);
    put(&0.5f32.to_le_bytes());
    // Three nodes: x, y, area, category, assets, severity, state (normal).
    put(&[3]);
    for x in 0..3u8 {
        put(&[x, 0, 0, 0, 7]);
        put(&0.0f32.to_le_bytes());
        put(&[0]);
    }
    // Lanes 0-1 and 1-2, length 1; no spread edges.
    put(&[2, 0, 1, 1, 1, 2, 1]);
    put(&[0]);
    // One assignment: node 2, release 0, deadline 9, value 1.
    put(&[1, 2, 0, 9, 1]);
    put(tail);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR).checksum(&body);
    body.extend_from_slice(&crc.to_le_bytes());
    body
}

#[test]
fn a_mission_file_written_from_the_spec_reads_and_writes_the_same_bytes() {
    use runtime::mission::{MISSION_FORMAT_VERSION, Mission};
    use runtime::world::NodeId;
    assert_eq!(MISSION_FORMAT_VERSION, 2);
    // Perception radius 3, K = 2, sites {0, 2}.
    let bytes = spec_mission(&[3, 2, 2, 0, 2]);
    let mission = Mission::from_bytes(&bytes).unwrap();
    assert_eq!(mission.site.node_count(), 3);
    assert_eq!(mission.assignments.len(), 1);
    assert_eq!(mission.perception_radius, 3);
    assert_eq!(mission.initial_incidents, 2);
    let sites: Vec<u16> = (0..3)
        .filter(|&i| mission.incident_sites.contains(NodeId(i)))
        .collect();
    assert_eq!(sites, [0, 2]);
    let mut again = vec![0u8; bytes.len() + 8];
    let n = mission.to_bytes(&mut again).unwrap();
    assert_eq!(&again[..n], &bytes[..]);
    // The radius is a varint like every u16: 128 takes two bytes.
    let radius = spec_mission(&[0x80, 0x01, 0, 0]);
    assert_eq!(Mission::from_bytes(&radius).unwrap().perception_radius, 128);
}

#[test]
fn mission_incident_sites_and_k_are_checked() {
    use runtime::mission::{Mission, MissionError};
    let read = |tail: &[u8]| Mission::from_bytes(&spec_mission(tail)).err();
    // A site on node 3 of a three-node site.
    assert_eq!(
        read(&[3, 1, 1, 3]),
        Some(MissionError::BadIncidentSite { index: 0, node: 3 })
    );
    // Not ascending, and listed twice.
    assert_eq!(
        read(&[3, 1, 2, 2, 0]),
        Some(MissionError::BadIncidentSite { index: 1, node: 0 })
    );
    assert_eq!(
        read(&[3, 1, 2, 2, 2]),
        Some(MissionError::BadIncidentSite { index: 1, node: 2 })
    );
    // K above the number of sites; with no sites K must be 0.
    assert!(matches!(
        read(&[3, 3, 2, 0, 2]),
        Some(MissionError::BadRule(_))
    ));
    assert!(matches!(read(&[3, 1, 0]), Some(MissionError::BadRule(_))));
    assert_eq!(read(&[3, 0, 0]), None);
    assert_eq!(read(&[3, 2, 2, 0, 2]), None);
    // More sites than MAX_NODES, and a missing or extra byte.
    assert!(matches!(
        read(&[3, 0, 0x81, 0x02]),
        Some(MissionError::TooMany {
            what: "incident sites",
            count: 257
        })
    ));
    assert_eq!(read(&[3, 0]), Some(MissionError::Malformed));
    assert_eq!(read(&[3, 0, 0, 0]), Some(MissionError::Malformed));
}

#[test]
fn a_correction_is_an_input_frame_of_kind_3_with_its_own_counter() {
    use runtime::message::VehicleInput;
    let input = VehicleInput::empty();
    let mut raw = [0u8; MAX_FRAME];
    let header = Header {
        kind: FrameKind::Correction,
        vehicle: 2,
        seq: 1,
    };
    let n = frame::encode(header, &input, &mut raw).unwrap();
    assert_eq!(raw[1], 3);
    assert_eq!(frame::kind_of(&raw[..n]), Some(FrameKind::Correction));
    // A receiver of corrections for vehicle 2 takes it, one of inputs not.
    let mut corrections = frame::Receiver::new(FrameKind::Correction, 2);
    assert_eq!(
        corrections.receive::<VehicleInput>(&raw[..n]),
        Ok((input.clone(), 0))
    );
    assert_eq!(corrections.last_seq(), Some(1));
    let mut inputs = frame::Receiver::new(FrameKind::Input, 2);
    assert_eq!(
        inputs.receive::<VehicleInput>(&raw[..n]),
        Err(FrameError::WrongKind {
            expected: FrameKind::Input,
            found: FrameKind::Correction
        })
    );
    // Its counter is its own: the same number again is a repeat.
    assert_eq!(
        corrections.receive::<VehicleInput>(&raw[..n]),
        Err(FrameError::Repeated { seq: 1 })
    );
    // Read from the encoding, the kind is the frame's for every vehicle
    // (vehicle 0's id byte is the first zero, which the encoding moves).
    let mut wire = [0u8; MAX_ENCODED];
    for vehicle in 0..8 {
        for kind in [FrameKind::Input, FrameKind::Correction] {
            let header = Header {
                kind,
                vehicle,
                seq: 7,
            };
            let n = frame::encode_cobs(header, &input, &mut [0u8; MAX_FRAME], &mut wire).unwrap();
            assert_eq!(frame::encoded_kind(&wire[..n]), Some(kind));
        }
        for kind in [FrameKind::Output, FrameKind::CorrectedOutput] {
            let header = Header {
                kind,
                vehicle,
                seq: 0,
            };
            let n =
                frame::encode_cobs(header, &output(), &mut [0u8; MAX_FRAME], &mut wire).unwrap();
            assert_eq!(frame::encoded_kind(&wire[..n]), Some(kind));
        }
    }
    assert_eq!(frame::encoded_kind(&[2, 1]), None);
    // Kind 4 is a corrected output; 5 is no kind.
    raw[1] = 4;
    assert_eq!(frame::kind_of(&raw[..n]), Some(FrameKind::CorrectedOutput));
    raw[1] = 5;
    assert_eq!(frame::kind_of(&raw[..n]), None);
}
