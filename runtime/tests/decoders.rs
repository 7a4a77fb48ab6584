//! Property tests of the decoders that read untrusted bytes: the frame
//! decoders (`frame::decode`, `frame::decode_cobs`, `frame::Receiver`) and
//! the weight loader (`GruWeights::from_bytes`). The same checks, driven by
//! libFuzzer, are in `runtime/fuzz/` (see its README).
//!
//! Nothing here may panic on any input; damaged frames and weight files must
//! be refused with an error; a receiver refuses replays and reorders.
//!
//! `write_fuzz_seed_corpus` (ignored) writes the fuzzers' seed corpus:
//! `cargo test -p runtime --test decoders -- --ignored write_fuzz_seed_corpus`.

use proptest::array::{uniform4, uniform8, uniform12, uniform32};
use proptest::collection::vec;
use proptest::option;
use proptest::prelude::*;
use proptest::sample::Index;
use runtime::frame::{
    self, CRC_LEN, FrameError, FrameKind, HEADER_LEN, Header, MAX_ENCODED, MAX_FRAME, MAX_PAYLOAD,
    Receiver,
};
use runtime::message::{
    AssignmentSet, DecisionReason, NodeReport, NodeSet, Position, TeammateReport, VehicleInput,
    VehicleOutput,
};
use runtime::weights::{
    DEFAULT_GRU, GruQuantization, GruWeights, Provenance, WeightError, WeightKind,
};
use runtime::{Action, ActionKind, NodeId, NodeState};
use serde::Serialize;
use serde::de::DeserializeOwned;

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR);
/// Room for any weight file.
const WEIGHT_BUF: usize = 1024;

// ---------------------------------------------------------------------------
// Strategies

fn node_id() -> impl Strategy<Value = NodeId> {
    any::<u16>().prop_map(NodeId)
}

fn node_state() -> impl Strategy<Value = NodeState> {
    prop_oneof![
        Just(NodeState::Normal),
        Just(NodeState::Incident),
        Just(NodeState::Scrapped)
    ]
}

fn action() -> impl Strategy<Value = Action> {
    let kind = prop_oneof![
        Just(ActionKind::Serve),
        Just(ActionKind::Rescue),
        Just(ActionKind::Salvage),
        Just(ActionKind::Guard)
    ];
    (node_id(), kind).prop_map(|(target, kind)| Action { target, kind })
}

fn report() -> impl Strategy<Value = NodeReport> {
    (
        node_id(),
        node_state(),
        any::<f32>(),
        any::<u32>(),
        any::<u16>(),
    )
        .prop_map(|(node, state, severity, assets, seen_at)| NodeReport {
            node,
            state,
            severity,
            assets,
            seen_at,
        })
}

fn position() -> impl Strategy<Value = Position> {
    (
        node_id(),
        option::of(node_id()),
        any::<u16>(),
        any::<u32>(),
        any::<u16>(),
        option::of(action()),
    )
        .prop_map(
            |(at, heading, travelled, load, work_done, current)| Position {
                at,
                heading,
                travelled,
                load,
                work_done,
                current,
            },
        )
}

fn node_set() -> impl Strategy<Value = NodeSet> {
    uniform8(any::<u32>()).prop_map(NodeSet)
}

fn teammate() -> impl Strategy<Value = TeammateReport> {
    (any::<u8>(), node_id(), option::of(action()), node_set()).prop_map(
        |(vehicle, at, decision, predicted)| TeammateReport {
            vehicle,
            at,
            decision,
            predicted,
        },
    )
}

fn hvec<T: Clone, const N: usize>(v: Vec<T>) -> heapless::Vec<T, N> {
    heapless::Vec::from_slice(&v).unwrap()
}

/// Inputs with up to `perceived` and `incidents` reports.
fn input_up_to(perceived: usize, incidents: usize) -> impl Strategy<Value = VehicleInput> {
    (
        any::<u16>(),
        position(),
        vec(report(), 0..=perceived),
        vec(report(), 0..=incidents),
        vec(teammate(), 0..=7),
        uniform32(any::<u32>()).prop_map(AssignmentSet),
    )
        .prop_map(
            |(t, position, perceived, incidents, teammates, finished)| VehicleInput {
                t,
                position,
                perceived: hvec(perceived),
                incidents: hvec(incidents),
                teammates: hvec(teammates),
                finished,
            },
        )
}

fn input() -> impl Strategy<Value = VehicleInput> {
    input_up_to(8, 16)
}

