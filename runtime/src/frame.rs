//! Frames: the wire format of every message between a vehicle and its peers.
//!
//! A frame is a fixed header, a postcard payload and a CRC, in the spirit of
//! AUTOSAR E2E protection (profile 4: version, data id, counter, CRC-32P4):
//!
//! ```text
//! offset  size  field
//! 0       1     format version (PROTOCOL_VERSION)
//! 1       1     kind (1 = vehicle input, 2 = vehicle output, 3 = correction,
//!               4 = corrected output)
//! 2       1     vehicle id
//! 3       4     sequence counter, little endian
//! 7       2     payload length n, little endian, at most MAX_PAYLOAD
//! 9       n     payload: the message, postcard-encoded
//! 9 + n   4     CRC-32/AUTOSAR of bytes 0 .. 9 + n, little endian
//! ```
//!
//! On a byte stream each frame is COBS-encoded and ends with one 0x00 byte
//! ([`encode_cobs`], [`decode_cobs`]). A [`SequenceGuard`] per sender finds
//! repeated and reordered frames. Every failure is a [`FrameError`]; nothing
//! here panics on any input. The full specification is `docs/PROTOCOL.md`.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// Format version written in every frame; a frame of another version is
/// rejected.
pub const PROTOCOL_VERSION: u8 = 1;
/// Header bytes before the payload.
pub const HEADER_LEN: usize = 9;
/// CRC bytes after the payload.
pub const CRC_LEN: usize = 4;
/// Largest payload a frame may carry.
pub const MAX_PAYLOAD: usize = 6144;
/// Largest raw frame.
pub const MAX_FRAME: usize = frame_len(MAX_PAYLOAD);
/// Largest COBS-encoded frame, with its 0x00 delimiter.
pub const MAX_ENCODED: usize = encoded_len(MAX_PAYLOAD);

// The largest messages fit the protocol's payload.
const _: () = assert!(
    crate::message::MAX_INPUT_LEN <= MAX_PAYLOAD && crate::message::MAX_OUTPUT_LEN <= MAX_PAYLOAD
);

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR);

/// What a frame carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum FrameKind {
    /// A [`crate::message::VehicleInput`].
    Input = 1,
    /// A [`crate::message::VehicleOutput`].
    Output = 2,
    /// A [`crate::message::VehicleInput`] correcting the last input: the
    /// same step, teammates' decisions changed.
    Correction = 3,
    /// A [`crate::message::VehicleOutput`] answering a correction.
    CorrectedOutput = 4,
}

impl FrameKind {
    fn from_byte(byte: u8) -> Option<Self> {
        match byte {
            1 => Some(Self::Input),
            2 => Some(Self::Output),
            3 => Some(Self::Correction),
            4 => Some(Self::CorrectedOutput),
            _ => None,
        }
    }
}

/// The header of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// What the payload is.
    pub kind: FrameKind,
    /// The vehicle the message is for (inputs) or from (outputs).
    pub vehicle: u8,
    /// The sender's sequence counter.
    pub seq: u32,
}

/// Why a frame was not accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// Fewer bytes than the header, length and CRC need.
    Truncated {
        /// Bytes received.
        len: usize,
    },
    /// More bytes than the header's payload length says.
    TrailingBytes {
        /// Bytes received.
        len: usize,
    },
    /// The CRC does not match: the frame was corrupted.
    BadChecksum {
        /// CRC computed over the bytes received.
        computed: u32,
        /// CRC carried by the frame.
        carried: u32,
    },
    /// A format version this runtime does not speak.
    UnsupportedVersion {
        /// The version in the frame.
        found: u8,
    },
    /// A kind byte that is not a known kind.
    UnknownKind {
        /// The kind byte.
        found: u8,
    },
    /// A known kind, but not the one expected here.
    WrongKind {
        /// The kind expected.
        expected: FrameKind,
        /// The kind received.
        found: FrameKind,
    },
    /// A frame for or from another vehicle.
    WrongVehicle {
        /// The vehicle expected.
        expected: u8,
        /// The vehicle in the frame.
        found: u8,
    },
    /// The same sequence number again: a repeated (replayed) frame.
    Repeated {
        /// Its sequence number.
        seq: u32,
    },
    /// An older sequence number than one already accepted: reordered.
    Reordered {
        /// The last accepted sequence number.
        last: u32,
        /// The sequence number received.
        found: u32,
    },
    /// The payload does not decode as the expected message.
    Malformed,
    /// The message does not fit in [`MAX_PAYLOAD`] bytes or the given buffer.
    TooLarge,
    /// The byte stream is not valid COBS.
    BadEncoding,
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::Truncated { len } => write!(f, "truncated frame ({len} bytes)"),
            Self::TrailingBytes { len } => {
                write!(f, "frame of {len} bytes is longer than its header says")
            }
            Self::BadChecksum { computed, carried } => {
                write!(
                    f,
                    "CRC mismatch: computed {computed:#010x}, frame carries {carried:#010x}"
                )
            }
            Self::UnsupportedVersion { found } => {
                write!(
                    f,
                    "format version {found}, this runtime speaks {PROTOCOL_VERSION}"
                )
            }
            Self::UnknownKind { found } => write!(f, "unknown frame kind {found}"),
            Self::WrongKind { expected, found } => {
                write!(f, "expected a {expected:?} frame, got {found:?}")
            }
            Self::WrongVehicle { expected, found } => {
                write!(f, "frame for vehicle {found}, this is vehicle {expected}")
            }
            Self::Repeated { seq } => write!(f, "repeated frame (sequence {seq})"),
            Self::Reordered { last, found } => {
                write!(f, "reordered frame: sequence {found} after {last}")
            }
            Self::Malformed => write!(f, "payload does not decode as the expected message"),
            Self::TooLarge => write!(f, "message too large for a frame"),
            Self::BadEncoding => write!(f, "invalid COBS encoding"),
        }
    }
}

