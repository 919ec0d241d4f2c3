//! Codec benchmark (`cargo bench -p p2x-protocol --bench codec`): the work
//! the buses do per map tile besides the transport — encode, accept
//! (decode and every check, as a receiver does) and the inbox hand-off —
//! at 64 B, 4 KiB, 64 KiB and 1 MiB of cells, in ns per message and as a
//! ratio to a baseline measured in the same run: one copy of the payload
//! into a new buffer (what a raw Zenoh put of the bytes costs the sender).

use std::hint::black_box;
use std::time::Instant;

use p2x_protocol::bus::inbox::inbox;
use p2x_protocol::codec::{self, Counters, Origin};
use p2x_protocol::msg::{Envelope, MapTile, Message};

/// Median ns per call of `f` over `rounds` rounds of `n` calls.
fn ns_per_call(n: usize, rounds: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..rounds)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..n {
                f();
            }
            t0.elapsed().as_secs_f64() * 1e9 / n as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!(
        "{:>9} {:>12} {:>12} {:>12} {:>12} {:>10}",
        "bytes", "copy ns", "encode ns", "accept ns", "inbox ns", "codec÷copy"
    );
    for size in [64usize, 4096, 65536, 1 << 20] {
        let tile = MapTile { seq: 7, tx: 3, ty: 4, packed: vec![0x5au8; size].into() };
        let envelope = Envelope::new(1, Message::MapTile(tile));
        let payload = vec![0x5au8; size];
        let bytes = codec::encode(&envelope)?;
        let n = (1usize << 26).div_ceil(size).clamp(50, 200_000);
        let copy = ns_per_call(n, 9, || {
            black_box(black_box(&payload).to_vec());
        });
        let encode = ns_per_call(n, 9, || {
            let _ = black_box(codec::encode(black_box(&envelope)));
        });
        let counters = Counters::default();
        let origin = Origin { robot: Some(1), kind: Some("map") };
        if counters.accept(&bytes, origin)? != envelope {
            return Err("the tile decoded differently".into());
        }
        let accept = ns_per_call(n, 9, || {
            let _ = black_box(counters.accept(black_box(&bytes), origin));
        });
        let (tx, rx) = inbox();
        let hand_off = ns_per_call(n.min(20_000), 9, || {
            let _ = tx.send(envelope.clone());
            let _ = black_box(rx.try_recv());
        });
        println!(
            "{size:>9} {copy:>12.0} {encode:>12.0} {accept:>12.0} {hand_off:>12.0} {:>10.2}",
            (encode + accept) / copy
        );
    }
    println!("(inbox: one send and one receive on one thread, the message cloned for each; copy: the payload into a new Vec)");
    Ok(())
}
