//! The run's flight log: every message of every topic the recorder reads,
//! in arrival order, as an MCAP file (`flight.mcap`) in the ROS 2 profile,
//! which viewers that read ROS 2 MCAP (Foxglove, Lichtblick) open as it
//! is; `tests/telemetry.rs` reads it with the `mcap` Python packages.
//!
//! - one channel per logged topic (`/atitude/truth`, …), message encoding
//!   `cdr`, with a `ros2msg` schema generated from the topic's layout
//!   ([`atitude_msgs::ros2`]); a message is the 4-byte CDR header and the
//!   `#[repr(C)]` payload's raw bytes;
//! - log time: the simulated time of the data (`header.t_sim_ns`); publish
//!   time: the publisher's CLOCK_MONOTONIC stamp (`header.t_pub_mono_ns`);
//!   sequence: the publisher's sequence number;
//! - metadata `atitude` ([`METADATA`]): the scenario as the processes read
//!   it, the seed, the versions, the layout fingerprint; and, once the
//!   recorder has finished, `atitude.recorded` ([`RECORDED`]): what it
//!   received per topic;
//! - written in two passes. While the loop runs, the recorder writes the
//!   loop's messages as they come, unchunked and uncompressed
//!   ([`Mode::Live`]), and hands them to the OS only at record boundaries,
//!   in one `write` each ([`Sink`]), at least every [`COMMIT_EVERY_NS`] of
//!   simulated time and every [`COMMIT_EVERY_WALL`] of wall time (in
//!   realtime the plant's tick, if that is longer): no record
//!   whose length is not yet known is ever in the file, so a SIGKILL of any
//!   process, the recorder included, leaves a file that every stream reader
//!   (`@mcap/core`'s `McapStreamReader`, the Python `mcap` reader, [`read`])
//!   reads to its last whole record. A kill during a `write` of more than
//!   a page cuts it where the kernel copies one page (or large folio) into
//!   the file: at a multiple of [`PAGE`] of the file. So no record of the
//!   loop crosses one: where the next message would, a private padding
//!   record ([`PAD_OPCODE`], which readers skip as the MCAP spec asks)
//!   fills the page first, and every page boundary is a record boundary
//!   ([`FlightWriter::keep_pages`]). What such a file lacks
//!   (summary, index, footer) the launcher restores: [`repair`]. When the
//!   run has ended, the launcher rewrites it ([`compact`],
//!   [`Mode::Compact`]): zstd chunks,
//!   and derived channels for viewers ([`crate::derive`]): the attitude as
//!   `tf2_msgs/msg/TFMessage` on [`TF_TOPIC`] (orbit → body, orbit →
//!   body_estimated), the paper's figures in degrees on [`FIGURES_TOPIC`],
//!   the latency of every hop of the graph per control period on
//!   [`LATENCY_TOPIC`]. Compressing in the recorder would take CPU from
//!   the loop on a two-core machine (one orbit in lockstep took 1.8 s instead
//!   of 0.7 s).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use atitude_msgs as w;
use atitude_msgs::graph::Graph;
use atitude_msgs::{Header, Layout, Message, TopicId, ros2};

use crate::derive::{Derive, Derived};

/// The name of the run's metadata record: the scenario, seed, versions,
/// layout fingerprint.
pub const METADATA: &str = "atitude";

/// The name of the metadata record the recorder writes when it finishes:
/// for every logged topic, the messages it received (`<topic>`) and the
/// ones overwritten before it read them (`<topic>.lost`).
pub const RECORDED: &str = "atitude.recorded";

/// The first bytes of every MCAP file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Hand what the recorder has written to the OS at least this often, in
/// simulated time (lockstep: what a crash may lose beyond what the recorder
/// had not yet received)...
pub const COMMIT_EVERY_NS: u64 = 500_000_000;

/// ... and in wall time (realtime: at ×50, 5 ms is 0.25 s simulated).
pub const COMMIT_EVERY_WALL: Duration = Duration::from_millis(5);

/// The unit in which the kernel copies a `write` into a file, and so where
/// a `write` killed half-way ends: a page, or a large folio (a multiple of
/// it).
pub const PAGE: u64 = 4096;

/// The opcode of the live log's padding records: one of the MCAP spec's
/// private opcodes (0x80–0xFF), which readers ignore; its content is zeros.
pub const PAD_OPCODE: u8 = 0xA7;

/// The smallest record: opcode and length.
const RECORD_HEAD: u64 = 9;

/// The file under the MCAP writer. With `whole` (the recorder's log,
/// [`Mode::Live`]) what the writer gives it is held in memory and handed to
/// the OS only by [`Write::flush`], which the writer calls only between
/// records (`mcap::Writer::flush`, `finish`): the file always ends at a
/// record boundary, and never holds a record whose length field is still a
/// placeholder (the writer's chunks, written directly to a seekable file,
/// have one until the chunk is finished). Without `whole`, a buffered file.
pub struct Sink {
    file: File,
    pending: Vec<u8>,
    /// The file's position (where `pending` goes).
    pos: u64,
    whole: bool,
    /// Where the next byte written goes (`pos` + what is pending), for the
    /// [`FlightWriter`] that keeps records inside pages.
    end: Arc<AtomicU64>,
}

impl Sink {
    fn new(file: File, whole: bool, end: Arc<AtomicU64>) -> Self {
        Self {
            file,
            pending: Vec::with_capacity(1 << 18),
            pos: 0,
            whole,
            end,
        }
    }

    /// One `write` (unless the disk takes less at a time) of what is held.
    fn commit(&mut self) -> io::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let r = self.file.write_all(&self.pending);
        self.pos = match r {
            Ok(()) => self.pos + self.pending.len() as u64,
            // a full disk: the file may end in part of a record (the
            // readers stop before it), and only the file knows where
            Err(_) => self.file.stream_position()?,
        };
        self.pending.clear();
        r
    }
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.pending.extend_from_slice(buf);
        self.end.fetch_add(buf.len() as u64, Ordering::Relaxed);
        if !self.whole && self.pending.len() >= 1 << 18 {
            self.commit()?;
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.commit()
    }
}

