#![no_main]
//! Any bytes: `decode::<LearnerStatus>` returns without panicking; what it accepts is valid and survives a
//! re-encode unchanged.

use atoc_proto::{LearnerStatus, Message, decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = decode::<LearnerStatus>(data) {
        assert!(m.validate().is_ok());
        assert_eq!(decode::<LearnerStatus>(&encode(&m)).ok(), Some(m));
    }
});
