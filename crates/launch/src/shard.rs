//! Campaign shards: `atitude mc --shard I/K` runs one K-th of a campaign
//! and writes its mergeable state; `atitude mc merge` checks that a set of
//! shard files is one whole campaign and merges them. The merge is exact
//! ([`CampaignState`]), so the merged `campaign.json` is the unsharded
//! campaign's byte for byte, for any K and any merge order.
//!
//! A shard file (`shard-IIII-of-KKKK.mcshard`) is three parts:
//! 1. the line `atitude campaign shard 1` (the format's version);
//! 2. one line of JSON, the [`ShardHeader`]: who made it, from which
//!    scenario and seed, which runs, and the payload's length and CRC-32
//!    (`head -2 FILE` shows it);
//! 3. the payload: the resolved scenario and the [`CampaignState`], in
//!    bincode.

use std::path::{Path, PathBuf};

use atitude_scenario::Scenario;
use atitude_sim::campaign::{Campaign, CampaignState, finish};
use serde::{Deserialize, Serialize};

/// The first line of a shard file.
const MAGIC: &str = "atitude campaign shard";
/// The version of the shard format this build writes and reads.
pub const FORMAT: u32 = 1;
/// The file name's extension.
pub const EXTENSION: &str = "mcshard";

/// The shard index and count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardSpec {
    pub index: usize,
    pub count: usize,
}

/// Environment variables that carry a batch engine's task index, that
/// `--shard auto/K` reads (if several are set, they must agree).
pub const INDEX_VARIABLES: [&str; 3] = [
    "ATITUDE_SHARD_INDEX",
    "SLURM_ARRAY_TASK_ID",
    "JOB_COMPLETION_INDEX",
];

impl ShardSpec {
    /// Parse `I/K` (0 ≤ I < K), or `auto/K` with I from the first variable
    /// of [`INDEX_VARIABLES`] that is set (`env` looks them up).
    pub fn parse(text: &str, env: impl Fn(&str) -> Option<String>) -> Result<Self, String> {
        let (i, k) = text
            .split_once('/')
            .ok_or_else(|| format!("--shard {text}: expected I/K, e.g. 0/4 or auto/4"))?;
        let count: usize = k
            .trim()
            .parse()
            .ok()
            .filter(|&k| k >= 1)
            .ok_or_else(|| format!("--shard {text}: K must be a whole number ≥ 1"))?;
        let (index_text, from) = if i.trim() == "auto" {
            let set: Vec<(&str, String)> = INDEX_VARIABLES
                .iter()
                .filter_map(|v| env(v).map(|x| (*v, x)))
                .collect();
            // two engines' indices that disagree (an index exported in the
            // shell that submitted the job): say so rather than pick one
            if let Some((a, b)) = set
                .iter()
                .zip(set.iter().skip(1))
                .find(|(a, b)| a.1.trim() != b.1.trim())
            {
                return Err(format!(
                    "--shard {text}: ${}={} and ${}={} disagree; unset one",
                    a.0, a.1, b.0, b.1
                ));
            }
            set.into_iter()
                .next()
                .map(|(v, x)| (x, format!(" (from ${v})")))
                .ok_or_else(|| {
                    format!(
                        "--shard {text}: none of {} is set",
                        INDEX_VARIABLES.map(|v| format!("${v}")).join(", ")
                    )
                })?
        } else {
            (i.to_string(), String::new())
        };
        let index: usize = index_text.trim().parse().map_err(|_| {
            format!("--shard {text}: the index `{index_text}`{from} is not a whole number")
        })?;
        if index >= count {
            return Err(format!(
                "--shard {text}: the index {index}{from} must be below {count} (shards are numbered 0 to {})",
                count - 1
            ));
        }
        Ok(Self { index, count })
    }

    /// The runs of this shard out of `runs`: a contiguous block, the blocks
    /// of all shards covering `0..runs` once.
    pub fn range(&self, runs: usize) -> std::ops::Range<usize> {
        (self.index * runs / self.count)..((self.index + 1) * runs / self.count)
    }