impl Seek for Sink {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        if to == SeekFrom::Current(0) {
            return Ok(self.pos + self.pending.len() as u64);
        }
        self.commit()?;
        self.pos = self.file.seek(to)?;
        self.end.store(self.pos, Ordering::Relaxed);
        Ok(self.pos)
    }
}

/// One logged message: its topic and its raw bytes (the `#[repr(C)]`
/// payload, native endian).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    pub topic: TopicId,
    bytes: Vec<u8>,
}

impl Record {
    /// A record of `topic` from its raw bytes.
    pub fn raw(topic: TopicId, bytes: &[u8]) -> Self {
        Self {
            topic,
            bytes: bytes.to_vec(),
        }
    }

    /// The record of message `m`.
    pub fn of<T: Message>(m: &T) -> Self {
        Self {
            topic: T::TOPIC,
            bytes: m.as_bytes().to_vec(),
        }
    }

    /// The header.
    pub fn header(&self) -> Header {
        // every payload starts with the 48-byte header
        Header::from_bytes(&self.bytes[..core::mem::size_of::<Header>()])
            .expect("a record holds at least a header")
    }

    /// The message, if the record is of `T`'s topic.
    pub fn get<T: Message>(&self) -> Option<T> {
        if self.topic == T::TOPIC {
            T::from_bytes(&self.bytes)
        } else {
            None
        }
    }

    /// The raw bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }
}

/// Every record of `T`'s topic, as messages.
pub fn messages<T: Message>(records: &[Record]) -> impl Iterator<Item = T> + '_ {
    records.iter().filter_map(Record::get::<T>)
}

/// The MCAP channel topic of a loop topic: its service name with a leading
/// slash (`/atitude/truth`), as ROS tools name topics.
pub fn channel_topic(t: TopicId) -> String {
    format!("/{}", t.name())
}

/// The loop topic of an MCAP channel topic, if it is one.
pub fn topic_of_channel(name: &str) -> Option<TopicId> {
    TopicId::from_name(name.strip_prefix('/').unwrap_or(name)).filter(|t| channel_topic(*t) == name)
}

pub use crate::derive::{FIGURES_TOPIC, LATENCY_TOPIC, TF_TOPIC};

/// Why the flight log could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("writing {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("writing {path}")]
    Mcap {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
}

/// How a flight log is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// As the recorder writes it while the loop runs: the loop's channels,
    /// unchunked and uncompressed, handed to the OS at record boundaries
    /// only (a crash leaves a file that reads to its last whole record;
    /// compressing here would take CPU from the loop on a small machine).
    Live,
    /// As the launcher leaves it at the end of a run ([`compact`]): zstd
    /// chunks, and the derived channels for viewers.
    Compact,
}

/// Writes the flight log.
pub struct FlightWriter {
    mcap: mcap::Writer<Sink>,
    /// The channel of each logged topic, by [`TopicId`] index.
    channels: Vec<Option<u16>>,
    derive: Option<Derive>,
    /// The channel of each derived one, by [`Derived`] index.
    derived_channels: [u16; 3],
    derived: Vec<crate::derive::Out>,
    records: u64,
    path: PathBuf,
    /// Simulated time of the newest message, and of the last commit, and
    /// when that was.
    newest_ns: u64,
    committed_ns: u64,
    committed_at: Instant,
    buf: Vec<u8>,
    /// Where the next record starts ([`Sink::end`]).
    end: Arc<AtomicU64>,
    /// Keep every record inside a [`PAGE`] ([`Mode::Live`]).
    paged: bool,
}

