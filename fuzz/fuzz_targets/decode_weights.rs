#![no_main]
//! Any bytes: `decode::<Weights>` returns without panicking; what it accepts is valid and survives a
//! re-encode unchanged.

use atoc_proto::{Message, Weights, decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = decode::<Weights>(data) {
        assert!(m.validate().is_ok());
        assert_eq!(decode::<Weights>(&encode(&m)).ok(), Some(m));
    }
});