impl core::error::Error for FrameError {}

fn read_u32(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at + 4)?;
    Some(u32::from_le_bytes([
        *b.first()?,
        *b.get(1)?,
        *b.get(2)?,
        *b.get(3)?,
    ]))
}

/// Writes `message` as a raw frame into `out`; returns the frame length.
pub fn encode<T: Serialize + ?Sized>(
    header: Header,
    message: &T,
    out: &mut [u8],
) -> Result<usize, FrameError> {
    let room = out.len().min(MAX_FRAME);
    if room < HEADER_LEN + CRC_LEN {
        return Err(FrameError::TooLarge);
    }
    let (head, rest) = out.split_at_mut(HEADER_LEN);
    let payload_room = (room - HEADER_LEN - CRC_LEN).min(rest.len());
    let payload_buf = rest.get_mut(..payload_room).ok_or(FrameError::TooLarge)?;
    let n = postcard::to_slice(message, payload_buf)
        .map_err(|_| FrameError::TooLarge)?
        .len();
    let length = u16::try_from(n).map_err(|_| FrameError::TooLarge)?;
    head.copy_from_slice(&[
        PROTOCOL_VERSION,
        header.kind as u8,
        header.vehicle,
        header.seq.to_le_bytes()[0],
        header.seq.to_le_bytes()[1],
        header.seq.to_le_bytes()[2],
        header.seq.to_le_bytes()[3],
        length.to_le_bytes()[0],
        length.to_le_bytes()[1],
    ]);
    let end = HEADER_LEN + n;
    let crc = CRC.checksum(out.get(..end).ok_or(FrameError::TooLarge)?);
    out.get_mut(end..end + CRC_LEN)
        .ok_or(FrameError::TooLarge)?
        .copy_from_slice(&crc.to_le_bytes());
    Ok(end + CRC_LEN)
}

/// Checks a raw frame (length, CRC, version, kind) and returns its header
/// and payload bytes.
pub fn parse(bytes: &[u8]) -> Result<(Header, &[u8]), FrameError> {
    let truncated = FrameError::Truncated { len: bytes.len() };
    if bytes.len() < HEADER_LEN + CRC_LEN {
        return Err(truncated);
    }
    let length = usize::from(u16::from_le_bytes([
        *bytes.get(7).ok_or(truncated)?,
        *bytes.get(8).ok_or(truncated)?,
    ]));
    if length > MAX_PAYLOAD {
        return Err(FrameError::TooLarge);
    }
    let end = HEADER_LEN + length;
    if bytes.len() < end + CRC_LEN {
        return Err(truncated);
    }
    if bytes.len() > end + CRC_LEN {
        return Err(FrameError::TrailingBytes { len: bytes.len() });
    }
    let carried = read_u32(bytes, end).ok_or(truncated)?;
    let computed = CRC.checksum(bytes.get(..end).ok_or(truncated)?);
    if computed != carried {
        return Err(FrameError::BadChecksum { computed, carried });
    }
    let version = *bytes.first().ok_or(truncated)?;
    if version != PROTOCOL_VERSION {
        return Err(FrameError::UnsupportedVersion { found: version });
    }
    let kind_byte = *bytes.get(1).ok_or(truncated)?;
    let kind =
        FrameKind::from_byte(kind_byte).ok_or(FrameError::UnknownKind { found: kind_byte })?;
    let header = Header {
        kind,
        vehicle: *bytes.get(2).ok_or(truncated)?,
        seq: read_u32(bytes, 3).ok_or(truncated)?,
    };
    Ok((header, bytes.get(HEADER_LEN..end).ok_or(truncated)?))
}