    /// The shard's file name.
    pub fn file_name(&self) -> String {
        format!("shard-{:04}-of-{:04}.{EXTENSION}", self.index, self.count)
    }
}

impl std::fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What a shard file says of itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardHeader {
    pub atitude_version: String,
    pub scenario: String,
    /// CRC-32 of the resolved scenario (overrides applied), hex.
    pub scenario_fingerprint: String,
    pub seed: u64,
    /// Runs of the whole campaign.
    pub runs: usize,
    pub shard: usize,
    pub shards: usize,
    /// This shard's runs: `first_run..end_run`.
    pub first_run: usize,
    pub end_run: usize,
    pub payload_bytes: u64,
    pub payload_crc32: String,
}

#[derive(Serialize, Deserialize)]
struct Payload {
    scenario_toml: String,
    state: CampaignState,
}

/// Why a shard could not be written, read or merged. Every variant names
/// the file, and the shard when it is known.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not an atitude campaign shard (its first line is not `{MAGIC} N`)", path.display())]
    NotAShard { path: PathBuf },
    #[error("{}: shard format {found}, this atitude reads format {FORMAT}", path.display())]
    Format { path: PathBuf, found: String },
    #[error("{}: the header is damaged: {why}", path.display())]
    Header { path: PathBuf, why: String },
    #[error("{}: shard {shard} is cut short: {got} of its {want} payload bytes", path.display())]
    CutShort {
        path: PathBuf,
        shard: String,
        got: u64,
        want: u64,
    },
    #[error("{}: shard {shard} is corrupt: {why}", path.display())]
    Corrupt {
        path: PathBuf,
        shard: String,
        why: String,
    },
    #[error("{}: shard {shard} {what}", path.display())]
    Mismatch {
        path: PathBuf,
        shard: String,
        what: String,
    },
    #[error("shard {shard} is given twice: {} and {}", first.display(), second.display())]
    Twice {
        shard: String,
        first: PathBuf,
        second: PathBuf,
    },
    #[error("shard {shard} is missing (runs {first}–{last}, seeds {seed_first}–{seed_last})")]
    Missing {
        shard: String,
        first: usize,
        last: usize,
        seed_first: u64,
        seed_last: u64,
    },
    #[error("no shard file (*.{EXTENSION}) in {}", dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", "))]
    NoShards { dirs: Vec<PathBuf> },
    #[error("{}: shard {shard}: its scenario does not load again: {why}", path.display())]
    Scenario {
        path: PathBuf,
        shard: String,
        why: String,
    },
    #[error("{what}")]
    Encode { what: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ShardError + '_ {
    move |source| ShardError::Io {
        path: path.to_owned(),
        source,
    }
}

fn bincode_config() -> impl bincode::config::Config {
    // a damaged length cannot ask for more than 4 GiB
    bincode::config::standard().with_limit::<{ 1 << 32 }>()
}

/// The fingerprint of a resolved scenario.
fn fingerprint(toml: &str) -> String {
    format!("{:08x}", crc32fast::hash(toml.as_bytes()))
}