impl FlightWriter {
    /// Create (truncate) the flight log of a run of `graph` at `path`: a
    /// channel per topic the recorder reads, the run's metadata, and in
    /// [`Mode::Compact`] the derived channels (the latency per control
    /// period of `period_steps` base steps).
    pub fn create(
        path: &Path,
        graph: &Graph,
        period_steps: u64,
        metadata: BTreeMap<String, String>,
        mode: Mode,
    ) -> Result<Self, WriteError> {
        let mio = |source| WriteError::Mcap {
            path: path.to_owned(),
            source,
        };
        let file = File::create(path).map_err(|source| WriteError::Io {
            path: path.to_owned(),
            source,
        })?;
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("atitude {}", env!("CARGO_PKG_VERSION")));
        let opts = match mode {
            // message indexes only speed up seeking, and the compaction
            // writes them; without, the recorder has less to do per chunk
            Mode::Live => opts.compression(None).use_chunks(false),
            // the loop is over (or has a core to spare: the launcher's
            // `follow`)
            Mode::Compact => opts
                .compression(Some(mcap::Compression::Zstd))
                .compression_level(1)
                // the summary, trajectory and report take the other core
                // meanwhile: zstd's worker threads only contend with them
                // (one orbit: 0.69–0.77 s single-threaded, 0.80–0.92 s with
                // two workers)
                .compression_threads(0)
                .chunk_size(Some(4 << 20)),
        };
        let end = Arc::new(AtomicU64::new(0));
        let mut mcap = opts
            .create(Sink::new(file, mode == Mode::Live, end.clone()))
            .map_err(mio)?;
        let none = BTreeMap::new();
        let mut add = |s: ros2::Schema, topic: &str| -> mcap::McapResult<u16> {
            let id = mcap.add_schema(&s.name, "ros2msg", s.text.as_bytes())?;
            mcap.add_channel(id, topic, "cdr", &none)
        };
        let mut channels = vec![None; TopicId::ALL.len()];
        for t in graph.logged() {
            channels[t as usize] = Some(add(ros2::schema(t), &channel_topic(t)).map_err(mio)?);
        }
        let mut derived_channels = [0; 3];
        let derive = match mode {
            Mode::Live => None,
            Mode::Compact => {
                for (i, d) in Derived::ALL.iter().enumerate() {
                    derived_channels[i] = add(d.schema(graph), d.topic()).map_err(mio)?;
                }
                Some(Derive::new(graph, period_steps))
            }
        };
        mcap.write_metadata(&mcap::records::Metadata {
            name: METADATA.into(),
            metadata,
        })
        .map_err(mio)?;
        let paged = mode == Mode::Live;
        if paged {
            // the loop's records start at a page
            let room = PAGE - end.load(Ordering::Relaxed) % PAGE;
            if room != PAGE {
                pad(
                    &mut mcap,
                    if room >= RECORD_HEAD {
                        room
                    } else {
                        room + PAGE
                    },
                )
                .map_err(mio)?;
            }
        }
        // the header, schemas, channels and metadata: from now on the file
        // reads as an MCAP stream
        mcap.flush().map_err(mio)?;
        Ok(Self {
            mcap,
            channels,
            derive,
            derived_channels,
            derived: Vec::new(),
            records: 0,
            path: path.to_owned(),
            newest_ns: 0,
            committed_ns: 0,
            committed_at: Instant::now(),
            buf: Vec::with_capacity(1024),
            end,
            paged,
        })
    }

    /// Before a record of `len` bytes, in [`Mode::Live`]: if it would cross
    /// a [`PAGE`] boundary, or end fewer than a padding record's 9 bytes
    /// before one, a padding record fills the page, so that every page
    /// boundary of the file is a record boundary. (A record longer than a
    /// page less 9 bytes, which no message of the loop is, is left to cross
    /// one.)
    fn keep_pages(&mut self, len: u64) -> Result<(), WriteError> {
        if !self.paged || len + RECORD_HEAD > PAGE {
            return Ok(());
        }
        let room = PAGE - self.end.load(Ordering::Relaxed) % PAGE;
        if len == room || len + RECORD_HEAD <= room {
            return Ok(());
        }
        // the room left is never less than 9 bytes: every record before
        // left either none or at least 9
        pad(&mut self.mcap, room).map_err(|source| WriteError::Mcap {
            path: self.path.clone(),
            source,
        })
    }

    fn write_derived(&mut self, sequence: u32, publish_time: u64) -> Result<(), WriteError> {
        for (which, log_time, d) in self.derived.drain(..) {
            let dh = mcap::records::MessageHeader {
                channel_id: self.derived_channels[which as usize],
                sequence,
                log_time,
                publish_time,
            };
            self.mcap
                .write_to_known_channel(&dh, &d)
                .map_err(|source| WriteError::Mcap {
                    path: self.path.clone(),
                    source,
                })?;
        }
        Ok(())
    }

    /// Append one message of a logged topic (and, compacting, its derived
    /// messages).
    pub fn append<T: Message>(&mut self, m: &T) -> Result<(), WriteError> {
        self.append_raw(T::TOPIC, m.as_bytes())
    }

    /// [`FlightWriter::append`] from a topic and a message's raw bytes.
    pub fn append_raw(&mut self, topic: TopicId, bytes: &[u8]) -> Result<(), WriteError> {
        let Some(channel) = self.channels[topic as usize] else {
            return Ok(());
        };
        let Some(h) = Header::from_bytes(&bytes[..bytes.len().min(core::mem::size_of::<Header>())])
        else {
            return Ok(());
        };
        self.buf.clear();
        self.buf.extend_from_slice(&ros2::CDR_LE);
        self.buf.extend_from_slice(bytes);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: h.seq as u32,
            log_time: h.t_sim_ns,
            publish_time: h.t_pub_mono_ns,
        };
        // opcode and length, channel, sequence, the two times, the data
        self.keep_pages(RECORD_HEAD + 2 + 4 + 8 + 8 + self.buf.len() as u64)?;
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| WriteError::Mcap {
                path: self.path.clone(),
                source,
            })?;
        if let Some(d) = &mut self.derive {
            self.derived.clear();
            d.of(topic, bytes, &mut self.derived);
            self.write_derived(h.seq as u32, h.t_pub_mono_ns)?;
        }
        self.records += 1;
        self.newest_ns = self.newest_ns.max(h.t_sim_ns);
        Ok(())
    }

    /// After a batch: hand what was written to the OS if the log has gone
    /// [`COMMIT_EVERY_NS`] of simulated time, or [`COMMIT_EVERY_WALL`] of
    /// wall time, past the last commit.
    /// Whether it did.
    pub fn batch_done(&mut self) -> Result<bool, WriteError> {
        let due = self.newest_ns >= self.committed_ns + COMMIT_EVERY_NS
            || self.committed_at.elapsed() >= COMMIT_EVERY_WALL;
        if due {
            self.write_out()?;
        }
        Ok(due)
    }

    /// Hand everything written to the OS now: the file then reads to the
    /// last message appended (the recorder, when the loop has gone idle).
    pub fn write_out(&mut self) -> Result<(), WriteError> {
        self.committed_ns = self.newest_ns;
        self.committed_at = Instant::now();
        self.mcap.flush().map_err(|source| WriteError::Mcap {
            path: self.path.clone(),
            source,
        })
    }

    /// Finish the file (the last latency periods, its summary and footer),
    /// and fsync it.
    pub fn finish(mut self) -> Result<(), WriteError> {
        if let Some(d) = &mut self.derive {
            self.derived.clear();
            d.finish(&mut self.derived);
            self.write_derived(0, 0)?;
        }
        let path = self.path.clone();
        self.mcap.finish().map_err(|source| WriteError::Mcap {
            path: path.clone(),
            source,
        })?;
        let mut out = self.mcap.into_inner();
        let io = |source| WriteError::Io {
            path: path.clone(),
            source,
        };
        out.flush().map_err(io)?;
        out.file.sync_all().map_err(io)
    }

    /// Write a metadata record `name` (the recorder's counts at the end,
    /// [`RECORDED`]).
    pub fn add_metadata(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), WriteError> {
        self.mcap
            .write_metadata(&mcap::records::Metadata {
                name: name.into(),
                metadata,
            })
            .map_err(|source| WriteError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Messages of the loop logged (the derived ones not counted).
    pub fn records(&self) -> u64 {
        self.records
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Write a padding record of `len` bytes in all ([`PAD_OPCODE`], zeros).
fn pad(mcap: &mut mcap::Writer<Sink>, len: u64) -> mcap::McapResult<()> {
    const ZEROS: [u8; 2 * PAGE as usize] = [0; 2 * PAGE as usize];
    mcap.write_private_record(
        PAD_OPCODE,
        &ZEROS[..(len - RECORD_HEAD) as usize],
        Default::default(),
    )
}

/// Rewrite the flight log at `path` of a finished run of `graph` from its
/// `contents` (as [`read`] gave them): zstd chunks, and the derived channels
/// for viewers ([`Mode::Compact`]). Written beside it and renamed over it,
/// so that the log is whole whatever happens: on an error (a full disk) the
/// recorder's file is left as it was and the copy removed.
pub fn compact(
    path: &Path,
    graph: &Graph,
    period_steps: u64,
    contents: &LogContents,
) -> Result<(), WriteError> {
    let mut c = Compactor::new(path, graph, period_steps, contents.metadata.clone())?;
    c.append(&contents.records)?;
    c.finish(&contents.recorded)
}

/// [`compact`] record by record, as the records come ([`Follower`]): the
/// copy is written beside the log, and [`Compactor::finish`] renames it
/// over the log; dropped unfinished, the copy is removed.
pub struct Compactor {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<FlightWriter>,
    appended: usize,
}

impl Compactor {
    /// Start the copy of the log at `path` of a run of `graph` (the
    /// run's `metadata`, [`METADATA`]).
    pub fn new(
        path: &Path,
        graph: &Graph,
        period_steps: u64,
        metadata: BTreeMap<String, String>,
    ) -> Result<Self, WriteError> {
        let tmp = path.with_extension("mcap.compacting");
        // a copy left by an earlier compaction (its writer may still hold
        // it open) is not written into: this one is a new file
        let _ = std::fs::remove_file(&tmp);
        let mut c = Self {
            path: path.to_owned(),
            tmp: tmp.clone(),
            writer: None,
            appended: 0,
        };
        c.writer = Some(FlightWriter::create(
            &tmp,
            graph,
            period_steps,
            metadata,
            Mode::Compact,
        )?);
        Ok(c)
    }

    /// Append the records of `records` not yet appended (`records` grows:
    /// the ones before are those of the calls before).
    pub fn append(&mut self, records: &[Record]) -> Result<(), WriteError> {
        let w = self.writer.as_mut().expect("taken only by finish");
        for r in &records[self.appended.min(records.len())..] {
            w.append_raw(r.topic, r.bytes())?;
        }
        self.appended = records.len();
        Ok(())
    }

    /// Finish the copy (with the recorder's counts, [`RECORDED`], if any)
    /// and rename it over the log.
    pub fn finish(mut self, recorded: &BTreeMap<String, String>) -> Result<(), WriteError> {
        let mut w = self.writer.take().expect("finished once");
        if !recorded.is_empty() {
            w.add_metadata(RECORDED, recorded.clone())?;
        }
        w.finish()?;
        std::fs::rename(&self.tmp, &self.path).map_err(|source| WriteError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

impl Drop for Compactor {
    fn drop(&mut self) {
        // unfinished, or not renamed: the log as the recorder wrote it
        // stays, the half-written copy goes
        // (unlinked first: what the writer writes as it is dropped goes
        // to no file anyone reads)
        if self.writer.is_some() || self.tmp.exists() {
            let _ = std::fs::remove_file(&self.tmp);
            self.writer = None;
        }
    }
}

/// Where [`repair`] keeps the cut original of `log`: `flight.mcap` →
/// `flight.cut.mcap` beside it.
pub fn cut_path(log: &Path) -> PathBuf {
    let stem = log.file_stem().unwrap_or_default().to_string_lossy();
    log.with_file_name(format!("{stem}.cut.mcap"))
}

/// Why a log was not repaired. In every case a file that reads to its last
/// whole record is left at the log's path (or, if it could not be moved
/// back, at the cut path, which the error names).
#[derive(Debug, thiserror::Error)]
pub enum RepairError {
    #[error("cannot move {from} to {to}")]
    Move {
        from: PathBuf,
        to: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("the repaired log was not written; {log} is as the recorder left it")]
    Write {
        log: PathBuf,
        #[source]
        source: WriteError,
    },
    #[error("the repaired log was not written, and the cut one stays at {cut} ({back})")]
    Back {
        cut: PathBuf,
        back: io::Error,
        #[source]
        source: WriteError,
    },
}

/// Repair the unfinished log at `log` (no footer: the recorder died), as
/// `mcap recover` would: the file is moved to `cut`, and `log` is written
/// again ([`compact`]) from what it holds (`contents`, as [`read`] gave
/// them: every whole record), with summary, chunk index and footer, so
/// that indexed readers open it. If that cannot be written (a full disk),
/// the cut file is moved back.
pub fn repair(
    log: &Path,
    cut: &Path,
    graph: &Graph,
    period_steps: u64,
    contents: &LogContents,
) -> Result<(), RepairError> {
    std::fs::rename(log, cut).map_err(|source| RepairError::Move {
        from: log.to_owned(),
        to: cut.to_owned(),
        source,
    })?;
    compact(log, graph, period_steps, contents).map_err(|source| match std::fs::rename(cut, log) {
        Ok(()) => RepairError::Write {
            log: log.to_owned(),
            source,
        },
        Err(back) => RepairError::Back {
            cut: cut.to_owned(),
            back,
            source,
        },
    })
}

/// Why a log could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("cannot read log {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("{path} is not an MCAP file (a flight log of atitude is `flight.mcap`)")]
    Magic { path: PathBuf },
}

/// Where and why a log that was not finished stops: it lacks its footer
/// (the recorder did not finish it), and may end in a damaged record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tail {
    /// Where the reading stopped: the first byte of the damaged record, or
    /// the file's size if it ends at a record boundary.
    pub at_byte: u64,
    /// Whole top-level records before it (the header, schemas, channels,
    /// metadata and messages of an unchunked live log; chunks in others).
    pub whole_records: u64,
    /// What is wrong.
    pub why: String,
}

impl std::fmt::Display for Tail {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} at byte {}, after {} whole records",
            self.why, self.at_byte, self.whole_records
        )
    }
}

/// What was read from a log.
#[derive(Debug)]
pub struct LogContents {
    pub records: Vec<Record>,
    /// Set if the file ends early or in a damaged record (a crash).
    /// Everything before it was read.
    pub tail: Option<Tail>,
    /// The run's metadata (`atitude`), if the file holds it.
    pub metadata: BTreeMap<String, String>,
    /// What the recorder received per topic ([`RECORDED`]), if it finished.
    pub recorded: BTreeMap<String, String>,
}

/// The offset of the `n`th top-level record (0: the first after the magic),
/// from the records' own lengths; at most the file's size.
fn record_start(bytes: &[u8], n: u64) -> u64 {
    let end = bytes.len() as u64;
    let mut at = MAGIC.len() as u64;
    for _ in 0..n {
        let Some(len) = bytes
            .get(at as usize + 1..at as usize + 9)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        else {
            return end;
        };
        at = at.saturating_add(9).saturating_add(len).min(end);
    }
    at
}

/// Read a whole flight log: the loop's messages (the derived channels are
/// for viewers and left out).
pub fn read(path: &Path) -> Result<LogContents, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_owned(),
        source,
    })?;
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(LogError::Magic {
            path: path.to_owned(),
        });
    }
    let mut records = Vec::new();
    let mut tail = None;
    let mut metadata = BTreeMap::new();
    let mut recorded = BTreeMap::new();
    let opts = mcap::read::Options::IgnoreEndMagic.into();
    let mut footer = false;
    let mut whole = 0u64;
    let damaged = |whole: u64, why: String| Tail {
        at_byte: record_start(&bytes, whole),
        whole_records: whole,
        why,
    };
    match mcap::read::LinearReader::new_with_options(&bytes, opts) {
        Ok(recs) => {
            for r in recs {
                match r {
                    Ok(mcap::records::Record::Metadata(m)) if m.name == METADATA => {
                        metadata = m.metadata;
                    }
                    Ok(mcap::records::Record::Metadata(m)) if m.name == RECORDED => {
                        recorded = m.metadata;
                    }
                    Ok(mcap::records::Record::Footer(_)) => footer = true,
                    Ok(_) => {}
                    Err(e) => {
                        tail = Some(damaged(whole, format!("a damaged record ({e})")));
                        break;
                    }
                }
                whole += 1;
            }
        }
        Err(e) => tail = Some(damaged(0, e.to_string())),
    }
    if !footer && tail.is_none() {
        tail = Some(damaged(
            whole,
            "the file ends before its footer (the recorder did not finish it)".into(),
        ));
    }
    match mcap::MessageStream::new_with_options(&bytes, opts) {
        Ok(stream) => {
            for m in stream {
                match m {
                    Ok(m) => {
                        let Some(topic) = topic_of_channel(&m.channel.topic) else {
                            continue;
                        };
                        if let Some(raw) = ros2::raw(&m.data) {
                            records.push(Record::raw(topic, raw));
                        }
                    }
                    Err(e) => {
                        tail.get_or_insert_with(|| damaged(whole, e.to_string()));
                        break;
                    }
                }
            }
        }
        Err(e) => {
            tail.get_or_insert_with(|| damaged(whole, e.to_string()));
        }
    }
    Ok(LogContents {
        records,
        tail,
        metadata,
        recorded,
    })
}

