//! A free TCP port for a test's or a bench's Zenoh bridges. Used by
//! `tests/multihost.rs` (through `common`) and by
//! `crates/cli/benches/multihost.rs` (by path).

use std::net::TcpListener;
use std::sync::atomic::{AtomicU32, Ordering};

/// A TCP port nobody listens on now, from 20000–31999: below the kernel's
/// ephemeral range (32768 and up by default), so that no socket the kernel
/// numbers itself, such as the other bridge's outgoing connection, can take
/// it between this check and the bridge's bind. Each call starts from
/// another port (the process id and a counter), so parallel test runs and
/// successive tests do not try the same one first.
pub fn free_port() -> u16 {
    static CALLS: AtomicU32 = AtomicU32::new(0);
    let start = std::process::id() * 37 + CALLS.fetch_add(1, Ordering::Relaxed) * 101;
    (0..12_000)
        .map(|k| 20_000 + ((start + k) % 12_000) as u16)
        .find(|&port| TcpListener::bind(("127.0.0.1", port)).is_ok())
        .expect("a free TCP port in 20000–31999")
}
