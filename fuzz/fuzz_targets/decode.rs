//! The receive path on arbitrary bytes: decode, bounds, the header against
//! the key's robot id and kind, and the key parser. Whatever is accepted must
//! keep every bound and encode back to bytes that decode the same.
#![no_main]

use libfuzzer_sys::fuzz_target;
use p2x_protocol::codec::{decode, encode, Counters, Origin};
use p2x_protocol::keys::origin_of;
use p2x_protocol::validate::check;

fuzz_target!(|data: &[u8]| {
    let counters = Counters::default();
    let (key, bytes) = data.split_at(data.len().min(24));
    let key = String::from_utf8_lossy(key);
    let origin = origin_of("f", &key);
    let accepted = counters.accept(bytes, Origin { robot: origin.map(|(id, _)| id), kind: origin.map(|(_, k)| k) });
    if let Ok(e) = accepted {
        assert!(check(&e.message).is_ok());
        let again = encode(&e).expect("an accepted message encodes");
        let back = decode(&again).expect("and decodes");
        assert_eq!(encode(&back).expect("again"), again);
    }
});