fn output() -> impl Strategy<Value = VehicleOutput> {
    let reason = prop_oneof![
        Just(DecisionReason::Policy),
        Just(DecisionReason::StaleInput),
        Just(DecisionReason::InvalidInput),
        Just(DecisionReason::OverBudget),
        Just(DecisionReason::Delivering),
    ];
    (
        any::<u16>(),
        option::of(action()),
        option::of(node_id()),
        reason,
        node_set(),
        vec(report(), 0..=16),
    )
        .prop_map(
            |(t, decision, next, reason, predicted, changes)| VehicleOutput {
                t,
                decision,
                next,
                reason,
                predicted,
                changes: hvec(changes),
            },
        )
}

fn header_of(kind: FrameKind) -> impl Strategy<Value = Header> {
    (any::<u8>(), any::<u32>()).prop_map(move |(vehicle, seq)| Header { kind, vehicle, seq })
}

/// A message with the header of its kind.
#[derive(Clone, Debug)]
enum Message {
    Input(Header, Box<VehicleInput>),
    Output(Header, Box<VehicleOutput>),
}

fn message() -> impl Strategy<Value = Message> {
    prop_oneof![
        (header_of(FrameKind::Input), input()).prop_map(|(h, m)| Message::Input(h, Box::new(m))),
        (header_of(FrameKind::Output), output()).prop_map(|(h, m)| Message::Output(h, Box::new(m))),
    ]
}

fn weights() -> impl Strategy<Value = GruWeights> {
    let kind = prop_oneof![
        Just(WeightKind::Untrained),
        Just(WeightKind::Imitation),
        Just(WeightKind::Trained)
    ];
    let provenance = (
        kind,
        any::<u64>(),
        any::<u32>(),
        any::<u32>(),
        "[0-9a-f]{0,40}",
        "[ -~]{0,96}",
    )
        .prop_map(
            |(kind, seed, episodes, wall_seconds, commit, note)| Provenance {
                kind,
                seed,
                episodes,
                wall_seconds,
                commit: heapless::String::try_from(commit.as_str()).unwrap(),
                note: heapless::String::try_from(note.as_str()).unwrap(),
            },
        );
    let scale = 1e-6f32..1e6f32;
    let quantization = (scale.clone(), scale.clone(), scale.clone(), scale.clone()).prop_map(
        |(input, input_weights, recurrent_weights, head)| GruQuantization {
            input,
            input_weights,
            recurrent_weights,
            head,
        },
    );
    (
        (provenance, quantization, 1e-3f32..0.999f32, scale),
        uniform12(uniform4(any::<i8>())),
        uniform12(uniform4(any::<i8>())),
        uniform12(any::<i32>()),
        uniform12(any::<i32>()),
        uniform4(any::<i8>()),
        any::<i32>(),
    )
        .prop_map(
            |(
                (provenance, quantization, threshold, assets_scale),
                input_weights,
                recurrent_weights,
                input_bias,
                recurrent_bias,
                head,
                head_bias,
            )| GruWeights {
                provenance,
                quantization,
                threshold,
                assets_scale,
                input_weights,
                recurrent_weights,
                input_bias,
                recurrent_bias,
                head,
                head_bias,
            },
        )
}

// ---------------------------------------------------------------------------
// Helpers

fn encode<T: Serialize + ?Sized>(header: Header, message: &T) -> Vec<u8> {
    let mut out = vec![0u8; MAX_FRAME];
    let n = frame::encode(header, message, &mut out).unwrap();
    out.truncate(n);
    out
}

fn encode_cobs<T: Serialize + ?Sized>(header: Header, message: &T) -> Vec<u8> {
    let mut scratch = vec![0u8; MAX_FRAME];
    let mut out = vec![0u8; MAX_ENCODED];
    let n = frame::encode_cobs(header, message, &mut scratch, &mut out).unwrap();
    out.truncate(n);
    out
}

/// [`frame::encode_cobs_in_place`] of `message` into a buffer of
/// `in_place_len` + `extra` bytes gives [`frame::encode_cobs`]'s bytes, and
/// one byte shorter than those is refused.
fn stuffs_in_place<T: Serialize + ?Sized>(
    header: Header,
    message: &T,
    extra: usize,
) -> Result<(), TestCaseError> {
    let raw = encode(header, message);
    let wire = encode_cobs(header, message);
    let mut buf = vec![0xa5u8; frame::in_place_len(raw.len() - HEADER_LEN - CRC_LEN) + extra];
    let n = frame::encode_cobs_in_place(header, message, &mut buf);
    prop_assert_eq!(n.map(|n| buf[..n].to_vec()), Ok(wire.clone()));
    let mut short = vec![0u8; wire.len() - 1];
    prop_assert_eq!(
        frame::encode_cobs_in_place(header, message, &mut short),
        Err(FrameError::TooLarge)
    );
    Ok(())
}