/// Reads the recorder's log while the recorder writes it ([`Mode::Live`]),
/// so that what follows the run need not read it again: every
/// [`Follower::poll`] takes the whole records appended since the last (a
/// record the recorder has only half handed to the OS waits for the next
/// poll). [`Follower::finish`] reads the rest once the recorder has ended,
/// and gives what [`read`] would have, if the log is whole: it ends in its
/// footer, with no damaged record and no chunk before it. Any other log
/// is for [`read`] and [`repair`].
pub struct Follower {
    path: PathBuf,
    file: Option<File>,
    reader: mcap::sans_io::linear_reader::LinearReader,
    channels: std::collections::HashMap<u16, TopicId>,
    contents: LogContents,
    footer: bool,
    /// The file followed (its inode) and the bytes read of it: a log
    /// replaced or truncated while it is read is refused.
    inode: Option<u64>,
    read_bytes: u64,
    /// Why the log is not one to follow (a damaged record, a chunk, a read
    /// error): [`Follower::finish`] then gives nothing.
    refused: Option<String>,
}

/// The longest record a [`Follower`] takes.
const FOLLOW_RECORD_LIMIT: usize = 16 << 20;

/// The most a [`Follower`] reads at a time.
const FOLLOW_READ: usize = 1 << 20;

impl Follower {
    /// Follow the log at `path` (which the recorder may not have created
    /// yet).
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_owned(),
            file: None,
            // a live log's records are messages of a few hundred bytes and
            // the summary: a longer one is a damaged length field
            reader: mcap::sans_io::linear_reader::LinearReader::new_with_options(
                mcap::sans_io::linear_reader::LinearReaderOptions::default()
                    .with_record_length_limit(FOLLOW_RECORD_LIMIT)
                    // a chunk is refused, not unpacked: a live log has none
                    .with_emit_chunks(true),
            ),
            channels: std::collections::HashMap::new(),
            contents: LogContents {
                records: Vec::new(),
                tail: None,
                metadata: BTreeMap::new(),
                recorded: BTreeMap::new(),
            },
            footer: false,
            inode: None,
            read_bytes: 0,
            refused: None,
        }
    }

    /// The records read so far.
    pub fn records(&self) -> &[Record] {
        &self.contents.records
    }

    /// The run's metadata ([`METADATA`]), once read.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.contents.metadata
    }

    /// Read what was appended since the last call; how many messages of
    /// the loop it held. At `end` (the recorder has ended), read to the end
    /// of the file.
    pub fn poll(&mut self, end: bool) -> usize {
        use mcap::sans_io::linear_reader::LinearReadEvent;
        if self.refused.is_some() {
            return 0;
        }
        if self.file.is_none() {
            use std::os::unix::fs::MetadataExt as _;
            match File::open(&self.path) {
                Ok(f) => {
                    self.inode = f.metadata().ok().map(|m| m.ino());
                    self.file = Some(f);
                }
                Err(e) if !end && e.kind() == io::ErrorKind::NotFound => return 0,
                Err(e) => {
                    self.refused = Some(format!("cannot open it: {e}"));
                    return 0;
                }
            }
        }
        // the file at the path, as long as it is: still the one being read
        {
            use std::os::unix::fs::MetadataExt as _;
            let here = std::fs::metadata(&self.path).map(|m| (m.ino(), m.len()));
            match here {
                Ok((ino, len)) if Some(ino) == self.inode && len >= self.read_bytes => {}
                _ => {
                    self.refused = Some("it was replaced or cut while it was read".into());
                    return 0;
                }
            }
        }
        let before = self.contents.records.len();
        loop {
            let event = match self.reader.next_event() {
                None => break,
                Some(Err(e)) => {
                    self.refused = Some(format!("a damaged record ({e})"));
                    break;
                }
                Some(Ok(e)) => e,
            };
            match event {
                LinearReadEvent::ReadRequest(n) => {
                    let file = self.file.as_mut().expect("opened above");
                    // what the reader needs, or more (it keeps the rest)
                    let room = self.reader.insert(n.clamp(FOLLOW_READ / 16, FOLLOW_READ));
                    let got = match io::Read::read(file, room) {
                        Ok(got) => {
                            self.read_bytes += got as u64;
                            got
                        }
                        Err(e) => {
                            self.refused = Some(format!("cannot read it: {e}"));
                            break;
                        }
                    };
                    // nothing more yet: the rest comes with a later poll
                    // (0 tells the reader the file has ended)
                    if got > 0 || end {
                        self.reader.notify_read(got);
                    }
                    if got == 0 && !end {
                        break;
                    }
                }
                LinearReadEvent::Record { data, opcode } => {
                    let why = match mcap::parse_record(opcode, data) {
                        Ok(r) => take(r, &mut self.channels, &mut self.contents, &mut self.footer),
                        Err(e) => Err(format!("a damaged record ({e})")),
                    };
                    if let Err(why) = why {
                        self.refused = Some(why);
                        break;
                    }
                }
            }
        }
        self.contents.records.len() - before
    }

    /// What the log holds once the recorder has ended (read to its end),
    /// as [`read`] gives it; `Err` with why, if the log is not whole (then
    /// [`read`] it, and [`repair`] it).
    pub fn finish(mut self) -> Result<LogContents, String> {
        self.poll(true);
        match self.refused {
            Some(why) => Err(why),
            None if !self.footer => Err("it ends before its footer".into()),
            None => Ok(self.contents),
        }
    }
}

