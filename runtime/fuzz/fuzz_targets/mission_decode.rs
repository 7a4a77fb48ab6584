//! Fuzzes the mission-file reader `Mission::from_bytes`: what a vehicle
//! trusts.
//!
//! Any panic is a bug. When a file decodes, it passed every check of
//! `docs/PROTOCOL.md` (the scenario file's rules among them); `to_bytes`
//! must write it back, and reading that must give a mission that writes the
//! same bytes again.
//!
//! The input is tried as it is, and resealed (its CRC appended) so the
//! fuzzer reaches the decoder and the checks behind the checksum.
#![no_main]

use libfuzzer_sys::fuzz_target;
use runtime::mission::{MAX_FILE_LEN, Mission, MissionError};

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_AUTOSAR);

fuzz_target!(|data: &[u8]| {
    round_trip(data);
    let mut sealed = data.to_vec();
    sealed.extend_from_slice(&CRC.checksum(data).to_le_bytes());
    round_trip(&sealed);
});

fn round_trip(bytes: &[u8]) {
    let mission = match Mission::from_bytes(bytes) {
        Ok(m) => m,
        Err(MissionError::BufferTooSmall) => panic!("from_bytes cannot run out of buffer"),
        Err(_) => return,
    };
    let mut out = vec![0u8; MAX_FILE_LEN];
    let n = mission
        .to_bytes(&mut out)
        .expect("a read mission writes back");
    let written = out
        .get(..n)
        .expect("to_bytes returns a length within `out`");
    let again = Mission::from_bytes(written).expect("a written mission reads");
    let mut twice = vec![0u8; MAX_FILE_LEN];
    let m = again.to_bytes(&mut twice).expect("it writes back again");
    assert_eq!(
        twice.get(..m),
        Some(written),
        "the mission changed in the round trip"
    );
}
