//! Fuzzes the weight loader `GruWeights::from_bytes`.
//!
//! Any panic is a bug. When a file loads, `to_bytes` must write it back and
//! `from_bytes` of that must give the same weights; with the `canonical`
//! feature the written file must also equal the input byte for byte.
//!
//! The input is tried as it is, and resealed (its CRC appended) so the
//! fuzzer reaches the record decoder and the checks behind the checksum.
#![no_main]

use libfuzzer_sys::fuzz_target;
use runtime::weights::{GruWeights, WeightError};

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR);

fuzz_target!(|data: &[u8]| {
    round_trip(data);
    let mut sealed = data.to_vec();
    sealed.extend_from_slice(&CRC.checksum(data).to_le_bytes());
    round_trip(&sealed);
});

fn round_trip(bytes: &[u8]) {
    let weights = match GruWeights::from_bytes(bytes) {
        Ok(w) => w,
        Err(WeightError::BufferTooSmall) => panic!("from_bytes cannot run out of buffer"),
        Err(_) => return,
    };
    let mut out = [0u8; 1024];
    let n = weights
        .to_bytes(&mut out)
        .expect("loaded weights write back");
    let written = out
        .get(..n)
        .expect("to_bytes returns a length within `out`");
    let again = GruWeights::from_bytes(written).expect("written weights load");
    assert_eq!(again, weights, "weights changed in the round trip");
    if cfg!(feature = "canonical") {
        assert_eq!(written, bytes, "from_bytes accepted a non-canonical file");
    }
}
