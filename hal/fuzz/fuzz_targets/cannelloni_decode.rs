//! Fuzz target: decoding arbitrary bytes as a cannelloni packet never panics, a rejected packet
//! delivers no frame, and an accepted one re-encodes to the same length and the same frames.

#![no_main]

use libfuzzer_sys::fuzz_target;
use serp_hal::can::cannelloni;

fuzz_target!(|data: &[u8]| {
    let mut frames = Vec::new();
    let Ok(header) = cannelloni::decode_into(data, &mut frames) else {
        assert!(frames.is_empty(), "rejected packet delivered frames");
        return;
    };
    assert_eq!(usize::from(header.count), frames.len());
    let mut again = Vec::new();
    if cannelloni::encode_packet(header.seq, &frames, &mut again).is_err() {
        panic!("decoded frames could not be re-encoded");
    }
    // Only the opcode and ignored FD flag bits may differ, never the length.
    assert_eq!(again.len(), data.len());
    match cannelloni::decode(&again) {
        Ok(back) => assert_eq!(back.frames, frames),
        Err(e) => panic!("re-encoded packet rejected: {e}"),
    }
});