/// One record of a followed log into `contents`: a message of a logged
/// channel, the run's metadata, the footer; `Err` for a record a live log
/// does not hold (a chunk).
fn take(
    r: mcap::records::Record<'_>,
    channels: &mut std::collections::HashMap<u16, TopicId>,
    contents: &mut LogContents,
    footer: &mut bool,
) -> Result<(), String> {
    use mcap::records::Record as R;
    match r {
        R::Channel(c) => {
            if let Some(t) = topic_of_channel(&c.topic) {
                channels.insert(c.id, t);
            }
        }
        R::Message { header, data } => {
            if let (Some(&t), Some(raw)) = (channels.get(&header.channel_id), ros2::raw(&data)) {
                contents.records.push(Record::raw(t, raw));
            }
        }
        R::Metadata(m) if m.name == METADATA => contents.metadata = m.metadata,
        R::Metadata(m) if m.name == RECORDED => contents.recorded = m.metadata,
        R::Footer(_) => *footer = true,
        R::Chunk { .. } => return Err("it holds a chunk (it is not a live log)".into()),
        _ => {}
    }
    Ok(())
}

/// Write one CSV per topic into `dir` (`truth.csv`, `gyro.csv`, …): a column
/// per scalar (`q_bi_0` … for arrays), integers as integers, floats in
/// shortest round-trip form. Returns the files written with their row counts.
pub fn export_csv(records: &[Record], dir: &Path) -> io::Result<Vec<(PathBuf, usize)>> {
    use std::collections::BTreeMap;
    std::fs::create_dir_all(dir)?;
    type Open = (BufWriter<File>, usize, PathBuf, Vec<w::Field>);
    let mut files: BTreeMap<TopicId, Open> = BTreeMap::new();
    let mut line = String::with_capacity(4096);
    for r in records {
        let topic = r.topic;
        let bytes = r.bytes();
        let (f, rows, _, fields) = match files.entry(topic) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let fields = w::layout_of(topic).fields;
                let path = dir.join(format!("{}.csv", topic.short()));
                let mut f = BufWriter::new(File::create(&path)?);
                let mut cols = Vec::new();
                for fd in &fields {
                    if fd.name.ends_with("_pad") {
                        continue;
                    }
                    if fd.count == 1 {
                        cols.push(fd.name.replace('.', "_"));
                    } else {
                        cols.extend((0..fd.count).map(|i| format!("{}_{i}", fd.name)));
                    }
                }
                writeln!(f, "{}", cols.join(","))?;
                e.insert((f, 0, path, fields))
            }
        };
        line.clear();
        for fd in fields.iter() {
            if fd.name.ends_with("_pad") {
                continue;
            }
            for i in 0..fd.count {
                use std::fmt::Write as _;
                let off = fd.offset + i * fd.kind.size();
                if !line.is_empty() {
                    line.push(',');
                }
                let _ = match fd.kind {
                    w::layout::Kind::F64 => write!(line, "{}", fd.kind.read_f64(bytes, off)),
                    _ => write!(line, "{}", fd.kind.read_u64(bytes, off)),
                };
            }
        }
        line.push('\n');
        f.write_all(line.as_bytes())?;
        *rows += 1;
    }
    let mut out = Vec::new();
    for (_, (mut f, rows, path, _)) in files {
        f.flush()?;
        out.push((path, rows));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use atitude_msgs::{Estimate, Gyro, LOOP, Truth};

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("atitude-flight-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Write `steps` steps of truth, gyro and estimate; `crash`: the writer
    /// is never finished nor flushed, as when the recorder is SIGKILLed.
    fn write(path: &Path, steps: u64, crash: bool) -> u64 {
        let meta: BTreeMap<String, String> = [("seed".to_string(), "7".to_string())].into();
        let mut wtr = FlightWriter::create(path, &LOOP, 10, meta, Mode::Live).unwrap();
        for k in 0..steps {
            let mut t = Truth::zeroed();
            t.header.step = k;
            t.header.t_sim_ns = k * 100_000_000;
            t.angles_bo_rad = [1e-3, 0.0, -2e-3];
            wtr.append(&t).unwrap();
            let mut g = Gyro::zeroed();
            g.header = t.header;
            g.header.t_pub_mono_ns = 5;
            g.rate_b_rps = [k as f64, 0.5, -1.0];
            wtr.append(&g).unwrap();
            let mut e = Estimate::zeroed();
            e.header = t.header;
            e.angles_rad = [1.1e-3, 0.0, -2e-3];
            e.p_row_major[0] = 1e-6;
            wtr.append(&e).unwrap();
            wtr.batch_done().unwrap();
        }
        let n = wtr.records();
        if crash {
            std::mem::forget(wtr);
        } else {
            wtr.finish().unwrap();
        }
        n
    }

    #[test]
    fn a_log_followed_as_it_grows_reads_as_a_finished_one_and_compacts_the_same() {
        let dir = scratch("follow");
        let done = dir.join("done.mcap");
        assert_eq!(write(&done, 40, false), 120);
        let whole = read(&done).unwrap();
        let bytes = std::fs::read(&done).unwrap();
        // the file grows in pieces that end anywhere, records cut in two
        // among them; the follower reads each whole record once, in order
        let path = dir.join("flight.mcap");
        let mut f = Follower::new(&path);
        assert_eq!(f.poll(false), 0, "no file yet");
        let mut file = File::create(&path).unwrap();
        let mut c = None;
        let mut seen = Vec::new();
        for piece in bytes.chunks(777) {
            file.write_all(piece).unwrap();
            f.poll(false);
            seen.push(f.records().len());
            if c.is_none() && !f.metadata().is_empty() {
                c = Some(Compactor::new(&path, &LOOP, 10, f.metadata().clone()).unwrap());
            }
            if let Some(c) = &mut c {
                c.append(f.records()).unwrap();
            }
        }
        assert!(seen.windows(2).all(|w| w[0] <= w[1]), "{seen:?}");
        assert!(
            seen.iter().filter(|&&n| n > 0 && n < 120).count() > 5,
            "{seen:?}"
        );
        let got = f.finish().unwrap();
        assert_eq!(got.records, whole.records);
        assert_eq!(got.metadata, whole.metadata);
        assert!(got.tail.is_none());
        // compacted as it grew: what `compact` makes of the whole log
        c.unwrap().finish(&got.recorded).unwrap();
        assert!(!path.with_extension("mcap.compacting").exists());
        let d = read(&path).unwrap();
        assert!(d.tail.is_none(), "{:?}", d.tail);
        assert_eq!(d.records, whole.records);
        compact(&done, &LOOP, 10, &whole).unwrap();
        let (a, b) = (std::fs::read(&path).unwrap(), std::fs::read(&done).unwrap());
        assert!(a == b, "{} and {} bytes", a.len(), b.len());
        // a log without its footer (the recorder died) or with a damaged
        // record is not followed: it is for `read` and `repair`
        std::fs::write(&path, &bytes[..bytes.len() - 30]).unwrap();
        let e = Follower::new(&path).finish().unwrap_err();
        assert!(e.contains("footer") || e.contains("damaged"), "{e}");
        let mut cut = bytes[..bytes.len() / 2].to_vec();
        cut.extend_from_slice(&[0x05, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff]);
        cut.extend_from_slice(&bytes[bytes.len() / 2..]);
        std::fs::write(&path, &cut).unwrap();
        let e = Follower::new(&path).finish().unwrap_err();
        assert!(e.contains("damaged"), "{e}");
        // a log replaced, or cut, while it is read is refused
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let mut f = Follower::new(&path);
        assert!(f.poll(false) > 0);
        std::fs::remove_file(&path).unwrap();
        std::fs::write(&path, &bytes).unwrap();
        let e = f.finish().unwrap_err();
        assert!(e.contains("replaced"), "{e}");
        let mut f = Follower::new(&path);
        assert!(f.poll(false) > 0);
        std::fs::write(&path, &bytes[..100]).unwrap();
        let e = f.finish().unwrap_err();
        assert!(e.contains("cut"), "{e}");
        // a compaction given up leaves the recorder's log as it was
        let c = Compactor::new(&path, &LOOP, 10, whole.metadata.clone()).unwrap();
        assert!(path.with_extension("mcap.compacting").exists());
        drop(c);
        assert!(!path.with_extension("mcap.compacting").exists());
        assert_eq!(std::fs::read(&path).unwrap(), bytes[..100]);
        // one left behind, still open, is not written into by the next
        let stale = Compactor::new(&path, &LOOP, 10, whole.metadata.clone()).unwrap();
        let mut next = Compactor::new(&path, &LOOP, 10, whole.metadata.clone()).unwrap();
        next.append(&whole.records).unwrap();
        next.finish(&whole.recorded).unwrap();
        drop(stale);
        assert!(!path.with_extension("mcap.compacting").exists());
        assert_eq!(read(&path).unwrap().records, whole.records);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn every_message_reads_back_bit_for_bit_and_a_crashed_file_up_to_its_last_record() {
        let dir = scratch("rw");
        let path = dir.join("f.mcap");
        assert_eq!(write(&path, 30, false), 90);
        let c = read(&path).unwrap();
        assert!(c.tail.is_none(), "{:?}", c.tail);
        let gyro: Vec<Gyro> = messages(&c.records).collect();
        assert_eq!(gyro.len(), 30);
        for (k, g) in gyro.iter().enumerate() {
            assert_eq!(g.header.step, k as u64);
            assert_eq!(g.rate_b_rps, [k as f64, 0.5, -1.0]);
        }
        assert_eq!(c.metadata.get("seed").map(String::as_str), Some("7"));
        // compacted: the same records and metadata, zstd chunks, and the
        // derived channels beside them
        let live = std::fs::metadata(&path).unwrap().len();
        compact(&path, &LOOP, 10, &c).unwrap();
        let d = read(&path).unwrap();
        assert!(d.tail.is_none(), "{:?}", d.tail);
        assert_eq!(d.records, c.records);
        assert_eq!(d.metadata, c.metadata);
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        let topics: Vec<&str> = summary
            .channels
            .values()
            .map(|c| c.topic.as_str())
            .collect();
        for t in [TF_TOPIC, FIGURES_TOPIC, LATENCY_TOPIC, "/atitude/gyro"] {
            assert!(topics.contains(&t), "{topics:?}");
        }
        assert!(bytes.len() as u64 > live / 10, "{} of {live}", bytes.len());
        // a crash: what was handed to the OS is on disk, at least every
        // 0.5 s of simulated time (steps 0–25; more if the test was slow
        // enough for a commit by wall time), the rest was still in the
        // writer
        assert_eq!(write(&path, 30, true), 90);
        let c = read(&path).unwrap();
        let steps: Vec<u64> = messages::<Gyro>(&c.records)
            .map(|g| g.header.step)
            .collect();
        let on_disk = steps.len() as u64;
        assert!((26..30).contains(&on_disk), "{steps:?}");
        assert_eq!(steps, (0..on_disk).collect::<Vec<_>>());
        // it ends at a record boundary: no damaged record, only no footer
        let t = c.tail.as_ref().expect("no footer");
        assert_eq!(t.at_byte, std::fs::metadata(&path).unwrap().len(), "{t}");
        assert!(t.why.contains("footer"), "{t}");
        // header, 2 × (schema, channel) per logged topic, metadata, messages,
        // and the padding that keeps the loop's records inside pages
        let bytes = std::fs::read(&path).unwrap();
        let mut at = MAGIC.len() as u64;
        let (mut starts, mut pads) = (Vec::new(), 0);
        while at < bytes.len() as u64 {
            starts.push(at);
            let len =
                u64::from_le_bytes(bytes[at as usize + 1..at as usize + 9].try_into().unwrap());
            pads += u64::from(bytes[at as usize] == PAD_OPCODE);
            at += RECORD_HEAD + len;
        }
        assert_eq!(at, bytes.len() as u64);
        let logged = LOOP.logged().len() as u64;
        assert_eq!(
            t.whole_records - pads,
            1 + 2 * logged + 1 + 3 * on_disk,
            "{t}"
        );
        // the loop's records start at a page, and no page boundary after
        // that is inside a record: a `write` cut where the kernel stops
        // copying it ends at a record boundary
        let first = starts[2 * logged as usize
            + 2
            + usize::from(bytes[starts[2 * logged as usize + 2] as usize] == PAD_OPCODE)];
        assert_eq!(first % PAGE, 0, "{starts:?}");
        assert!(bytes.len() as u64 > first + 2 * PAGE, "{}", bytes.len());
        for boundary in (first..bytes.len() as u64).step_by(PAGE as usize) {
            assert!(
                starts.contains(&boundary),
                "a record crosses byte {boundary}"
            );
        }
        assert!(pads > 1, "{pads}");
        // cut anywhere: whole messages are read, in order, and the tail
        // names the first byte of the record cut short; never an error or
        // a panic
        let bytes = std::fs::read(&path).unwrap();
        let mut seen = Vec::new();
        let mut starts = Vec::new();
        for cut in MAGIC.len()..bytes.len() {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let c = read(&path).unwrap();
            let t = c.tail.expect("cut short");
            assert!(t.at_byte <= cut as u64, "cut at {cut}: {t}");
            if t.at_byte < cut as u64 {
                assert!(t.why.contains("damaged"), "cut at {cut}: {t}");
            }
            if starts.last() != Some(&t.at_byte) {
                starts.push(t.at_byte);
            }
            let steps: Vec<u64> = messages::<Gyro>(&c.records)
                .map(|g| g.header.step)
                .collect();
            assert_eq!(
                steps,
                (0..steps.len() as u64).collect::<Vec<_>>(),
                "cut at {cut}"
            );
            if seen.last() != Some(&steps.len()) {
                seen.push(steps.len());
            }
        }
        // every whole record is read: each one, in order
        assert_eq!(seen.first(), Some(&0));
        assert_eq!(seen.last(), Some(&(on_disk as usize)));
        assert!(seen.windows(2).all(|w| w[0] < w[1]), "{seen:?}");
        // the damaged record is named where it starts: at every record's
        // first byte, the last whole record's end
        assert_eq!(starts.len() as u64, t.whole_records, "{starts:?}");
        assert!(starts.windows(2).all(|w| w[0] < w[1]), "{starts:?}");
        std::fs::write(&path, &bytes[..bytes.len() * 3 / 4]).unwrap();
        let c = read(&path).unwrap();
        let files = export_csv(&c.records, &dir).unwrap();
        assert_eq!(files.len(), 3);
        let text = std::fs::read_to_string(dir.join("gyro.csv")).unwrap();
        assert!(
            text.starts_with("header_seq,header_step,header_t_sim_ns"),
            "{text}"
        );
        assert!(text.lines().count() > 1);
        // not a flight log
        std::fs::write(&path, b"ATTLOG01").unwrap();
        assert!(matches!(read(&path), Err(LogError::Magic { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
