#![no_main]
//! Any bytes: `decode::<ExperienceBatch>` returns without panicking; what it accepts is valid and survives a
//! re-encode unchanged.

use atoc_proto::{ExperienceBatch, Message, decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = decode::<ExperienceBatch>(data) {
        assert!(m.validate().is_ok());
        assert_eq!(decode::<ExperienceBatch>(&encode(&m)).ok(), Some(m));
    }
});
