//! Fuzz target: arbitrary bytes read as one datagram and as a stream cut at an arbitrary
//! point never panic; every frame either reader returns is a valid frame on its own (its bytes
//! re-read as exactly that frame), and the datagram reader never returns more bytes than it
//! was given.

#![no_main]

use libfuzzer_sys::fuzz_target;
use serp_mavlink::frame::{Candidate, candidate};
use serp_mavlink::{StreamDecoder, frames};

fn assert_standalone(bytes: &[u8]) {
    match candidate(bytes) {
        Candidate::Frame(f) => assert_eq!(f.bytes().len(), bytes.len()),
        other => panic!("a returned frame does not stand on its own: {other:?}"),
    }
}

fuzz_target!(|data: &[u8]| {
    let mut it = frames(data);
    let mut taken = 0;
    for frame in it.by_ref() {
        assert_standalone(frame.bytes());
        taken += frame.bytes().len();
    }
    assert!(taken + it.leftovers().skipped <= data.len());
    let cut = data.first().map_or(1, |&b| usize::from(b).max(1));
    let mut decoder = StreamDecoder::new();
    for piece in data.chunks(cut) {
        let mut rest = piece;
        while !rest.is_empty() {
            let n = decoder.push(rest);
            rest = &rest[n..];
            while let Some(frame) = decoder.next_frame() {
                let copy = frame.bytes().to_vec();
                assert_standalone(&copy);
            }
        }
    }
});