/// The kind a raw frame says it is, unchecked (its length, CRC and version
/// are not looked at): for routing a frame to the receiver of its kind,
/// which checks it all.
pub fn kind_of(raw: &[u8]) -> Option<FrameKind> {
    raw.get(1).copied().and_then(FrameKind::from_byte)
}

/// The kind a COBS-encoded frame says it is, read from its encoding
/// without decoding it, unchecked like [`kind_of`]: a frame's version and
/// kind bytes are not 0, so its first code byte is at least 3 and its kind
/// is the encoding's third byte (a frame whose code byte is smaller is not
/// one of any kind, and its receiver refuses it).
///
/// ```
/// use runtime::frame::{encode_cobs, encoded_kind, FrameKind, Header, MAX_ENCODED, MAX_FRAME};
/// let header = Header { kind: FrameKind::Correction, vehicle: 1, seq: 1 };
/// let input = runtime::message::VehicleInput::empty();
/// let (mut raw, mut wire) = ([0u8; MAX_FRAME], [0u8; MAX_ENCODED]);
/// let n = encode_cobs(header, &input, &mut raw, &mut wire).unwrap();
/// assert_eq!(encoded_kind(&wire[..n]), Some(FrameKind::Correction));
/// ```
pub fn encoded_kind(encoded: &[u8]) -> Option<FrameKind> {
    match encoded {
        [code, _, kind, ..] if *code >= 3 => FrameKind::from_byte(*kind),
        _ => None,
    }
}

/// Decodes a payload as the message `T`; all of it must be used.
fn payload<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, FrameError> {
    let mut de = postcard::Deserializer::from_bytes(bytes);
    let message = T::deserialize(&mut de).map_err(|_| FrameError::Malformed)?;
    all_used(de)?;
    Ok(message)
}

/// Decodes a payload into `place` (serde's in-place deserialization: the
/// message is built where it will stay, not on the stack and then moved);
/// the whole payload must be the message. On an error `place` holds part
/// of a message and must not be used.
fn payload_into<T: DeserializeOwned>(bytes: &[u8], place: &mut T) -> Result<(), FrameError> {
    let mut de = postcard::Deserializer::from_bytes(bytes);
    T::deserialize_in_place(&mut de, place).map_err(|_| FrameError::Malformed)?;
    all_used(de)
}

/// Whether a payload's decoder used every byte of it (a message with bytes
/// after it is malformed).
fn all_used<'de>(
    de: postcard::Deserializer<'de, postcard::de_flavors::Slice<'de>>,
) -> Result<(), FrameError> {
    match de.finalize() {
        Ok([]) => Ok(()),
        _ => Err(FrameError::Malformed),
    }
}

/// Checks a raw frame (length, CRC, version, kind) and decodes its payload.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<(Header, T), FrameError> {
    let (header, body) = parse(bytes)?;
    Ok((header, payload(body)?))
}

/// Writes `message` as a COBS-encoded frame ending in 0x00 into `out`, using
/// `scratch` (at least [`MAX_FRAME`] bytes, or as many as the frame needs)
/// for the raw frame; returns the encoded length.
pub fn encode_cobs<T: Serialize + ?Sized>(
    header: Header,
    message: &T,
    scratch: &mut [u8],
    out: &mut [u8],
) -> Result<usize, FrameError> {
    let raw_len = encode(header, message, scratch)?;
    let raw = scratch.get(..raw_len).ok_or(FrameError::TooLarge)?;
    let n = cobs::try_encode(raw, out).map_err(|_| FrameError::TooLarge)?;
    let delimiter = out.get_mut(n).ok_or(FrameError::TooLarge)?;
    *delimiter = 0;
    Ok(n + 1)
}

/// [`encode_cobs`] in one buffer: the raw frame is written near the start
/// of `buf` ([`in_place_offset`] bytes in) and stuffed over itself toward
/// the front, so a controller needs no second buffer for the raw frame.
/// Returns the encoded length, with the 0x00 delimiter; the same bytes as
/// [`encode_cobs`] gives (a test checks both on random frames).
/// [`in_place_len`] bytes hold any frame of a given payload length.
///
/// ```
/// use runtime::frame::{encode_cobs, encode_cobs_in_place, in_place_len, FrameKind, Header, MAX_FRAME};
/// let header = Header { kind: FrameKind::Output, vehicle: 1, seq: 7 };
/// // 300 bytes and their length (2 bytes): a payload of 302 bytes.
/// let message: &[u8] = &[7; 300];
/// let mut buf = [0u8; in_place_len(302)];
/// let n = encode_cobs_in_place(header, message, &mut buf)?;
/// let (mut scratch, mut out) = ([0u8; MAX_FRAME], [0u8; 400]);
/// let m = encode_cobs(header, message, &mut scratch, &mut out)?;
/// assert_eq!(&buf[..n], &out[..m]);
/// # Ok::<(), runtime::frame::FrameError>(())
/// ```
pub fn encode_cobs_in_place<T: Serialize + ?Sized>(
    header: Header,
    message: &T,
    buf: &mut [u8],
) -> Result<usize, FrameError> {
    let at = in_place_offset(buf.len());
    let raw_len = encode(
        header,
        message,
        buf.get_mut(at..).ok_or(FrameError::TooLarge)?,
    )?;
    if cobs::max_encoding_length(raw_len) + 1 > buf.len() {
        return Err(FrameError::TooLarge);
    }
    let n = stuff_in_place(buf, at, raw_len).ok_or(FrameError::TooLarge)?;
    *buf.get_mut(n).ok_or(FrameError::TooLarge)? = 0;
    Ok(n + 1)
}

