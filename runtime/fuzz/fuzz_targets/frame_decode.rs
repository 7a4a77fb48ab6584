//! Fuzzes the frame decoders: `frame::decode`, `frame::decode_cobs` and a
//! `frame::Receiver` fed a sequence of frames split from the input.
//!
//! Any panic is a bug (the runtime promises none on any input). When a
//! decode succeeds the message is re-encoded and must decode back to the same
//! header and message (compared through its encoding, so a NaN severity
//! compares equal to itself); with the `canonical` feature the re-encoding
//! must also equal the input byte for byte.
//!
//! The input is used four ways:
//! 1. as a raw frame, for both message types;
//! 2. as a COBS-encoded frame, for both message types;
//! 3. resealed: bytes 0..7 are a header, the rest a payload; the length and
//!    CRC are filled in so the fuzzer reaches the payload decoder behind the
//!    checksum;
//! 4. as a stream: byte 0 is the receiver's vehicle, the rest is split on
//!    0x00 into COBS frames for a `Receiver` of each kind, and read as
//!    `u16`-length-prefixed raw frames for a raw `Receiver`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use runtime::frame::{
    self, CRC_LEN, FrameError, FrameKind, HEADER_LEN, Header, MAX_ENCODED, MAX_FRAME, Receiver,
};
use runtime::message::{VehicleInput, VehicleOutput};
use serde::Serialize;
use serde::de::DeserializeOwned;

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR);

fuzz_target!(|data: &[u8]| {
    raw_round_trip::<VehicleInput>(data);
    raw_round_trip::<VehicleOutput>(data);
    cobs_round_trip::<VehicleInput>(data);
    cobs_round_trip::<VehicleOutput>(data);
    if let Some(sealed) = reseal(data) {
        raw_round_trip::<VehicleInput>(&sealed);
        raw_round_trip::<VehicleOutput>(&sealed);
    }
    stream(data);
});

/// Raw-encodes `message`; `None` if it does not fit in a frame.
fn encode<T: Serialize>(header: Header, message: &T) -> Option<Vec<u8>> {
    let mut out = vec![0u8; MAX_FRAME];
    match frame::encode(header, message, &mut out) {
        Ok(n) => {
            out.truncate(n);
            Some(out)
        }
        Err(FrameError::TooLarge) => None,
        Err(e) => panic!("encode failed with {e:?}"),
    }
}

fn raw_round_trip<T: Serialize + DeserializeOwned>(data: &[u8]) {
    let Ok((header, message)) = frame::decode::<T>(data) else {
        return;
    };
    // A frame may carry a payload longer than MAX_PAYLOAD (the length field
    // is a u16), which `encode` refuses; such a message cannot round trip.
    let Some(again) = encode(header, &message) else {
        assert!(
            data.len() > MAX_FRAME,
            "a decoded message of a {}-byte frame does not re-encode",
            data.len()
        );
        return;
    };
    let (header2, message2) = frame::decode::<T>(&again).expect("a re-encoded frame must decode");
    assert_eq!(header2, header, "header changed in the round trip");
    let twice = encode(header2, &message2).expect("re-encodes again");
    assert_eq!(again, twice, "message changed in the round trip");
    if cfg!(feature = "canonical") {
        assert_eq!(again, data, "decode accepted a non-canonical frame");
    }
}

fn cobs_round_trip<T: Serialize + DeserializeOwned>(data: &[u8]) {
    let mut scratch = vec![0u8; MAX_FRAME];
    let Ok((header, message)) = frame::decode_cobs::<T>(data, &mut scratch) else {
        return;
    };
    let mut wire = vec![0u8; MAX_ENCODED];
    let n = frame::encode_cobs(header, &message, &mut scratch, &mut wire)
        .expect("a message that fits the scratch buffer re-encodes");
    let wire = wire
        .get(..n)
        .expect("encode_cobs returns a length within `out`");
    assert_eq!(wire.last(), Some(&0), "encoded frame ends with 0x00");
    let (header2, message2) =
        frame::decode_cobs::<T>(wire, &mut scratch).expect("a re-encoded frame must decode");
    assert_eq!(header2, header, "header changed in the round trip");
    let raw = encode(header, &message).expect("fits");
    let raw2 = encode(header2, &message2).expect("fits");
    assert_eq!(raw, raw2, "message changed in the round trip");
    if cfg!(feature = "canonical") {
        let body = wire.split_last().map(|(_, b)| b);
        assert!(
            wire == data || body == Some(data),
            "decode_cobs accepted a non-canonical frame"
        );
    }
}