impl Message {
    fn header(&self) -> Header {
        match self {
            Message::Input(h, _) | Message::Output(h, _) => *h,
        }
    }

    fn raw(&self) -> Vec<u8> {
        match self {
            Message::Input(h, m) => encode(*h, m.as_ref()),
            Message::Output(h, m) => encode(*h, m.as_ref()),
        }
    }

    fn cobs(&self) -> Vec<u8> {
        match self {
            Message::Input(h, m) => encode_cobs(*h, m.as_ref()),
            Message::Output(h, m) => encode_cobs(*h, m.as_ref()),
        }
    }

    /// Decodes a raw frame as this message's type; the header and the
    /// re-encoded frame on success.
    fn decode(&self, bytes: &[u8]) -> Result<(Header, Vec<u8>), FrameError> {
        match self {
            Message::Input(..) => {
                frame::decode::<VehicleInput>(bytes).map(|(h, m)| (h, encode(h, &m)))
            }
            Message::Output(..) => {
                frame::decode::<VehicleOutput>(bytes).map(|(h, m)| (h, encode(h, &m)))
            }
        }
    }

    fn decode_cobs(&self, bytes: &[u8]) -> Result<(Header, Vec<u8>), FrameError> {
        let mut scratch = vec![0u8; MAX_FRAME];
        match self {
            Message::Input(..) => frame::decode_cobs::<VehicleInput>(bytes, &mut scratch)
                .map(|(h, m)| (h, encode(h, &m))),
            Message::Output(..) => frame::decode_cobs::<VehicleOutput>(bytes, &mut scratch)
                .map(|(h, m)| (h, encode(h, &m))),
        }
    }
}

/// Decodes `bytes` as a raw frame of `T`; if that succeeds, the message must
/// re-encode and decode to the same header and message (compared through its
/// encoding, so a NaN severity compares equal to itself).
fn decode_round_trips<T: Serialize + DeserializeOwned>(bytes: &[u8]) {
    if let Ok((header, message)) = frame::decode::<T>(bytes) {
        let mut out = vec![0u8; MAX_FRAME];
        let Ok(n) = frame::encode(header, &message, &mut out) else {
            // Only a frame whose payload is over MAX_PAYLOAD may not re-encode.
            assert!(bytes.len() > MAX_FRAME);
            return;
        };
        let (header2, message2) = frame::decode::<T>(&out[..n]).unwrap();
        assert_eq!(header2, header);
        assert_eq!(encode(header2, &message2), &out[..n]);
    }
}

fn decode_cobs_round_trips<T: Serialize + DeserializeOwned>(bytes: &[u8]) {
    let mut scratch = vec![0u8; MAX_FRAME];
    if let Ok((header, message)) = frame::decode_cobs::<T>(bytes, &mut scratch) {
        let wire = encode_cobs(header, &message);
        let (header2, message2) = frame::decode_cobs::<T>(&wire, &mut scratch).unwrap();
        assert_eq!(header2, header);
        assert_eq!(encode(header2, &message2), encode(header, &message));
    }
}