/// Write the state of shard `spec` of the campaign of `sc` (`runs` in all)
/// to `dir/<spec.file_name()>`, through a temporary file and a rename, so
/// a shard file is whole or absent.
pub fn write(
    dir: &Path,
    sc: &Scenario,
    runs: usize,
    spec: ShardSpec,
    state: CampaignState,
) -> Result<PathBuf, ShardError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let scenario_toml = sc.resolved_toml().map_err(|e| ShardError::Encode {
        what: format!("the scenario does not serialise: {e}"),
    })?;
    let range = spec.range(runs);
    let payload = bincode::serde::encode_to_vec(
        Payload {
            scenario_toml: scenario_toml.clone(),
            state,
        },
        bincode_config(),
    )
    .map_err(|e| ShardError::Encode {
        what: format!("shard {spec}: {e}"),
    })?;
    let header = ShardHeader {
        atitude_version: env!("CARGO_PKG_VERSION").to_string(),
        scenario: sc.name.clone(),
        scenario_fingerprint: fingerprint(&scenario_toml),
        seed: sc.seed,
        runs,
        shard: spec.index,
        shards: spec.count,
        first_run: range.start,
        end_run: range.end,
        payload_bytes: payload.len() as u64,
        payload_crc32: format!("{:08x}", crc32fast::hash(&payload)),
    };
    let mut bytes = format!(
        "{MAGIC} {FORMAT}\n{}\n",
        serde_json::to_string(&header).map_err(|e| ShardError::Encode {
            what: e.to_string()
        })?
    )
    .into_bytes();
    bytes.extend_from_slice(&payload);
    let path = dir.join(spec.file_name());
    let tmp = dir.join(format!(".{}.{}.tmp", spec.file_name(), std::process::id()));
    let written = std::fs::write(&tmp, &bytes).and_then(|()| std::fs::rename(&tmp, &path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(&path)(e));
    }
    Ok(path)
}

/// A shard file read back: its header, scenario text and state.
pub struct Shard {
    pub path: PathBuf,
    pub header: ShardHeader,
    scenario_toml: String,
    state: CampaignState,
}

/// Read one shard file, checking its format, length and CRC.
pub fn read(path: &Path) -> Result<Shard, ShardError> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    let line = |from: usize| -> Option<(&[u8], usize)> {
        let n = bytes.get(from..)?.iter().position(|&b| b == b'\n')?;
        Some((&bytes[from..from + n], from + n + 1))
    };
    let not_a_shard = || ShardError::NotAShard {
        path: path.to_owned(),
    };
    let (first, at) = line(0).ok_or_else(not_a_shard)?;
    let first = std::str::from_utf8(first).map_err(|_| not_a_shard())?;
    let version = first
        .strip_prefix(MAGIC)
        .and_then(|v| v.strip_prefix(' '))
        .ok_or_else(not_a_shard)?;
    if version != FORMAT.to_string() {
        return Err(ShardError::Format {
            path: path.to_owned(),
            found: version.to_string(),
        });
    }
    let (head, at) = line(at).ok_or_else(|| ShardError::Header {
        path: path.to_owned(),
        why: "the file ends inside it".into(),
    })?;
    let header: ShardHeader = serde_json::from_slice(head).map_err(|e| ShardError::Header {
        path: path.to_owned(),
        why: e.to_string(),
    })?;
    let shard = format!("{}/{}", header.shard, header.shards);
    // the header is not under the CRC: its fields must agree with each other
    let spec = ShardSpec {
        index: header.shard,
        count: header.shards,
    };
    if header.shards == 0 || header.shard >= header.shards {
        return Err(ShardError::Header {
            path: path.to_owned(),
            why: format!("shard {shard} is not a shard index below its count"),
        });
    }
    if spec.range(header.runs) != (header.first_run..header.end_run) {
        return Err(ShardError::Header {
            path: path.to_owned(),
            why: format!(
                "runs {}..{} are not those of shard {shard} of {} runs ({:?})",
                header.first_run,
                header.end_run,
                header.runs,
                spec.range(header.runs)
            ),
        });
    }
    let payload = &bytes[at..];
    let got = payload.len() as u64;
    if got < header.payload_bytes {
        return Err(ShardError::CutShort {
            path: path.to_owned(),
            shard,
            got,
            want: header.payload_bytes,
        });
    }
    let corrupt = |why: String| ShardError::Corrupt {
        path: path.to_owned(),
        shard: shard.clone(),
        why,
    };
    if got > header.payload_bytes {
        return Err(corrupt(format!(
            "{} bytes after the payload's {}",
            got - header.payload_bytes,
            header.payload_bytes
        )));
    }
    let crc = format!("{:08x}", crc32fast::hash(payload));
    if crc != header.payload_crc32 {
        return Err(corrupt(format!(
            "payload CRC-32 {crc}, the header says {}",
            header.payload_crc32
        )));
    }
    let (p, _): (Payload, usize) = bincode::serde::decode_from_slice(payload, bincode_config())
        .map_err(|e| corrupt(format!("the payload does not decode: {e}")))?;
    if fingerprint(&p.scenario_toml) != header.scenario_fingerprint {
        return Err(corrupt(
            "the scenario does not match its fingerprint".into(),
        ));
    }
    if !p.state.holds_exactly(header.first_run..header.end_run) {
        return Err(corrupt(format!(
            "it holds other runs than {}–{}",
            header.first_run,
            header.end_run.saturating_sub(1)
        )));
    }
    Ok(Shard {
        path: path.to_owned(),
        header,
        scenario_toml: p.scenario_toml,
        state: p.state,
    })
}