/// Where [`encode_cobs_in_place`] writes the raw frame in a buffer of `len`
/// bytes: ahead of the stuffed bytes by more than COBS ever adds (one code
/// byte, and one per 254 bytes after), so each byte is read before the
/// encoding reaches it.
pub const fn in_place_offset(len: usize) -> usize {
    len / 254 + 2
}

/// Bytes [`encode_cobs_in_place`] needs for any frame whose payload has
/// `payload` bytes: one or two more than [`encoded_len`], the room for the
/// raw frame behind [`in_place_offset`].
pub const fn in_place_len(payload: usize) -> usize {
    let frame = frame_len(payload);
    frame + frame / 254 + 3
}

/// COBS-stuffs the `len` bytes at `buf[at..]` into `buf[..n]` with the cobs
/// crate's encoder state machine ([`cobs::EncoderState`], as its
/// `CobsEncoder` drives it over a slice of its own); returns `n`, or `None`
/// if `buf` is too short. Every write lands below the next byte to read
/// when `at` is at least [`in_place_offset`] of `buf.len()`.
fn stuff_in_place(buf: &mut [u8], at: usize, len: usize) -> Option<usize> {
    use cobs::PushResult;
    let mut state = cobs::EncoderState::default();
    let mut end = 1;
    for k in 0..len {
        let byte = *buf.get(at + k)?;
        match state.push(byte) {
            PushResult::AddSingle(y) => *buf.get_mut(end)? = y,
            PushResult::ModifyFromStartAndSkip((idx, code)) => *buf.get_mut(idx)? = code,
            PushResult::ModifyFromStartAndPushAndSkip((idx, code, y)) => {
                *buf.get_mut(idx)? = code;
                *buf.get_mut(end)? = y;
                // A full block that ends the frame needs no code byte after.
                if k + 1 < len {
                    end += 1;
                }
            }
        }
        end += 1;
    }
    let (idx, code) = state.finalize();
    if let Some(slot) = buf.get_mut(idx) {
        *slot = code;
    }
    Some(end)
}

/// Undoes the COBS encoding of one frame (with or without its trailing 0x00)
/// into `scratch`; returns the raw frame.
pub fn unstuff<'s>(encoded: &[u8], scratch: &'s mut [u8]) -> Result<&'s [u8], FrameError> {
    let body = encoded.get(..stuffed_len(encoded)?).unwrap_or(&[]);
    let report = cobs::decode(body, scratch).map_err(|e| match e {
        cobs::DecodeError::TargetBufTooSmall => FrameError::TooLarge,
        _ => FrameError::BadEncoding,
    })?;
    scratch
        .get(..report.frame_size())
        .ok_or(FrameError::TooLarge)
}

/// [`unstuff`] in place: the raw frame is decoded over its own encoding
/// (COBS never gives more bytes than it reads), so a controller needs no
/// second buffer of [`MAX_FRAME`] bytes. It accepts the pieces [`unstuff`]
/// accepts with a scratch of [`MAX_FRAME`] bytes and gives the same raw
/// frame (a test compares the two on random pieces); a piece that is both
/// longer than that and not COBS may be refused as either. `encoded` is
/// overwritten.
pub fn unstuff_in_place(encoded: &mut [u8]) -> Result<&[u8], FrameError> {
    let body_len = stuffed_len(encoded)?;
    let body = encoded.get_mut(..body_len).unwrap_or(&mut []);
    let length = cobs::decode_in_place(body).map_err(|_| FrameError::BadEncoding)?;
    if length > MAX_FRAME {
        return Err(FrameError::TooLarge);
    }
    body.get(..length).ok_or(FrameError::TooLarge)
}