/// `bytes[..7]` as version, kind, vehicle and sequence, the rest as the
/// payload, with the right length and CRC: gets past the checksum to the
/// payload decoder.
fn reseal_frame(bytes: &[u8]) -> Option<Vec<u8>> {
    let head = bytes.get(..HEADER_LEN - 2)?;
    let payload = bytes.get(HEADER_LEN - 2..)?;
    let length = u16::try_from(payload.len()).ok()?;
    let mut out = head.to_vec();
    out.extend_from_slice(&length.to_le_bytes());
    out.extend_from_slice(payload);
    let crc = CRC.checksum(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Some(out)
}

/// Replaces the CRC at the end of a frame or weight file by the right one.
fn fix_crc(bytes: &mut [u8]) {
    let end = bytes.len() - CRC_LEN;
    let crc = CRC.checksum(&bytes[..end]);
    bytes[end..].copy_from_slice(&crc.to_le_bytes());
}

fn seal_weights(body: &[u8]) -> Vec<u8> {
    let mut out = body.to_vec();
    out.extend_from_slice(&CRC.checksum(body).to_le_bytes());
    out
}

fn weight_file(w: &GruWeights) -> Vec<u8> {
    let mut out = vec![0u8; WEIGHT_BUF];
    let n = w.to_bytes(&mut out).unwrap();
    out.truncate(n);
    out
}

/// Loads `bytes`; if that succeeds, the weights must write back and load
/// again unchanged.
fn weights_round_trip(bytes: &[u8]) {
    match GruWeights::from_bytes(bytes) {
        Ok(w) => {
            let file = weight_file(&w);
            assert_eq!(GruWeights::from_bytes(&file).unwrap(), w);
        }
        Err(e) => assert_ne!(e, WeightError::BufferTooSmall),
    }
}

/// Every decoder on `bytes`, as a frame and as a stream of frames.
fn all_frame_decoders(bytes: &[u8]) {
    decode_round_trips::<VehicleInput>(bytes);
    decode_round_trips::<VehicleOutput>(bytes);
    decode_cobs_round_trips::<VehicleInput>(bytes);
    decode_cobs_round_trips::<VehicleOutput>(bytes);
    let vehicle = bytes.first().copied().unwrap_or(0);
    let mut scratch = vec![0u8; MAX_FRAME];
    let mut rx_in = Receiver::new(FrameKind::Input, vehicle);
    let mut rx_out = Receiver::new(FrameKind::Output, vehicle);
    let mut place = VehicleInput::empty();
    for chunk in bytes.split(|b| *b == 0) {
        let _ = rx_in.receive_cobs_into(&mut chunk.to_vec(), &mut place);
        let _ = rx_in.receive_cobs::<VehicleInput>(chunk, &mut scratch);
        let _ = rx_out.receive_cobs::<VehicleOutput>(chunk, &mut scratch);
        let _ = rx_in.receive::<VehicleInput>(chunk);
        let _ = rx_out.receive::<VehicleOutput>(chunk);
    }
}

// ---------------------------------------------------------------------------
// Properties

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn arbitrary_bytes_never_panic_the_frame_decoders(
        bytes in vec(any::<u8>(), 0..2 * MAX_FRAME),
    ) {
        all_frame_decoders(&bytes);
        if let Some(sealed) = reseal_frame(&bytes) {
            decode_round_trips::<VehicleInput>(&sealed);
            decode_round_trips::<VehicleOutput>(&sealed);
        }
    }

    #[test]
    fn short_arbitrary_bytes_never_panic_the_frame_decoders(
        bytes in vec(any::<u8>(), 0..64),
    ) {
        all_frame_decoders(&bytes);
        if let Some(sealed) = reseal_frame(&bytes) {
            decode_round_trips::<VehicleInput>(&sealed);
            decode_round_trips::<VehicleOutput>(&sealed);
        }
    }

    /// A valid frame with its payload damaged and its CRC fixed up reaches the
    /// payload decoder: no panic, and whatever decodes round-trips.
    #[test]
    fn damaged_payloads_behind_a_valid_crc_never_panic(
        m in message(),
        edits in vec((any::<Index>(), any::<u8>()), 1..8),
    ) {
        let mut raw = m.raw();
        let payload = raw.len() - HEADER_LEN - CRC_LEN;
        if payload > 0 {
            for (at, byte) in edits {
                raw[HEADER_LEN + at.index(payload)] = byte;
            }
        }
        fix_crc(&mut raw);
        decode_round_trips::<VehicleInput>(&raw);
        decode_round_trips::<VehicleOutput>(&raw);
    }

    /// In place, a piece decodes to what it decodes to with a scratch of
    /// a frame's size: pieces of arbitrary bytes (with and without their
    /// delimiter) and whole frames.
    #[test]
    fn unstuffing_in_place_equals_unstuffing(
        bytes in vec(any::<u8>(), 0..2 * MAX_FRAME),
        m in message(),
    ) {
        let wire = m.cobs();
        let pieces = bytes
            .split_inclusive(|b| *b == 0)
            .chain(bytes.split(|b| *b == 0))
            .chain([&wire[..], &wire[..wire.len() - 1]]);
        let mut scratch = vec![0u8; MAX_FRAME];
        for piece in pieces {
            let apart = frame::unstuff(piece, &mut scratch).map(<[u8]>::to_vec);
            let mut own = piece.to_vec();
            let in_place = frame::unstuff_in_place(&mut own).map(<[u8]>::to_vec);
            match (&apart, &in_place) {
                (Ok(a), Ok(b)) => prop_assert_eq!(a, b),
                (Err(FrameError::TooLarge), Err(_)) | (Err(_), Err(FrameError::TooLarge)) => {}
                (Err(a), Err(b)) => prop_assert_eq!(a, b),
                _ => prop_assert!(false, "{:?} apart, {:?} in place", apart, in_place),
            }
        }
    }

    /// Stuffed in one buffer, a frame has the bytes stuffing it apart gives:
    /// protocol messages, and byte strings with long runs free of 0x00 (COBS
    /// blocks of 254 and their edge cases), in a buffer of `in_place_len`
    /// bytes or longer; a buffer shorter than the encoding is refused.
    #[test]
    fn stuffing_in_place_equals_stuffing(
        m in message(),
        bytes in vec(prop_oneof![1 => Just(0u8), 30 => 1u8..=255], 0..1200),
        extra in 0usize..600,
    ) {
        let h = m.header();
        match &m {
            Message::Input(_, x) => stuffs_in_place(h, x.as_ref(), extra)?,
            Message::Output(_, x) => stuffs_in_place(h, x.as_ref(), extra)?,
        }
        stuffs_in_place(h, bytes.as_slice(), extra)?;
    }

    #[test]
    fn valid_frames_round_trip_raw_and_cobs(m in message()) {
        let raw = m.raw();
        prop_assert_eq!(m.decode(&raw), Ok((m.header(), raw.clone())));
        let wire = m.cobs();
        prop_assert_eq!(wire.last(), Some(&0));
        prop_assert!(!wire[..wire.len() - 1].contains(&0));
        prop_assert_eq!(m.decode_cobs(&wire), Ok((m.header(), raw.clone())));
        // The delimiter is optional.
        prop_assert_eq!(m.decode_cobs(&wire[..wire.len() - 1]), Ok((m.header(), raw)));
    }

    /// Messages up to full capacity: encode either fits them in a frame
    /// (and they round-trip) or says `TooLarge`, exactly when the payload
    /// would be over `MAX_PAYLOAD`.
    #[test]
    fn full_messages_encode_or_are_too_large(
        header in header_of(FrameKind::Input),
        m in input_up_to(64, 256),
    ) {
        let mut big = vec![0u8; 1 << 16];
        let payload = postcard::to_slice(&m, &mut big).unwrap().len();
        let mut out = vec![0u8; MAX_FRAME];
        match frame::encode(header, &m, &mut out) {
            Ok(n) => {
                prop_assert!(payload <= MAX_PAYLOAD);
                prop_assert_eq!(n, HEADER_LEN + payload + CRC_LEN);
                let (h, back) = frame::decode::<VehicleInput>(&out[..n]).unwrap();
                prop_assert_eq!(h, header);
                prop_assert_eq!(encode(h, &back), &out[..n]);
            }
            Err(e) => {
                prop_assert_eq!(e, FrameError::TooLarge);
                prop_assert!(payload > MAX_PAYLOAD);
            }
        }
    }

    #[test]
    fn a_flipped_byte_is_rejected(m in message(), at in any::<Index>(), mask in 1u8..) {
        let mut raw = m.raw();
        let i = at.index(raw.len());
        raw[i] ^= mask;
        prop_assert!(m.decode(&raw).is_err(), "raw flip at {} accepted", i);
        let mut wire = m.cobs();
        let i = at.index(wire.len());
        wire[i] ^= mask;
        prop_assert!(m.decode_cobs(&wire).is_err(), "COBS flip at {} accepted", i);
    }

    #[test]
    fn a_truncated_frame_is_rejected(m in message(), at in any::<Index>()) {
        let raw = m.raw();
        let cut = at.index(raw.len());
        prop_assert_eq!(
            m.decode(&raw[..cut]),
            Err(FrameError::Truncated { len: cut })
        );
        let wire = m.cobs();
        // Without its delimiter a whole frame is still accepted, so cut at
        // least one byte of the encoding.
        let cut = at.index(wire.len() - 1);
        prop_assert!(m.decode_cobs(&wire[..cut]).is_err(), "COBS cut at {} accepted", cut);
    }

    #[test]
    fn an_extra_byte_is_rejected(m in message(), at in any::<Index>(), extra in any::<u8>()) {
        let raw = m.raw();
        let mut longer = raw.clone();
        longer.push(extra);
        prop_assert_eq!(
            m.decode(&longer),
            Err(FrameError::TrailingBytes { len: raw.len() + 1 })
        );
        let mut inserted = raw.clone();
        let i = at.index(raw.len() + 1);
        inserted.insert(i, extra);
        prop_assert!(m.decode(&inserted).is_err(), "byte inserted at {} accepted", i);
        // In the COBS encoding, before the delimiter.
        let wire = m.cobs();
        let mut inserted = wire.clone();
        let i = at.index(wire.len());
        inserted.insert(i, extra);
        prop_assert!(m.decode_cobs(&inserted).is_err(), "COBS byte inserted at {} accepted", i);
    }

    #[test]
    fn a_receiver_refuses_repeated_and_older_frames(
        first in header_of(FrameKind::Input),
        m in input(),
        back in 1u32..=1 << 31,
        ahead in 1u32..1 << 31,
    ) {
        let frame = |seq: u32| encode(Header { seq, ..first }, &m);
        let cobs = |seq: u32| encode_cobs(Header { seq, ..first }, &m);
        let older = first.seq.wrapping_sub(back);
        let newer = first.seq.wrapping_add(ahead);

        let mut rx = Receiver::new(FrameKind::Input, first.vehicle);
        prop_assert_eq!(rx.receive::<VehicleInput>(&frame(first.seq)).map(|r| r.1), Ok(0));
        prop_assert_eq!(
            rx.receive::<VehicleInput>(&frame(first.seq)).map(|r| r.1),
            Err(FrameError::Repeated { seq: first.seq })
        );
        prop_assert_eq!(
            rx.receive::<VehicleInput>(&frame(older)).map(|r| r.1),
            Err(FrameError::Reordered { last: first.seq, found: older })
        );
        prop_assert_eq!(rx.receive::<VehicleInput>(&frame(newer)).map(|r| r.1), Ok(ahead - 1));
        prop_assert_eq!(
            rx.receive::<VehicleInput>(&frame(first.seq)).map(|r| r.1),
            Err(FrameError::Reordered { last: newer, found: first.seq })
        );

        let mut scratch = vec![0u8; MAX_FRAME];
        let mut rx = Receiver::new(FrameKind::Input, first.vehicle);
        let mut receive = |seq: u32| {
            rx.receive_cobs::<VehicleInput>(&cobs(seq), &mut scratch).map(|r| r.1)
        };
        prop_assert_eq!(receive(first.seq), Ok(0));
        prop_assert_eq!(receive(first.seq), Err(FrameError::Repeated { seq: first.seq }));
        prop_assert_eq!(
            receive(older),
            Err(FrameError::Reordered { last: first.seq, found: older })
        );
        prop_assert_eq!(receive(newer), Ok(ahead - 1));
    }

    /// A stream of sequence numbers: the receiver accepts exactly the ones
    /// ahead of the last accepted (by less than 2^31) and names the others.
    #[test]
    fn a_receiver_follows_the_sequence_rule(
        vehicle in any::<u8>(),
        m in output(),
        seqs in vec(prop_oneof![any::<u32>(), 0u32..8, (u32::MAX - 8)..=u32::MAX], 1..24),
    ) {
        let mut rx = Receiver::new(FrameKind::Output, vehicle);
        let mut last: Option<u32> = None;
        for seq in seqs {
            let header = Header { kind: FrameKind::Output, vehicle, seq };
            let want = match last {
                None => Ok(0),
                Some(l) if l == seq => Err(FrameError::Repeated { seq }),
                Some(l) if seq.wrapping_sub(l) > i32::MAX as u32 => {
                    Err(FrameError::Reordered { last: l, found: seq })
                }
                Some(l) => Ok(seq.wrapping_sub(l) - 1),
            };
            let got = rx.receive::<VehicleOutput>(&encode(header, &m)).map(|r| r.1);
            prop_assert_eq!(got, want);
            if got.is_ok() {
                last = Some(seq);
            }
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic_the_weight_loader(bytes in vec(any::<u8>(), 0..600)) {
        weights_round_trip(&bytes);
        weights_round_trip(&seal_weights(&bytes));
    }

    /// The default file with bytes of its record changed and its CRC fixed
    /// up reaches the record decoder and the parameter checks.
    #[test]
    fn damaged_weight_records_behind_a_valid_crc_never_panic(
        edits in vec((any::<Index>(), any::<u8>()), 1..8),
    ) {
        let mut file = DEFAULT_GRU.to_vec();
        let body = file.len() - 4;
        for (at, byte) in edits {
            file[at.index(body)] = byte;
        }
        fix_crc(&mut file);
        weights_round_trip(&file);
    }

    #[test]
    fn valid_weights_round_trip(w in weights()) {
        let file = weight_file(&w);
        prop_assert_eq!(GruWeights::from_bytes(&file), Ok(w));
    }

    #[test]
    fn a_weight_file_with_a_flipped_byte_is_rejected(
        w in weights(),
        at in any::<Index>(),
        mask in 1u8..,
    ) {
        for valid in [DEFAULT_GRU.to_vec(), weight_file(&w)] {
            let mut bad = valid.clone();
            let i = at.index(bad.len());
            bad[i] ^= mask;
            prop_assert_eq!(
                GruWeights::from_bytes(&bad),
                Err(WeightError::BadChecksum),
                "flip at {} accepted", i
            );
        }
    }

    #[test]
    fn a_truncated_or_extended_weight_file_is_rejected(
        w in weights(),
        at in any::<Index>(),
        extra in any::<u8>(),
    ) {
        for valid in [DEFAULT_GRU.to_vec(), weight_file(&w)] {
            let cut = at.index(valid.len());
            prop_assert!(GruWeights::from_bytes(&valid[..cut]).is_err(), "cut at {} accepted", cut);
            let mut longer = valid.clone();
            longer.push(extra);
            prop_assert!(GruWeights::from_bytes(&longer).is_err(), "extra byte accepted");
        }
    }
}

#[test]
fn the_default_weights_load_and_round_trip() {
    let w = GruWeights::from_bytes(DEFAULT_GRU).unwrap();
    assert_eq!(GruWeights::from_bytes(&weight_file(&w)).unwrap(), w);
}

/// A COBS frame that decodes to more than `MAX_FRAME` bytes does not fit
/// the scratch buffer: `TooLarge`, not a panic.
#[test]
fn an_oversized_cobs_frame_is_too_large() {
    let mut wire = Vec::new();
    for _ in 0..30 {
        wire.push(0xFF);
        wire.extend([0x01; 254]);
    }
    wire.push(0);
    let mut scratch = vec![0u8; MAX_FRAME];
    assert_eq!(
        frame::decode_cobs::<VehicleInput>(&wire, &mut scratch).unwrap_err(),
        FrameError::TooLarge
    );
    let mut rx = Receiver::new(FrameKind::Input, 0);
    assert_eq!(
        rx.receive_cobs::<VehicleInput>(&wire, &mut scratch)
            .unwrap_err(),
        FrameError::TooLarge
    );
}

/// Every truncation and every single-bit flip of the default weight file.
#[test]
fn every_cut_and_bit_flip_of_the_default_weights_is_rejected() {
    for cut in 0..DEFAULT_GRU.len() {
        assert!(GruWeights::from_bytes(&DEFAULT_GRU[..cut]).is_err());
    }
    for i in 0..DEFAULT_GRU.len() {
        for bit in 0..8 {
            let mut bad = DEFAULT_GRU.to_vec();
            bad[i] ^= 1 << bit;
            assert_eq!(
                GruWeights::from_bytes(&bad),
                Err(WeightError::BadChecksum),
                "flip of bit {bit} of byte {i} accepted"
            );
        }
    }
}

// ---------------------------------------------------------------------------
// Seed corpus of the fuzzers

fn sample_input() -> VehicleInput {
    let report = |node: u16, state, severity, assets, seen_at| NodeReport {
        node: NodeId(node),
        state,
        severity,
        assets,
        seen_at,
    };
    let perceived = [
        report(3, NodeState::Incident, 4.5, 100, 7),
        report(4, NodeState::Normal, 0.0, 20, 7),
        report(300, NodeState::Scrapped, 12.0, 0, 6),
    ];
    let mut predicted = NodeSet::default();
    predicted.insert(NodeId(5));
    predicted.insert(NodeId(200));
    let mut finished = AssignmentSet::default();
    finished.insert(0);
    finished.insert(999);
    VehicleInput {
        t: 7,
        position: Position {
            at: NodeId(2),
            heading: Some(NodeId(3)),
            travelled: 1,
            load: 0,
            work_done: 0,
            current: Some(Action {
                target: NodeId(3),
                kind: ActionKind::Rescue,
            }),
        },
        perceived: hvec(perceived.to_vec()),
        incidents: hvec(vec![perceived[0], perceived[2]]),
        teammates: hvec(vec![TeammateReport {
            vehicle: 1,
            at: NodeId(9),
            decision: Some(Action {
                target: NodeId(5),
                kind: ActionKind::Salvage,
            }),
            predicted,
        }]),
        finished,
    }
}

fn sample_output() -> VehicleOutput {
    let mut predicted = NodeSet::default();
    predicted.insert(NodeId(3));
    VehicleOutput {
        t: 8,
        decision: Some(Action {
            target: NodeId(3),
            kind: ActionKind::Serve,
        }),
        next: Some(NodeId(3)),
        reason: DecisionReason::Policy,
        predicted,
        changes: hvec(vec![NodeReport {
            node: NodeId(3),
            state: NodeState::Incident,
            severity: f32::NAN,
            assets: 100,
            seen_at: 8,
        }]),
    }
}

/// Writes `runtime/fuzz/seeds/{frame_decode,weights_load}/`: valid frames
/// (raw, COBS, streams with a replay and a reorder, bodies for the resealed
/// path) and valid weight files. Run with
/// `cargo test -p runtime --test decoders -- --ignored write_fuzz_seed_corpus`.
#[test]
#[ignore = "writes the fuzz seed corpus"]
fn write_fuzz_seed_corpus() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds");
    let write = |target: &str, name: &str, bytes: &[u8]| {
        let dir = root.join(target);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(name), bytes).unwrap();
    };
    let vehicle = 2;
    let input_header = |seq| Header {
        kind: FrameKind::Input,
        vehicle,
        seq,
    };
    let output_header = |seq| Header {
        kind: FrameKind::Output,
        vehicle,
        seq,
    };
    let input = sample_input();
    let output = sample_output();
    let empty_input = VehicleInput {
        perceived: heapless::Vec::new(),
        incidents: heapless::Vec::new(),
        teammates: heapless::Vec::new(),
        ..input.clone()
    };

    let t = "frame_decode";
    write(t, "input_raw", &encode(input_header(41), &input));
    write(t, "input_empty_raw", &encode(input_header(0), &empty_input));
    write(t, "output_raw", &encode(output_header(7), &output));
    write(t, "input_cobs", &encode_cobs(input_header(42), &input));
    write(
        t,
        "output_cobs",
        &encode_cobs(output_header(u32::MAX), &output),
    );
    // Bodies for the resealed path: header bytes 0..7, then the payload.
    for (name, raw) in [
        ("input_body", encode(input_header(5), &input)),
        ("output_body", encode(output_header(5), &output)),
    ] {
        let mut body = raw[..HEADER_LEN - 2].to_vec();
        body.extend_from_slice(&raw[HEADER_LEN..raw.len() - CRC_LEN]);
        write(t, name, &body);
    }
    // Streams: the receiver's vehicle, then COBS frames (inputs and outputs,
    // a replay, a reorder, a counter wrap).
    let mut stream = vec![vehicle];
    for seq in [1, 2, 2, 1, 5] {
        stream.extend(encode_cobs(input_header(seq), &input));
    }
    for seq in [u32::MAX, 0, 0] {
        stream.extend(encode_cobs(output_header(seq), &output));
    }
    write(t, "cobs_stream", &stream);
    // The receiver's vehicle, then u16-length-prefixed raw input frames.
    let mut stream = vec![vehicle];
    for seq in [10, 10, 13, 12] {
        let raw = encode(input_header(seq), &empty_input);
        stream.extend_from_slice(&u16::try_from(raw.len()).unwrap().to_le_bytes());
        stream.extend(raw);
    }
    write(t, "raw_stream", &stream);

    let t = "weights_load";
    write(t, "default_gru", DEFAULT_GRU);
    // The record without its CRC, for the resealed path.
    write(t, "default_gru_body", &DEFAULT_GRU[..DEFAULT_GRU.len() - 4]);
    let mut w = GruWeights::from_bytes(DEFAULT_GRU).unwrap();
    w.provenance.kind = WeightKind::Trained;
    w.provenance.seed = u64::MAX;
    w.provenance.note = heapless::String::try_from("seed corpus").unwrap();
    w.threshold = 0.25;
    w.head_bias = i32::MIN;
    write(t, "edited_gru", &weight_file(&w));
}

/// `docs/PROTOCOL.md`: an `Action` is its target (a u16 varint) then its
/// kind's variant index; guard is variant 3.
#[test]
fn a_guard_action_has_the_documented_bytes() {
    let guard = Action {
        target: NodeId(300),
        kind: ActionKind::Guard,
    };
    let mut buffer = [0u8; 8];
    let bytes = postcard::to_slice(&guard, &mut buffer).unwrap();
    assert_eq!(bytes, &[0xac, 0x02, 0x03]);
    let back: Action = postcard::from_bytes(bytes).unwrap();
    assert_eq!(back, guard);
    // No fifth kind: index 4 does not decode.
    assert!(postcard::from_bytes::<Action>(&[0xac, 0x02, 0x04]).is_err());
}
