//! Why the bridge stopped.

use atitude_msgs::TopicId;
use atitude_runtime::cycle::RunError;
use atitude_runtime::domain::DomainError;
use atitude_runtime::port::PortError;
use atitude_runtime::role::RoleError;
use std::path::PathBuf;

/// Why the bridge stopped.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error(transparent)]
    Role(#[from] RoleError),
    #[error("zenoh: {what}")]
    Zenoh {
        what: String,
        #[source]
        source: zenoh::Error,
    },
    #[error(transparent)]
    Port(#[from] PortError),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error(transparent)]
    Domain(#[from] DomainError),
    #[error(
        "topic `{topic}`: a message of {got} bytes came over Zenoh, the layout `{layout}` has {want} (is the other host built from the same atitude-msgs?)"
    )]
    Size {
        topic: TopicId,
        got: usize,
        layout: &'static str,
        want: usize,
    },
    /// The hosts' protocol: another bridge, other layouts, a peer gone,
    /// silence.
    #[error("{0}")]
    Peers(String),
    #[error("{0}")]
    Thread(&'static str),
    #[error("latency histogram")]
    Histogram(#[from] hdrhistogram::CreationError),
    #[error("writing {path}")]
    Stats {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

pub fn zerr(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> BridgeError {
    let what = what.into();
    move |source| BridgeError::Zenoh { what, source }
}
