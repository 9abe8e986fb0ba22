#![no_main]
//! Any bytes: `decode::<ActorStatus>` returns without panicking; what it accepts is valid and survives a
//! re-encode unchanged.

use atoc_proto::{ActorStatus, Message, decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = decode::<ActorStatus>(data) {
        assert!(m.validate().is_ok());
        assert_eq!(decode::<ActorStatus>(&encode(&m)).ok(), Some(m));
    }
});
