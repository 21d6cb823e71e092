//! The recorder's log: every message of every topic, in arrival order.
//!
//! Format: the 8-byte magic `ATTLOG01`, then records, each
//! `len: u32 LE | crc32(payload): u32 LE | payload`, the payload being the
//! bincode 2 encoding (standard, fixed-width integers) of a [`Record`]. A
//! crash can only leave an incomplete last record, which the reader reports
//! and skips: everything before it is read.

use std::fs::File;
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use atitude_msgs as w;
use atitude_msgs::graph::Visit;
use atitude_msgs::{Header, Layout, Message, TopicId};

/// Magic bytes at the start of a log.
pub const MAGIC: &[u8; 8] = b"ATTLOG01";

/// One logged message: its topic and its raw bytes (the `#[repr(C)]`
/// payload, native endian).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    pub topic: TopicId,
    bytes: Vec<u8>,
}

impl Record {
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

fn cfg() -> impl bincode::config::Config {
    bincode::config::standard().with_fixed_int_encoding()
}

/// Appends records to a log.
pub struct LogWriter {
    out: BufWriter<File>,
    buf: Vec<u8>,
    records: u64,
    path: PathBuf,
}

impl LogWriter {
    /// Create (truncate) a log file.
    pub fn create(path: &Path) -> io::Result<Self> {
        let mut out = BufWriter::with_capacity(1 << 16, File::create(path)?);
        out.write_all(MAGIC)?;
        Ok(Self {
            out,
            buf: Vec::with_capacity(1024),
            records: 0,
            path: path.to_owned(),
        })
    }

    /// Append one message (buffered). The record is the bincode 2
    /// encoding of the topic's index (u32) and of the message.
    pub fn append<T: Message>(&mut self, m: &T) -> io::Result<()> {
        self.buf.clear();
        bincode::encode_into_std_write(T::TOPIC as u32, &mut self.buf, cfg())
            .and_then(|_| bincode::encode_into_std_write(m, &mut self.buf, cfg()))
            .map_err(io::Error::other)?;
        let len = self.buf.len() as u32;
        let crc = crc32fast::hash(&self.buf);
        self.out.write_all(&len.to_le_bytes())?;
        self.out.write_all(&crc.to_le_bytes())?;
        self.out.write_all(&self.buf)?;
        self.records += 1;
        Ok(())
    }

    /// Hand everything buffered to the OS.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Flush and fsync.
    pub fn sync(&mut self) -> io::Result<()> {
        self.out.flush()?;
        self.out.get_ref().sync_all()
    }

    /// Records written.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Why a log could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("cannot read log {path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path} is not an atitude log (bad magic)")]
    Magic { path: PathBuf },
}

/// What was read from a log.
#[derive(Debug)]
pub struct LogContents {
    pub records: Vec<Record>,
    /// Set if the file ends in an incomplete or corrupt record (a crash):
    /// byte offset and what is wrong. Everything before it was read.
    pub tail: Option<(u64, String)>,
}

/// Read a whole log.
pub fn read(path: &Path) -> Result<LogContents, LogError> {
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|source| LogError::Io {
            path: path.to_owned(),
            source,
        })?;
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(LogError::Magic {
            path: path.to_owned(),
        });
    }
    let mut records = Vec::new();
    let mut at = MAGIC.len();
    let mut tail = None;
    while at < bytes.len() {
        if bytes.len() - at < 8 {
            tail = Some((
                at as u64,
                format!(
                    "{} trailing bytes, an incomplete record header",
                    bytes.len() - at
                ),
            ));
            break;
        }
        let len = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")) as usize;
        let crc = u32::from_le_bytes(bytes[at + 4..at + 8].try_into().expect("4 bytes"));
        let start = at + 8;
        if bytes.len() - start < len {
            tail = Some((
                at as u64,
                format!("incomplete record: {} of {len} bytes", bytes.len() - start),
            ));
            break;
        }
        let payload = &bytes[start..start + len];
        if crc32fast::hash(payload) != crc {
            tail = Some((at as u64, "record checksum mismatch".into()));
            break;
        }
        match decode(payload) {
            Ok(r) => records.push(r),
            Err(e) => {
                tail = Some((at as u64, format!("undecodable record: {e}")));
                break;
            }
        }
        at = start + len;
    }
    Ok(LogContents { records, tail })
}

/// One record from its bincode bytes: the topic index, then the message.
fn decode(payload: &[u8]) -> Result<Record, String> {
    let (index, n): (u32, usize) =
        bincode::decode_from_slice(payload, cfg()).map_err(|e| e.to_string())?;
    let topic = *TopicId::ALL
        .get(index as usize)
        .ok_or_else(|| format!("no topic {index}"))?;
    struct Decode<'a>(&'a [u8]);
    impl Visit for Decode<'_> {
        type Out = Result<Record, String>;
        fn visit<T: Message>(self) -> Self::Out {
            let (m, _): (T, usize) =
                bincode::decode_from_slice(self.0, cfg()).map_err(|e| e.to_string())?;
            Ok(Record::of(&m))
        }
    }
    topic.visit(Decode(&payload[n..]))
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

    #[test]
    fn truncated_tail_loses_only_the_last_record() {
        let dir = std::env::temp_dir().join(format!("atitude-log-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.log");
        let mut wtr = LogWriter::create(&path).unwrap();
        for k in 0..10u64 {
            let mut g = w::Gyro::zeroed();
            g.header.step = k;
            g.rate_b_rps = [k as f64, 0.5, -1.0];
            wtr.append(&g).unwrap();
        }
        wtr.sync().unwrap();
        let full = std::fs::read(&path).unwrap();
        let c = read(&path).unwrap();
        assert_eq!(c.records.len(), 10);
        assert!(c.tail.is_none());
        // cut inside the last record
        std::fs::write(&path, &full[..full.len() - 5]).unwrap();
        let c = read(&path).unwrap();
        assert_eq!(c.records.len(), 9);
        assert!(
            c.tail.as_ref().unwrap().1.contains("incomplete record"),
            "{:?}",
            c.tail
        );
        // corrupt a byte of the last record's payload
        let mut bad = full.clone();
        let n = bad.len();
        bad[n - 3] ^= 0xff;
        std::fs::write(&path, &bad).unwrap();
        let c = read(&path).unwrap();
        assert_eq!(c.records.len(), 9);
        assert!(c.tail.unwrap().1.contains("checksum"));
        let files = export_csv(&read(&path).unwrap().records, &dir).unwrap();
        assert_eq!(files[0].1, 9);
        let text = std::fs::read_to_string(dir.join("gyro.csv")).unwrap();
        assert!(
            text.starts_with("header_seq,header_step,header_t_sim_ns"),
            "{text}"
        );
        assert!(
            text.lines().nth(9).unwrap().contains(",8,0,0,0,0,8,0.5,-1"),
            "{text}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