/// The checks both ways of unstuffing make first: the length of the COBS
/// bytes of one frame (`encoded` without its trailing 0x00, if it has
/// one), which must be some bytes, none of them 0x00.
fn stuffed_len(encoded: &[u8]) -> Result<usize, FrameError> {
    let body = match encoded.split_last() {
        Some((0, body)) => body,
        _ => encoded,
    };
    if body.is_empty() {
        return Err(FrameError::Truncated { len: 0 });
    }
    if body.contains(&0) {
        return Err(FrameError::BadEncoding);
    }
    Ok(body.len())
}

/// Bytes of the COBS encoding, with its 0x00 delimiter, of the largest
/// frame whose payload has `payload` bytes: what a buffer for such frames
/// on a byte stream needs ([`MAX_ENCODED`] for the protocol's largest).
pub const fn encoded_len(payload: usize) -> usize {
    cobs::max_encoding_length(frame_len(payload)) + 1
}

/// Bytes of a raw frame whose payload has `payload` bytes: header,
/// payload, CRC ([`MAX_FRAME`] for the protocol's largest).
pub const fn frame_len(payload: usize) -> usize {
    HEADER_LEN + payload + CRC_LEN
}

/// Decodes one COBS-encoded frame (with or without its trailing 0x00) using
/// `scratch` for the raw bytes.
pub fn decode_cobs<T: DeserializeOwned>(
    encoded: &[u8],
    scratch: &mut [u8],
) -> Result<(Header, T), FrameError> {
    decode(unstuff(encoded, scratch)?)
}

/// Tracks one sender's sequence counter: a frame must carry a number newer
/// than the last accepted one. Counters wrap: "newer" means ahead by less
/// than 2^31.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SequenceGuard {
    last: Option<u32>,
}

impl SequenceGuard {
    /// A guard that has accepted nothing yet.
    pub const fn new() -> Self {
        Self { last: None }
    }

    /// Accepts `seq` if it is newer than the last accepted number, and
    /// returns how many numbers were skipped (frames lost in between).
    pub fn accept(&mut self, seq: u32) -> Result<u32, FrameError> {
        let lost = match self.last {
            None => 0,
            Some(last) if seq == last => return Err(FrameError::Repeated { seq }),
            Some(last) => {
                let ahead = seq.wrapping_sub(last);
                if ahead >= 1 << 31 {
                    return Err(FrameError::Reordered { last, found: seq });
                }
                ahead - 1
            }
        };
        self.last = Some(seq);
        Ok(lost)
    }

    /// The last accepted sequence number.
    pub fn last(&self) -> Option<u32> {
        self.last
    }
}

/// Receives one kind of frame for one vehicle: checks the frame, its kind,
/// its vehicle and its sequence number.
#[derive(Clone, Copy, Debug)]
pub struct Receiver {
    kind: FrameKind,
    vehicle: u8,
    guard: SequenceGuard,
}

impl Receiver {
    /// A receiver of `kind` frames for `vehicle`.
    pub const fn new(kind: FrameKind, vehicle: u8) -> Self {
        Self {
            kind,
            vehicle,
            guard: SequenceGuard::new(),
        }
    }

    /// Checks a raw frame and returns its message and the number of frames
    /// lost before it.
    #[inline(always)]
    pub fn receive<T: DeserializeOwned>(&mut self, bytes: &[u8]) -> Result<(T, u32), FrameError> {
        self.accept(bytes, payload::<T>)
    }

    /// The checks every received frame passes, in order: the frame itself
    /// (length, CRC, version), its kind and vehicle, its payload (`decode`),
    /// then its sequence number. Returns what `decode` gave and the frames
    /// lost before this one.
    #[inline(always)]
    fn accept<R>(
        &mut self,
        bytes: &[u8],
        decode: impl FnOnce(&[u8]) -> Result<R, FrameError>,
    ) -> Result<(R, u32), FrameError> {
        let (header, body) = parse(bytes)?;
        self.check(header)?;
        let decoded = decode(body)?;
        let lost = self.guard.accept(header.seq)?;
        Ok((decoded, lost))
    }

    /// Like [`Receiver::receive`] for a COBS-encoded frame.
    ///
    /// Always inlined, with [`Receiver::receive`]: the decoded message is
    /// large (a `VehicleInput` is about 5.6 KB) and is moved several times
    /// on its way out; inlined into the caller, those copies share its
    /// stack frame. A controller decodes into a place of its own instead
    /// ([`Receiver::receive_cobs_into`]): no copies at all.
    #[inline(always)]
    pub fn receive_cobs<T: DeserializeOwned>(
        &mut self,
        encoded: &[u8],
        scratch: &mut [u8],
    ) -> Result<(T, u32), FrameError> {
        let raw = unstuff(encoded, scratch)?;
        self.receive(raw)
    }