/// The shard files named by `args`: each a shard file, or a folder whose
/// `*.mcshard` files are taken (sorted by name).
pub fn find(args: &[PathBuf]) -> Result<Vec<PathBuf>, ShardError> {
    let mut files = Vec::new();
    for a in args {
        if a.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(a)
                .map_err(io(a))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().is_some_and(|x| x == EXTENSION)
                        && !p
                            .file_name()
                            .is_some_and(|n| n.to_string_lossy().starts_with('.'))
                })
                .collect();
            found.sort();
            files.extend(found);
        } else {
            // a file, or a path that does not exist (read says so)
            files.push(a.clone());
        }
    }
    if files.is_empty() {
        return Err(ShardError::NoShards {
            dirs: args.to_vec(),
        });
    }
    Ok(files)
}

/// A merged campaign.
pub struct Merged {
    pub scenario: Scenario,
    pub campaign: Campaign,
    pub shards: usize,
}

/// Read the shard files `files`, check that they are every shard of one
/// campaign, once, made by this atitude, and merge them in the order given.
pub fn merge(files: &[PathBuf]) -> Result<Merged, ShardError> {
    if files.is_empty() {
        return Err(ShardError::NoShards { dirs: Vec::new() });
    }
    let mut shards: Vec<Shard> = Vec::with_capacity(files.len());
    for f in files {
        let s = read(f)?;
        if let Some(first) = shards.first() {
            check_same(first, &s)?;
        } else if s.header.atitude_version != env!("CARGO_PKG_VERSION") {
            return Err(ShardError::Mismatch {
                path: s.path.clone(),
                shard: format!("{}/{}", s.header.shard, s.header.shards),
                what: format!(
                    "was made by atitude {}, this is atitude {}: run it again with this version",
                    s.header.atitude_version,
                    env!("CARGO_PKG_VERSION")
                ),
            });
        }
        if let Some(other) = shards.iter().find(|o| o.header.shard == s.header.shard) {
            return Err(ShardError::Twice {
                shard: format!("{}/{}", s.header.shard, s.header.shards),
                first: other.path.clone(),
                second: s.path,
            });
        }
        shards.push(s);
    }
    let h = shards[0].header.clone();
    for index in 0..h.shards {
        if !shards.iter().any(|s| s.header.shard == index) {
            let spec = ShardSpec {
                index,
                count: h.shards,
            };
            let r = spec.range(h.runs);
            return Err(ShardError::Missing {
                shard: spec.to_string(),
                first: r.start,
                last: r.end.saturating_sub(1),
                seed_first: h.seed.wrapping_add(r.start as u64),
                seed_last: h.seed.wrapping_add(r.end.saturating_sub(1) as u64),
            });
        }
    }
    let first = &shards[0];
    let scenario = Scenario::parse(
        &first.scenario_toml,
        &first.path.with_file_name("scenario.toml"),
    )
    .map_err(|e| ShardError::Scenario {
        path: first.path.clone(),
        shard: format!("{}/{}", h.shard, h.shards),
        why: e.to_string(),
    })?;
    let n = shards.len();
    let mut state = CampaignState::default();
    for s in shards {
        state.merge(s.state);
    }
    Ok(Merged {
        campaign: finish(&scenario, h.runs, state),
        scenario,
        shards: n,
    })
}