/// `data[..7]` as version, kind, vehicle and sequence, the rest as payload,
/// with a correct length and CRC.
fn reseal(data: &[u8]) -> Option<Vec<u8>> {
    let head = data.get(..HEADER_LEN - 2)?;
    let payload = data.get(HEADER_LEN - 2..)?;
    let length = u16::try_from(payload.len()).ok()?;
    let mut frame = Vec::with_capacity(HEADER_LEN + payload.len() + CRC_LEN);
    frame.extend_from_slice(head);
    frame.extend_from_slice(&length.to_le_bytes());
    frame.extend_from_slice(payload);
    let crc = CRC.checksum(&frame);
    frame.extend_from_slice(&crc.to_le_bytes());
    Some(frame)
}

/// What a receiver of `kind` frames for `vehicle`, whose last accepted
/// sequence number is `last`, must answer to a frame with `header`.
fn expected(
    kind: FrameKind,
    vehicle: u8,
    last: Option<u32>,
    header: Header,
) -> Result<u32, FrameError> {
    if header.kind != kind {
        return Err(FrameError::WrongKind {
            expected: kind,
            found: header.kind,
        });
    }
    if header.vehicle != vehicle {
        return Err(FrameError::WrongVehicle {
            expected: vehicle,
            found: header.vehicle,
        });
    }
    let seq = header.seq;
    match last {
        None => Ok(0),
        Some(last) if seq == last => Err(FrameError::Repeated { seq }),
        Some(last) => {
            let ahead = seq.wrapping_sub(last);
            if ahead > i32::MAX as u32 {
                Err(FrameError::Reordered { last, found: seq })
            } else {
                Ok(ahead - 1)
            }
        }
    }
}

/// A receiver and the sequence number it must have accepted last.
struct Checked {
    rx: Receiver,
    kind: FrameKind,
    vehicle: u8,
    last: Option<u32>,
}

impl Checked {
    fn new(kind: FrameKind, vehicle: u8) -> Self {
        Self {
            rx: Receiver::new(kind, vehicle),
            kind,
            vehicle,
            last: None,
        }
    }

    /// Feeds one frame (COBS or raw) and checks the answer against the
    /// model; a frame that was accepted must then be refused as repeated.
    fn feed<T: DeserializeOwned>(&mut self, frame: &[u8], cobs: bool) {
        let mut scratch = vec![0u8; MAX_FRAME];
        // The receiver's order: frame checks, then kind and vehicle, then the
        // payload, then the sequence counter.
        let raw = if cobs {
            frame::unstuff(frame, &mut scratch).map(<[u8]>::to_vec)
        } else {
            Ok(frame.to_vec())
        };
        let want = raw.and_then(|raw| {
            let (header, _) = frame::parse(&raw)?;
            let for_us = expected(self.kind, self.vehicle, None, header);
            if let Err(e) = for_us {
                return Err(e);
            }
            frame::decode::<T>(&raw)?;
            expected(self.kind, self.vehicle, self.last, header).map(|lost| (header.seq, lost))
        });
        let mut receive = |rx: &mut Receiver| {
            if cobs {
                rx.receive_cobs::<T>(frame, &mut scratch)
                    .map(|(_, lost)| lost)
            } else {
                rx.receive::<T>(frame).map(|(_, lost)| lost)
            }
        };
        let got = receive(&mut self.rx);
        assert_eq!(got, want.map(|(_, lost)| lost), "receiver answer");
        if let Ok((seq, _)) = want {
            self.last = Some(seq);
            assert_eq!(
                receive(&mut self.rx),
                Err(FrameError::Repeated { seq }),
                "a replayed frame must be refused"
            );
        }
    }
}

fn stream(data: &[u8]) {
    let Some((&vehicle, rest)) = data.split_first() else {
        return;
    };
    let mut inputs = Checked::new(FrameKind::Input, vehicle);
    let mut outputs = Checked::new(FrameKind::Output, vehicle);
    for chunk in rest.split(|b| *b == 0) {
        inputs.feed::<VehicleInput>(chunk, true);
        outputs.feed::<VehicleOutput>(chunk, true);
    }
    let mut raw = Checked::new(FrameKind::Input, vehicle);
    let mut rest = rest;
    while let Some((len, tail)) = rest.split_first_chunk::<2>() {
        let len = usize::from(u16::from_le_bytes(*len)).min(tail.len());
        let (chunk, tail) = tail.split_at(len);
        raw.feed::<VehicleInput>(chunk, false);
        rest = tail;
    }
}