    /// Like [`Receiver::receive_cobs`], decoding the frame in place
    /// ([`unstuff_in_place`]: `encoded` is overwritten) and the message into
    /// `place` instead of returning it: what a controller uses, so that
    /// neither a second frame buffer nor a large message (a `VehicleInput`
    /// is about 5 KB) is on its stack, nor is the message copied on its way
    /// out. Returns the frames lost before this one. Every check is the
    /// same; on an error `place` holds part of a message, or the frame's
    /// message when only the sequence check failed, and must not be used.
    pub fn receive_cobs_into<T: DeserializeOwned>(
        &mut self,
        encoded: &mut [u8],
        place: &mut T,
    ) -> Result<u32, FrameError> {
        let raw = unstuff_in_place(encoded)?;
        let ((), lost) = self.accept(raw, |body| payload_into(body, place))?;
        Ok(lost)
    }

    /// The sequence number of the last frame accepted.
    pub fn last_seq(&self) -> Option<u32> {
        self.guard.last()
    }

    fn check(&self, header: Header) -> Result<(), FrameError> {
        if header.kind != self.kind {
            return Err(FrameError::WrongKind {
                expected: self.kind,
                found: header.kind,
            });
        }
        if header.vehicle != self.vehicle {
            return Err(FrameError::WrongVehicle {
                expected: self.vehicle,
                found: header.vehicle,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::{NodeReport, NodeSet, Position, TeammateReport, VehicleInput};
    use crate::world::{Action, ActionKind, NodeId, NodeState};

    fn input() -> VehicleInput {
        let mut perceived = heapless::Vec::new();
        perceived
            .push(NodeReport {
                node: NodeId(3),
                state: NodeState::Incident,
                severity: 4.5,
                assets: 100,
                seen_at: 7,
            })
            .unwrap();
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
            perceived: perceived.clone(),
            incidents: heapless::Vec::from_slice(&perceived).unwrap(),
            teammates: heapless::Vec::new(),
            finished: Default::default(),
        }
    }

    fn header(seq: u32) -> Header {
        Header {
            kind: FrameKind::Input,
            vehicle: 2,
            seq,
        }
    }

    #[test]
    fn a_frame_round_trips_raw_and_cobs() {
        let mut raw = [0u8; MAX_FRAME];
        let n = encode(header(41), &input(), &mut raw).unwrap();
        let (h, m): (Header, VehicleInput) = decode(&raw[..n]).unwrap();
        assert_eq!((h, m), (header(41), input()));
        let mut scratch = [0u8; MAX_FRAME];
        let mut wire = [0u8; MAX_ENCODED];
        let n = encode_cobs(header(42), &input(), &mut scratch, &mut wire).unwrap();
        assert_eq!(wire[n - 1], 0);
        assert!(!wire[..n - 1].contains(&0));
        let (h, m): (Header, VehicleInput) = decode_cobs(&wire[..n], &mut scratch).unwrap();
        assert_eq!((h, m), (header(42), input()));
    }

    /// Stuffing over itself gives what the cobs crate gives apart, on byte
    /// strings around COBS's block edges: runs free of 0x00 of every length
    /// near 254, 508 and 762, ending the string or followed by a 0x00, after
    /// prefixes with and without zeros.
    #[test]
    fn stuffing_in_place_equals_the_crates_encoding() {
        const ROOM: usize = 1200;
        for prefix in [&[][..], &[0][..], &[0, 0][..], &[7, 0, 9][..]] {
            for run in (0..12).chain(240..270).chain(500..520).chain(755..770) {
                for tail in [&[][..], &[0][..], &[0, 5][..]] {
                    let mut bytes = [0u8; ROOM];
                    let len = prefix.len() + run + tail.len();
                    bytes[..prefix.len()].copy_from_slice(prefix);
                    for (i, b) in bytes[prefix.len()..prefix.len() + run]
                        .iter_mut()
                        .enumerate()
                    {
                        *b = (i % 255 + 1) as u8;
                    }
                    bytes[prefix.len() + run..len].copy_from_slice(tail);
                    let bytes = &bytes[..len];
                    let mut apart = [0u8; ROOM];
                    let want = cobs::encode(bytes, &mut apart);
                    for extra in [0, 1, 300] {
                        let room = len + len / 254 + 3 + extra;
                        let mut buf = [0xa5u8; ROOM + 400];
                        let buf = &mut buf[..room];
                        let at = in_place_offset(room);
                        buf[at..at + len].copy_from_slice(bytes);
                        assert_eq!(stuff_in_place(buf, at, len), Some(want), "{len} bytes");
                        assert_eq!(&buf[..want], &apart[..want], "{len} bytes");
                    }
                }
            }
        }
    }

    #[test]
    fn decoding_in_place_gives_what_decoding_returns() {
        let mut scratch = [0u8; MAX_FRAME];
        let mut wire = [0u8; MAX_ENCODED];
        let (mut by_value, mut in_place) = (
            Receiver::new(FrameKind::Input, 2),
            Receiver::new(FrameKind::Input, 2),
        );
        // A place that held a longer input first: nothing of it may stay.
        let mut place = input();
        for _ in 0..3 {
            place
                .incidents
                .extend_from_slice(&input().incidents)
                .unwrap();
        }
        place
            .teammates
            .push(TeammateReport {
                vehicle: 1,
                at: NodeId(9),
                decision: None,
                predicted: NodeSet::default(),
            })
            .unwrap();
        let mut shorter = input();
        shorter.perceived.clear();
        for (seq, message) in [(5, shorter), (6, input())] {
            let n = encode_cobs(header(seq), &message, &mut scratch, &mut wire).unwrap();
            let (returned, lost) = by_value
                .receive_cobs::<VehicleInput>(&wire[..n], &mut scratch)
                .unwrap();
            let lost_in_place = in_place
                .receive_cobs_into(&mut wire[..n], &mut place)
                .unwrap();
            assert_eq!((&place, lost_in_place), (&returned, lost));
            assert_eq!(place, message);
        }
        // Every check holds: a replay, a damaged frame, trailing bytes.
        let n = encode_cobs(header(6), &input(), &mut scratch, &mut wire).unwrap();
        let e = in_place.receive_cobs_into(&mut wire[..n], &mut place);
        assert_eq!(e, Err(FrameError::Repeated { seq: 6 }));
        let n = encode_cobs(header(7), &input(), &mut scratch, &mut wire).unwrap();
        let mut damaged = wire;
        damaged[n / 2] ^= 0x10;
        if damaged[n / 2] == 0 {
            damaged[n / 2] = 1;
        }
        assert!(
            in_place
                .receive_cobs_into(&mut damaged[..n], &mut place)
                .is_err()
        );
        let mut raw = [0u8; MAX_FRAME];
        let len = encode(header(8), &input(), &mut raw).unwrap();
        // One byte more in the payload than the message: the length and CRC
        // are rewritten so only the payload check can refuse it.
        let mut longer = raw;
        let payload = u16::from_le_bytes([raw[7], raw[8]]) + 1;
        longer[7..9].copy_from_slice(&payload.to_le_bytes());
        longer[len - CRC_LEN] = 0;
        let crc = CRC.checksum(&longer[..len + 1 - CRC_LEN]);
        longer[len + 1 - CRC_LEN..len + 1].copy_from_slice(&crc.to_le_bytes());
        let n = cobs::encode(&longer[..len + 1], &mut wire);
        let e = in_place.receive_cobs_into(&mut wire[..n], &mut place);
        assert_eq!(e, Err(FrameError::Malformed));
    }

    #[test]
    fn damage_is_detected() {
        let mut raw = [0u8; MAX_FRAME];
        let n = encode(header(1), &input(), &mut raw).unwrap();
        for cut in 0..n {
            let e = decode::<VehicleInput>(&raw[..cut]).unwrap_err();
            assert!(
                matches!(e, FrameError::Truncated { .. }),
                "cut at {cut}: {e:?}"
            );
        }
        for i in 0..n {
            let mut bad = raw;
            bad[i] ^= 0x10;
            assert!(
                decode::<VehicleInput>(&bad[..n]).is_err(),
                "flip at {i} accepted"
            );
        }
        let mut longer = raw;
        longer[n] = 9;
        assert_eq!(
            decode::<VehicleInput>(&longer[..n + 1]).unwrap_err(),
            FrameError::TrailingBytes { len: n + 1 }
        );
    }

    #[test]
    fn receiver_rejects_replays_reorders_and_strangers() {
        let mut rx = Receiver::new(FrameKind::Input, 2);
        let frame = |h: Header| {
            let mut raw = [0u8; MAX_FRAME];
            let n = encode(h, &input(), &mut raw).unwrap();
            raw[..n].to_vec()
        };
        assert_eq!(rx.receive::<VehicleInput>(&frame(header(10))).unwrap().1, 0);
        assert_eq!(
            rx.receive::<VehicleInput>(&frame(header(10))).unwrap_err(),
            FrameError::Repeated { seq: 10 }
        );
        assert_eq!(rx.receive::<VehicleInput>(&frame(header(13))).unwrap().1, 2);
        assert_eq!(
            rx.receive::<VehicleInput>(&frame(header(12))).unwrap_err(),
            FrameError::Reordered {
                last: 13,
                found: 12
            }
        );
        let other = Header {
            vehicle: 5,
            ..header(14)
        };
        assert_eq!(
            rx.receive::<VehicleInput>(&frame(other)).unwrap_err(),
            FrameError::WrongVehicle {
                expected: 2,
                found: 5
            }
        );
        let output = Header {
            kind: FrameKind::Output,
            ..header(15)
        };
        assert!(matches!(
            rx.receive::<VehicleInput>(&frame(output)),
            Err(FrameError::WrongKind { .. })
        ));
        // Counters wrap around.
        let mut guard = SequenceGuard::new();
        guard.accept(u32::MAX).unwrap();
        assert_eq!(guard.accept(0), Ok(0));
    }

    #[test]
    fn the_documented_example_is_what_the_code_writes() {
        use crate::message::{DecisionReason, NodeSet, VehicleOutput};
        let mut predicted = NodeSet::default();
        predicted.insert(NodeId(5));
        let output = VehicleOutput {
            t: 300,
            decision: Some(Action {
                target: NodeId(17),
                kind: ActionKind::Rescue,
            }),
            next: Some(NodeId(16)),
            reason: DecisionReason::Policy,
            predicted,
            changes: heapless::Vec::new(),
        };
        let mut raw = [0u8; MAX_FRAME];
        let n = encode(
            Header {
                kind: FrameKind::Output,
                vehicle: 2,
                seq: 300,
            },
            &output,
            &mut raw,
        )
        .unwrap();
        let doc = include_str!("../../docs/PROTOCOL.md");
        let start = doc.find("```\n01 02").unwrap() + 4;
        let line = doc[start..].lines().next().unwrap();
        let mut expected: heapless::Vec<u8, 64> = heapless::Vec::new();
        for byte in line.split(' ') {
            expected
                .push(u8::from_str_radix(byte, 16).unwrap())
                .unwrap();
        }
        assert_eq!(&raw[..n], expected.as_slice());
        assert_eq!(CRC.checksum(b"123456789"), 0x1697_d06a);
    }

    #[test]
    fn limits_are_the_documented_ones() {
        assert_eq!((MAX_PAYLOAD, MAX_FRAME, MAX_ENCODED), (6144, 6157, 6183));
    }

    #[test]
    fn an_input_at_full_capacity_fits_a_frame() {
        use crate::message::{
            AssignmentSet, MAX_INCIDENTS, MAX_PERCEIVED, NodeSet, TeammateReport,
        };
        let worst = NodeReport {
            node: NodeId(255),
            state: NodeState::Scrapped,
            severity: f32::MAX,
            assets: u32::MAX,
            seen_at: u16::MAX,
        };
        let action = Some(Action {
            target: NodeId(255),
            kind: ActionKind::Salvage,
        });
        let mate = TeammateReport {
            vehicle: 7,
            at: NodeId(255),
            decision: action,
            predicted: NodeSet([u32::MAX; 8]),
        };
        let input = VehicleInput {
            t: u16::MAX,
            position: Position {
                at: NodeId(255),
                heading: Some(NodeId(254)),
                travelled: u16::MAX,
                load: u32::MAX,
                work_done: u16::MAX,
                current: action,
            },
            perceived: heapless::Vec::from_slice(&[worst; MAX_PERCEIVED]).unwrap(),
            incidents: heapless::Vec::from_slice(&[worst; MAX_INCIDENTS]).unwrap(),
            teammates: heapless::Vec::from_slice(&[mate; 7]).unwrap(),
            finished: AssignmentSet([u32::MAX; 32]),
        };
        let mut raw = [0u8; MAX_FRAME];
        let n = encode(header(1), &input, &mut raw).unwrap();
        assert!(n <= MAX_FRAME);
        let (_, back): (Header, VehicleInput) = decode(&raw[..n]).unwrap();
        assert_eq!(back, input);
    }

    #[test]
    fn a_frame_of_the_other_kind_is_named_as_such() {
        let mut raw = [0u8; MAX_FRAME];
        let n = encode(header(3), &input(), &mut raw).unwrap();
        let mut rx = Receiver::new(FrameKind::Output, 2);
        assert_eq!(
            rx.receive::<crate::message::VehicleOutput>(&raw[..n])
                .unwrap_err(),
            FrameError::WrongKind {
                expected: FrameKind::Output,
                found: FrameKind::Input
            }
        );
        // A declared length above the limit is refused before anything else.
        raw[7..9].copy_from_slice(&u16::MAX.to_le_bytes());
        assert_eq!(
            decode::<VehicleInput>(&raw[..n]).unwrap_err(),
            FrameError::TooLarge
        );
    }

    #[test]
    fn other_versions_are_refused() {
        let mut raw = [0u8; MAX_FRAME];
        let n = encode(header(1), &input(), &mut raw).unwrap();
        raw[0] = 2;
        let crc = CRC.checksum(&raw[..n - CRC_LEN]);
        raw[n - CRC_LEN..n].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(
            decode::<VehicleInput>(&raw[..n]).unwrap_err(),
            FrameError::UnsupportedVersion { found: 2 }
        );
    }
}