/// `s` is a shard of the same campaign as `first`.
fn check_same(first: &Shard, s: &Shard) -> Result<(), ShardError> {
    let (a, b) = (&first.header, &s.header);
    let theirs = first.path.display();
    let what = if b.atitude_version != a.atitude_version {
        Some(format!(
            "was made by atitude {}, shard {}/{} ({theirs}) by atitude {}",
            b.atitude_version, a.shard, a.shards, a.atitude_version
        ))
    } else if b.seed != a.seed {
        Some(format!(
            "was run with seed {}, shard {}/{} ({theirs}) with seed {}",
            b.seed, a.shard, a.shards, a.seed
        ))
    } else if b.scenario != a.scenario || b.scenario_fingerprint != a.scenario_fingerprint {
        Some(format!(
            "was run with another scenario: `{}` (fingerprint {}), shard {}/{} ({theirs}) with `{}` (fingerprint {})",
            b.scenario,
            b.scenario_fingerprint,
            a.shard,
            a.shards,
            a.scenario,
            a.scenario_fingerprint
        ))
    } else if b.runs != a.runs || b.shards != a.shards {
        Some(format!(
            "is one of {} shards of {} runs, shard {}/{} ({theirs}) one of {} shards of {} runs",
            b.shards, b.runs, a.shard, a.shards, a.shards, a.runs
        ))
    } else {
        None
    };
    match what {
        None => Ok(()),
        Some(what) => Err(ShardError::Mismatch {
            path: s.path.clone(),
            shard: format!("{}/{}", b.shard, b.shards),
            what,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| vars.iter().find(|v| v.0 == k).map(|v| v.1.to_string())
    }

    #[test]
    fn shard_specs() {
        let none = env(&[]);
        assert_eq!(
            ShardSpec::parse("2/4", &none),
            Ok(ShardSpec { index: 2, count: 4 })
        );
        let slurm = env(&[("SLURM_ARRAY_TASK_ID", "3")]);
        assert_eq!(
            ShardSpec::parse("auto/4", &slurm),
            Ok(ShardSpec { index: 3, count: 4 })
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "1")]);
        assert_eq!(ShardSpec::parse("auto/2", &k8s).map(|s| s.index), Ok(1));
        for (text, says) in [
            ("4/4", "must be below 4"),
            ("1", "expected I/K"),
            ("1/0", "K must be"),
            ("x/3", "not a whole number"),
            ("auto/3", "none of $ATITUDE_SHARD_INDEX"),
        ] {
            let e = ShardSpec::parse(text, &none).unwrap_err();
            assert!(e.contains(says), "{text}: {e}");
        }
        let e = ShardSpec::parse("auto/2", &slurm).unwrap_err();
        assert!(e.contains("(from $SLURM_ARRAY_TASK_ID)"), "{e}");
        let both = env(&[("SLURM_ARRAY_TASK_ID", "3"), ("ATITUDE_SHARD_INDEX", "1")]);
        let e = ShardSpec::parse("auto/4", &both).unwrap_err();
        assert!(e.contains("disagree"), "{e}");
        let same = env(&[("SLURM_ARRAY_TASK_ID", "2"), ("ATITUDE_SHARD_INDEX", "2")]);
        assert_eq!(ShardSpec::parse("auto/4", &same).map(|s| s.index), Ok(2));
    }

    /// The shards' blocks cover every run once, for any K.
    #[test]
    fn ranges_cover_every_run_once() {
        for runs in [0, 1, 7, 40, 10_001] {
            for count in [1, 2, 3, 4, 16, 50] {
                let mut next = 0;
                for index in 0..count {
                    let r = ShardSpec { index, count }.range(runs);
                    assert_eq!(r.start, next, "{runs} runs, {index}/{count}");
                    next = r.end;
                }
                assert_eq!(next, runs);
            }
        }
    }
}
