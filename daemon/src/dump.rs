//! Field parameter dumps: what the planner ran with, in files an operator can keep and load.
//!
//! Two formats, both carrying every row of [`TABLE`]:
//!
//! - `.parm` ([`to_parm`]), the MAVProxy / Mission Planner parameter file: one `NAME VALUE`
//!   per line, `#` starts a comment (to the end of the line), commas count as spaces, blank
//!   lines are skipped. MAVProxy loads it with `param load FILE`. The header comment names the
//!   robot, the time and the config hash; each row is preceded by a comment with its unit,
//!   bounds, default, scope and meaning (whole-line comments only: older MAVProxy versions do
//!   not strip comments after a value). The last line is the end line `# end crc32 1a2b3c4d`:
//!   the CRC-32 (IEEE 802.3, as zlib and crc32fast compute it) of every byte before that
//!   line, in 8 lower-case hex digits. A whole-line comment, so MAVProxy skips it; serpd
//!   refuses a `.parm` without it, with another checksum, or with anything but whitespace
//!   after it ([`EndCheck::Required`]), so a file cut short (`MPC_RHO 400` cut to `4`) or
//!   changed after it was written is not loaded. A `.parm` saved by MAVProxy or edited by
//!   hand has no valid end line: load it with [`EndCheck::Skip`] (`--no-check`).
//! - JSON ([`to_json`]): `{robot_id, time, config_hash, params: [{name, key, value, unit, min,
//!   max, default, scope, description}], ase_history: []}`.
//!
//! Values are written as the shortest decimal that reads back to the same f64, so a dump
//! loads back bit-exact; parsed as f32 (what MAVProxy sends as REAL32) such a decimal gives
//! the f32 nearest to the value, the same one the PARAM protocol announces.
//!
//! A JSON dump needs no end line: cut short, it is not JSON.
//!
//! [`load`] / [`parse`] check a whole file before returning anything — end line, syntax, names,
//! duplicates, table bounds and the cross-parameter rules (applied to a copy of the current
//! parameters) — and every error names the file and the line (`.parm`) or the JSON path.
//! [`write_atomic`] replaces a file so that no reader ever sees a partial one.

use crate::param_protocol::by_name;
use crate::regular_file::{self, TEXT_LIMIT};
use serde::Serialize;
use serp_core::params::{ParamError, ParamId, PlannerParams, Scope, TABLE, check};
use std::fmt;
use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

/// Where and when a dump was taken; goes into the header of both formats.
#[derive(Clone, Copy, Debug)]
pub struct DumpInfo<'a> {
    /// Which robot the values come from (free text, e.g. its hostname).
    pub robot_id: &'a str,
    /// When the values were read.
    pub time: SystemTime,
    /// [`config_hash`] of the configuration file the daemon started from.
    pub config_hash: u64,
    /// The daemon's local replanning episodes
    /// ([`EpisodeReport`](crate::recovery::EpisodeReport)s as JSON; an empty array when
    /// dumping from a config file).
    pub ase_history: &'a serde_json::Value,
}

/// FNV-1a, 64 bit, of `bytes`: a cheap fingerprint telling whether two dumps came from the
/// same configuration file. Not a cryptographic hash.
pub fn config_hash(bytes: &[u8]) -> u64 {
    const OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    bytes
        .iter()
        .fold(OFFSET_BASIS, |h, &b| (h ^ u64::from(b)).wrapping_mul(PRIME))
}

/// How a [`config_hash`] is written in dumps.
fn hash_text(hash: u64) -> String {
    format!("fnv1a64:{hash:016x}")
}

/// `time` as RFC 3339 UTC to the second, e.g. `2026-12-13T17:05:09Z`; times before 1970
/// are written as the epoch.
pub fn rfc3339(time: SystemTime) -> String {
    let secs = time.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (year, month, day) = civil_date(secs / 86_400);
    let s = secs % 86_400;
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        s / 3600,
        s / 60 % 60,
        s % 60
    )
}

/// The time an [`rfc3339`] text stands for [unix seconds]; `None` for any other text
/// (another layout, an impossible date, a time before 1970).
pub fn parse_rfc3339(text: &str) -> Option<u64> {
    let field = |from: usize, to: usize| text.get(from..to)?.parse::<u64>().ok();
    let (year, month, day) = (field(0, 4)?, field(5, 7)?, field(8, 10)?);
    let (hour, minute, second) = (field(11, 13)?, field(14, 16)?, field(17, 19)?);
    let days = civil_days(year, month, day)?;
    let secs = days * 86_400 + hour * 3600 + minute * 60 + second;
    (rfc3339(UNIX_EPOCH + std::time::Duration::from_secs(secs)) == text).then_some(secs)
}

/// Days since 1970-01-01 of a proleptic Gregorian date from 1970 on (H. Hinnant's
/// `days_from_civil`); `None` for a month outside 1–12, day 0 or a year before 1970.
fn civil_days(year: u64, month: u64, day: u64) -> Option<u64> {
    if !(1..=12).contains(&month) || day == 0 || year < 1970 {
        return None;
    }
    let y = if month <= 2 { year - 1 } else { year };
    let (era, yoe) = (y / 400, y % 400);
    let mp = if month > 2 { month - 3 } else { month + 9 };
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    Some(era * 146_097 + doe - 719_468)
}

/// Proleptic Gregorian (year, month, day) of a day count since 1970-01-01 (H. Hinnant's
/// `civil_from_days`, for days ≥ 0).
fn civil_date(days: u64) -> (u64, u64, u64) {
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z % 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + u64::from(month <= 2);
    (year, month, day)
}

/// How a `.parm` end line starts; 8 hex digits of the CRC-32 follow.
const END_PREFIX: &str = "# end crc32 ";

/// The `.parm` dump of `params`: header comment, one commented `NAME VALUE` row per
/// parameter in table order, then the end line with the checksum of all that.
pub fn to_parm(params: &PlannerParams, info: &DumpInfo) -> String {
    let mut text = format!(
        "# serp planner parameters\n# robot: \"{}\"\n# time: {}\n# config: {}\n# ASE: {}\n",
        info.robot_id.escape_debug(),
        rfc3339(info.time),
        hash_text(info.config_hash),
        ase_summary(info.ase_history)
    );
    for s in &TABLE {
        text.push_str(&format!(
            "\n# [{}] {} to {}, default {}, {}: {}\n{:<16} {}\n",
            s.unit,
            s.min,
            s.max,
            s.default,
            scope_text(s.scope),
            s.description,
            s.name,
            params.get(s.id)
        ));
    }
    let crc = crc32fast::hash(text.as_bytes());
    text.push_str(&format!("{END_PREFIX}{crc:08x}\n"));
    text
}

/// Whether a `.parm` file must carry a valid end line (JSON dumps need none).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndCheck {
    /// It must: the files serpd writes (dumps, the parameter state file).
    Required,
    /// It need not (`serpd params load --no-check`): a `.parm` saved by MAVProxy, which has
    /// no end line, or one edited by hand, whose checksum no longer matches.
    Skip,
}

/// The text of a `.parm` file before its end line, once that line is there, names the
/// checksum of that text, and is followed by nothing but whitespace.
fn before_end_line<'t>(text: &'t str, found: &Collector) -> Result<&'t str, DumpError> {
    let mut offset = 0;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        let Some(stated) = line.strip_prefix(END_PREFIX) else {
            offset += line.len();
            continue;
        };
        let number = i + 1;
        let stated = stated.trim_end();
        let end = |what: String| found.error(Place::Line(number), Problem::End(what));
        let crc = Some(stated)
            .filter(|d| d.len() == 8)
            .and_then(|d| u32::from_str_radix(d, 16).ok())
            .ok_or_else(|| end(format!("end line: `{stated}` is not 8 hex digits")))?;
        let body = &text[..offset];
        let actual = crc32fast::hash(body.as_bytes());
        if actual != crc {
            return Err(end(format!(
                "end line: the checksum is {crc:08x} but the text before it sums to \
                 {actual:08x}: the file was changed or damaged after it was written (edited \
                 by hand? `serpd params load --no-check` skips the check)"
            )));
        }
        let rest = &text[offset + line.len()..];
        if let Some(at) = rest.find(|c: char| !c.is_whitespace()) {
            let line = number + 1 + rest[..at].matches('\n').count();
            let what = "text after the end line (two files joined?)".to_owned();
            return Err(found.error(Place::Line(line), Problem::End(what)));
        }
        return Ok(body);
    }
    let what = format!(
        "no end line `{END_PREFIX}…`: the file is cut short, or serpd did not write it \
         (a .parm saved by MAVProxy has none: `serpd params load --no-check` loads it)"
    );
    Err(found.error(Place::File, Problem::End(what)))
}

/// The ASE history in one comment line: how many episodes, and how the last one ended
/// (the JSON dump has the epochs).
fn ase_summary(history: &serde_json::Value) -> String {
    let episodes = history.as_array().map_or(&[][..], Vec::as_slice);
    let Some(last) = episodes.last() else {
        return "no local replanning episodes".into();
    };
    let end = match &last["end"] {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    let epochs = last["epochs"].as_array().map_or(0, Vec::len);
    format!(
        "{} episodes; last: {}, {epochs} epochs, ended {}",
        episodes.len(),
        last["failure"].as_str().unwrap_or("?").escape_debug(),
        end.escape_debug()
    )
}

/// How a scope reads in a `.parm` comment.
fn scope_text(scope: Scope) -> &'static str {
    match scope {
        Scope::Live => "live",
        Scope::Restart => "restart",
    }
}

/// The JSON dump document.
#[derive(Serialize)]
struct JsonDump<'a> {
    robot_id: &'a str,
    /// RFC 3339 UTC.
    time: String,
    config_hash: String,
    params: Vec<JsonParam>,
    /// ASE's record of its adaptations (episodes with their epochs).
    ase_history: &'a serde_json::Value,
}

/// One row of [`JsonDump::params`]: the table row with the value in force.
#[derive(Serialize)]
struct JsonParam {
    name: &'static str,
    key: &'static str,
    value: f64,
    unit: &'static str,
    min: f64,
    max: f64,
    default: f64,
    scope: Scope,
    description: &'static str,
}

/// The JSON dump of `params` (pretty-printed, rows in table order).
pub fn to_json(params: &PlannerParams, info: &DumpInfo) -> String {
    let dump = JsonDump {
        robot_id: info.robot_id,
        time: rfc3339(info.time),
        config_hash: hash_text(info.config_hash),
        params: TABLE
            .iter()
            .map(|s| JsonParam {
                name: s.name,
                key: s.key,
                value: params.get(s.id),
                unit: s.unit,
                min: s.min,
                max: s.max,
                default: s.default,
                scope: s.scope,
                description: s.description,
            })
            .collect(),
        ase_history: info.ase_history,
    };
    let mut text = serde_json::to_string_pretty(&dump)
        .expect("string-keyed structs of numbers and strings always serialise");
    text.push('\n');
    text
}

/// Where in a file a problem is.
#[derive(Debug, PartialEq)]
pub enum Place {
    /// The file as a whole.
    File,
    /// A line of a `.parm` file (1-based).
    Line(usize),
    /// A value in a JSON dump, e.g. `params[3].value`.
    Json(String),
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Place::File => f.write_str("file"),
            Place::Line(n) => write!(f, "line {n}"),
            Place::Json(path) => f.write_str(path),
        }
    }
}

/// What is wrong.
#[derive(Debug)]
pub enum Problem {
    /// Reading or writing failed; `action` is the step that failed.
    Io {
        /// The failed step, e.g. "fsync".
        action: &'static str,
        /// The operating system's error.
        source: io::Error,
    },
    /// Not the expected shape (not `NAME VALUE`, not a number, JSON syntax, missing field…).
    Syntax(String),
    /// A `.parm` file's end line is missing, malformed or does not match (see [`EndCheck`]).
    End(String),
    /// A parameter given twice.
    Duplicate {
        /// Its MAVLink name.
        name: &'static str,
        /// Where it was given first.
        first: Place,
    },
    /// The table refused a value, or the values together break a cross-parameter rule.
    Param(ParamError),
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::Io { action, source } => write!(f, "{action} failed: {source}"),
            Problem::Syntax(what) | Problem::End(what) => f.write_str(what),
            Problem::Duplicate { name, first } => {
                write!(f, "{name} given twice (first at {first})")
            }
            Problem::Param(e) => e.fmt(f),
        }
    }
}

/// A dump that could not be read, written or accepted.
#[derive(Debug)]
pub struct DumpError {
    /// The file's path (or the label passed to [`parse`]).
    pub file: String,
    /// Where in it.
    pub at: Place,
    /// What is wrong.
    pub problem: Problem,
}

impl fmt::Display for DumpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.at {
            Place::File => write!(f, "{}: {}", self.file, self.problem),
            Place::Line(n) => write!(f, "{}:{n}: {}", self.file, self.problem),
            Place::Json(path) => write!(f, "{}: {path}: {}", self.file, self.problem),
        }
    }
}

impl std::error::Error for DumpError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.problem {
            Problem::Io { source, .. } => Some(source),
            Problem::Param(e) => Some(e),
            _ => None,
        }
    }
}

/// Reads and checks the dump at `path` (format detected from its content); see [`parse`].
/// Only a regular file of at most [`TEXT_LIMIT`] bytes is read ([`regular_file`]).
pub fn load(
    path: &Path,
    base: &PlannerParams,
    check: EndCheck,
) -> Result<Vec<(ParamId, f64)>, DumpError> {
    let file = path.display().to_string();
    let text = regular_file::read_to_string(path, TEXT_LIMIT).map_err(|source| DumpError {
        file: file.clone(),
        at: Place::File,
        problem: Problem::Io {
            action: "read",
            source,
        },
    })?;
    parse(&text, &file, base, check)
}

/// Checks a whole dump and returns its values in file order, or the first problem found
/// (nothing is returned then). JSON when the text starts with `{`, `.parm` otherwise; `file`
/// labels errors. Of a JSON dump only `params[].name` and `params[].value` are read: the
/// other columns document the table at dump time and the current [`TABLE`] decides. A
/// `.parm` must end with its end line if `check` says so; only the text before it is read.
///
/// The values must be valid together on top of `base` (the parameters in force); apply them
/// with [`apply`], which sets them as one change.
pub fn parse(
    text: &str,
    file: &str,
    base: &PlannerParams,
    check: EndCheck,
) -> Result<Vec<(ParamId, f64)>, DumpError> {
    let mut found = Collector {
        file,
        entries: Vec::new(),
    };
    if text.trim_start().starts_with('{') {
        parse_json(text, &mut found)?;
    } else {
        let body = match check {
            EndCheck::Required => before_end_line(text, &found)?,
            EndCheck::Skip => text,
        };
        parse_parm(body, &mut found)?;
    }
    found.finish(base)
}

/// `base` with `values` set, checked as a whole: each value against the table, then the
/// cross-parameter rules on the result. Values are applied in whichever order
/// [`PlannerParams::set`] accepts them, so a change that is only consistent once complete
/// (raising both `d_min` and `d_max` past the old `d_max`) still applies.
pub fn apply(base: &PlannerParams, values: &[(ParamId, f64)]) -> Result<PlannerParams, ParamError> {
    let mut next = *base;
    let mut pending = values.to_vec();
    loop {
        let before = pending.len();
        let mut last_error = None;
        pending.retain(|&(id, value)| match next.set(id, value) {
            Ok(()) => false,
            Err(e) => {
                last_error = Some(e);
                true
            }
        });
        match last_error {
            None => return Ok(next),
            Some(e) if pending.len() == before => return Err(e),
            Some(_) => {}
        }
    }
}

/// The entries of one file being checked.
struct Collector<'a> {
    /// Label for errors.
    file: &'a str,
    /// Accepted so far: parameter, value, where its name was.
    entries: Vec<(ParamId, f64, Place)>,
}

impl Collector<'_> {
    fn error(&self, at: Place, problem: Problem) -> DumpError {
        DumpError {
            file: self.file.to_owned(),
            at,
            problem,
        }
    }

    /// Checks one `name = value` entry: known, not yet given, within the table.
    fn add(
        &mut self,
        name: &str,
        name_at: Place,
        value: f64,
        value_at: Place,
    ) -> Result<(), DumpError> {
        let Some(spec) = by_name(name) else {
            return Err(self.error(
                name_at,
                Problem::Param(ParamError::Unknown(name.to_owned())),
            ));
        };
        if let Some(index) = self.entries.iter().position(|e| e.0 == spec.id) {
            let first = self.entries.swap_remove(index).2;
            let problem = Problem::Duplicate {
                name: spec.name,
                first,
            };
            return Err(self.error(name_at, problem));
        }
        check(spec.id, value).map_err(|e| self.error(value_at, Problem::Param(e)))?;
        self.entries.push((spec.id, value, name_at));
        Ok(())
    }

    /// The values, once the file has some and they are consistent on top of `base`.
    fn finish(self, base: &PlannerParams) -> Result<Vec<(ParamId, f64)>, DumpError> {
        if self.entries.is_empty() {
            return Err(self.error(Place::File, Problem::Syntax("no parameters".into())));
        }
        let values: Vec<_> = self.entries.iter().map(|&(id, v, _)| (id, v)).collect();
        apply(base, &values).map_err(|e| self.error(Place::File, Problem::Param(e)))?;
        Ok(values)
    }
}

/// Reads the `NAME VALUE` lines of a `.parm` file.
fn parse_parm(text: &str, found: &mut Collector) -> Result<(), DumpError> {
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or_default();
        let fields: Vec<&str> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|f| !f.is_empty())
            .collect();
        let number = i + 1;
        match fields[..] {
            [] => {}
            [name, value] => {
                let value = value.parse::<f64>().map_err(|_| {
                    let what = format!("`{value}` is not a number");
                    found.error(Place::Line(number), Problem::Syntax(what))
                })?;
                found.add(name, Place::Line(number), value, Place::Line(number))?;
            }
            _ => {
                let what = format!("expected `NAME VALUE`, found `{}`", line.trim());
                return Err(found.error(Place::Line(number), Problem::Syntax(what)));
            }
        }
    }
    Ok(())
}

/// Reads `params[].name` and `params[].value` of a JSON dump.
fn parse_json(text: &str, found: &mut Collector) -> Result<(), DumpError> {
    let doc: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| found.error(Place::File, Problem::Syntax(format!("not JSON: {e}"))))?;
    let rows = doc
        .get("params")
        .and_then(serde_json::Value::as_array)
        .ok_or_else(|| {
            let what = "missing, or not an array".to_owned();
            found.error(Place::Json("params".into()), Problem::Syntax(what))
        })?;
    for (i, row) in rows.iter().enumerate() {
        let field = |name: &str| Place::Json(format!("params[{i}].{name}"));
        let missing = |name: &str, kind: &str| {
            found.error(
                field(name),
                Problem::Syntax(format!("missing, or not a {kind}")),
            )
        };
        let name = row
            .get("name")
            .and_then(serde_json::Value::as_str)
            .ok_or_else(|| missing("name", "string"))?;
        let value = row
            .get("value")
            .and_then(serde_json::Value::as_f64)
            .ok_or_else(|| missing("value", "number"))?;
        found.add(name, field("name"), value, field("value"))?;
    }
    Ok(())
}

/// Replaces the file at `path` with `bytes` so that readers see the old file or the whole new
/// one, never a part, even across a power cut: a temporary file in the same directory is
/// written and fsynced, renamed over `path`, and the directory is fsynced. On failure the old
/// file is untouched and the temporary file removed. The new file has default permissions.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DumpError> {
    write_atomic_with(path, |file| file.write_all(bytes))
}

/// [`write_atomic`] with the writing step given (tests make it fail half-way).
fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut File) -> io::Result<()>,
) -> Result<(), DumpError> {
    let fail = |action: &'static str| {
        move |source| DumpError {
            file: path.display().to_string(),
            at: Place::File,
            problem: Problem::Io { action, source },
        }
    };
    let (dir, tmp) = temp_path(path).map_err(fail("name a temporary file"))?;
    let written = write_temp(&tmp, write)
        .and_then(|()| fs::rename(&tmp, path).map_err(|e| ("rename over the old file", e)));
    if let Err((action, source)) = written {
        // Best effort: the temporary file may not even exist.
        let _ = fs::remove_file(&tmp);
        return Err(fail(action)(source));
    }
    File::open(&dir)
        .and_then(|d| d.sync_all())
        .map_err(fail("fsync the directory"))
}

/// Creates, writes and fsyncs the temporary file; errors say which step failed.
fn write_temp(
    tmp: &Path,
    write: impl FnOnce(&mut File) -> io::Result<()>,
) -> Result<(), (&'static str, io::Error)> {
    let mut file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(tmp)
        .map_err(|e| ("create the temporary file", e))?;
    write(&mut file).map_err(|e| ("write", e))?;
    file.sync_all().map_err(|e| ("fsync", e))
}

/// The directory of `path` and a fresh hidden temporary name beside it
/// (`.NAME.PID.N.tmp`, unique within this process).
fn temp_path(path: &Path) -> io::Result<(PathBuf, PathBuf)> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().ok_or_else(|| {
        io::Error::new(io::ErrorKind::InvalidInput, "the path does not name a file")
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".{}.{n}.tmp", std::process::id()));
    let tmp = dir.join(tmp_name);
    Ok((dir, tmp))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn info() -> DumpInfo<'static> {
        DumpInfo {
            robot_id: "scout-7",
            time: UNIX_EPOCH + Duration::from_secs(1_796_000_000),
            config_hash: config_hash(b"[mpc]\n"),
            ase_history: &NO_HISTORY,
        }
    }

    static NO_HISTORY: serde_json::Value = serde_json::Value::Array(Vec::new());

    /// Parameters far from the defaults, with values that need all 17 digits.
    fn unusual() -> PlannerParams {
        let mut p = PlannerParams::default();
        let values = [
            (ParamId::QS, 0.1 + 0.2),
            (ParamId::Rho, 12_345.678_901_234_567),
            (ParamId::Tolerance, 1.234_567_890_123_456_7e-7),
            (ParamId::DMax, std::f64::consts::FRAC_PI_2),
            (ParamId::DMin, 1.0 / 3.0),
            (ParamId::Horizon, 37.0),
            (ParamId::MaxIter, 200.0),
        ];
        for (id, v) in values {
            p.set(id, v).unwrap();
        }
        p
    }

    fn round_trip(text: &str, source: &PlannerParams) {
        let values = parse(text, "dump", &PlannerParams::default(), EndCheck::Required).unwrap();
        assert_eq!(values.len(), TABLE.len());
        let back = apply(&PlannerParams::default(), &values).unwrap();
        assert_eq!(&back, source);
        for (id, v) in values {
            assert_eq!(v.to_bits(), source.get(id).to_bits(), "{:?}", id);
        }
    }

    /// A deterministic sweep of values across every parameter's range.
    fn sweep() -> impl Iterator<Item = PlannerParams> {
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        (0..200).map(move |_| {
            let mut p = PlannerParams::default();
            for s in &TABLE {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let u = (state >> 11) as f64 / (1u64 << 53) as f64;
                let v = s.min + u * (s.max - s.min);
                let v = if s.integer { v.round() } else { v };
                // d_min must stay below d_max: only keep values that fit.
                let _ = p.set(s.id, v);
            }
            p
        })
    }

    #[test]
    fn both_formats_round_trip_exactly() {
        for p in std::iter::once(unusual())
            .chain(std::iter::once(PlannerParams::default()))
            .chain(sweep())
        {
            round_trip(&to_parm(&p, &info()), &p);
            round_trip(&to_json(&p, &info()), &p);
        }
    }

    #[test]
    fn parm_has_header_and_aligned_rows() {
        let text = to_parm(&PlannerParams::default(), &info());
        assert!(text.starts_with("# serp planner parameters\n# robot: \"scout-7\"\n"));
        assert!(text.contains("# time: 2026-11-30T"), "{text}");
        assert!(text.contains(&format!(
            "# config: fnv1a64:{:016x}\n",
            config_hash(b"[mpc]\n")
        )));
        assert!(text.contains("\nMPC_Q_S          1\n"), "{text}");
        assert!(text.contains("\nMPC_TOL          0.000001\n"), "{text}");
        let rows = text
            .lines()
            .filter(|l| !l.is_empty() && !l.starts_with('#'));
        assert_eq!(rows.count(), TABLE.len());
        // A robot id cannot break out of its comment line.
        let odd = DumpInfo {
            robot_id: "a\nMPC_Q_S 5",
            ..info()
        };
        let values = parse(
            &to_parm(&PlannerParams::default(), &odd),
            "x",
            &PlannerParams::default(),
            EndCheck::Required,
        )
        .unwrap();
        assert_eq!(values.len(), TABLE.len());
    }

    #[test]
    fn json_has_every_field() {
        let text = to_json(&unusual(), &info());
        let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(doc["robot_id"], "scout-7");
        assert_eq!(doc["time"], rfc3339(info().time));
        assert_eq!(doc["config_hash"], hash_text(info().config_hash));
        assert_eq!(doc["ase_history"], serde_json::json!([]));
        let row = &doc["params"][7];
        assert_eq!(row["name"], "MPC_HORIZON");
        assert_eq!(row["key"], "horizon");
        assert_eq!(row["value"], 37.0);
        assert_eq!(row["unit"], "steps");
        assert_eq!(
            (row["min"].as_f64(), row["max"].as_f64()),
            (Some(2.0), Some(50.0))
        );
        assert_eq!(row["default"], 10.0);
        assert_eq!(row["scope"], "restart");
        assert_eq!(row["description"], TABLE[7].description);
        assert_eq!(doc["params"].as_array().unwrap().len(), TABLE.len());
    }

    #[test]
    fn hand_written_parm_loads() {
        let text = "# tuned on the gravel yard\n\n  MPC_ETA, 2.5\nMPC_Q_S\t3   # was 1\n\
                    MPC_D_MAX 0.8\r\nMPC_D_MIN,0.6\n#MPC_RHO 1\nMPC_HORIZON 12.0\n";
        let values = parse(text, "yard.parm", &PlannerParams::default(), EndCheck::Skip).unwrap();
        assert_eq!(
            values,
            [
                (ParamId::Eta, 2.5),
                (ParamId::QS, 3.0),
                (ParamId::DMax, 0.8),
                (ParamId::DMin, 0.6),
                (ParamId::Horizon, 12.0),
            ]
        );
        // d_min 0.6 is only valid once d_max is 0.8: apply takes them as one change.
        let reversed: Vec<_> = values.iter().rev().copied().collect();
        let p = apply(&PlannerParams::default(), &reversed).unwrap();
        assert_eq!((p.d_min, p.d_max, p.horizon), (0.6, 0.8, 12));
    }

    /// `parse` of `text` (hand-written: no end line needed) fails, and its message names
    /// `expected_at` and contains `words`.
    fn bad(text: &str, expected_at: Place, words: &str) {
        bad_with(EndCheck::Skip, text, expected_at, words);
    }

    /// [`bad`] with the end line checked as `check` says.
    fn bad_with(check: EndCheck, text: &str, expected_at: Place, words: &str) {
        let err = parse(text, "field.parm", &PlannerParams::default(), check).unwrap_err();
        assert_eq!(err.at, expected_at, "{err}");
        let message = err.to_string();
        assert!(message.starts_with("field.parm"), "{message}");
        assert!(message.contains(words), "{message} lacks {words}");
    }

    #[test]
    fn bad_parm_lines_are_named() {
        let ok = "MPC_ETA 2\n";
        bad(
            &format!("{ok}MPC_NOPE 1\n"),
            Place::Line(2),
            "unknown parameter `MPC_NOPE`",
        );
        bad(
            &format!("{ok}q_s 1\n"),
            Place::Line(2),
            "unknown parameter `q_s`",
        );
        bad(
            &format!("{ok}MPC_Q_S 1e9\n"),
            Place::Line(2),
            "outside [0, 100]",
        );
        bad(&format!("{ok}MPC_Q_S nan\n"), Place::Line(2), "not finite");
        bad(&format!("{ok}MPC_Q_S inf\n"), Place::Line(2), "not finite");
        bad(
            &format!("{ok}MPC_Q_S abc\n"),
            Place::Line(2),
            "`abc` is not a number",
        );
        bad(
            &format!("{ok}MPC_Q_S\n"),
            Place::Line(2),
            "expected `NAME VALUE`",
        );
        bad(
            &format!("{ok}MPC_Q_S 1 2\n"),
            Place::Line(2),
            "expected `NAME VALUE`",
        );
        bad(
            &format!("{ok}MPC_HORIZON 10.5\n"),
            Place::Line(2),
            "not a whole number",
        );
        bad(
            &format!("{ok}\n# x\nMPC_ETA 3\n"),
            Place::Line(4),
            "MPC_ETA given twice (first at line 1)",
        );
        bad("MPC_D_MIN 0.8\n", Place::File, "d_min must be below d_max");
        bad("# only comments\n\n", Place::File, "no parameters");
    }

    #[test]
    fn bad_json_fields_are_named() {
        let doc = |rows: &str| format!(r#"{{"robot_id": "r", "params": [{rows}]}}"#);
        let row = |name: &str, value: &str| format!(r#"{{"name": "{name}", "value": {value}}}"#);
        let ok = row("MPC_ETA", "2");
        let json = |path: &str| Place::Json(path.into());
        bad(
            &doc(&format!("{ok}, {}", row("MPC_NOPE", "1"))),
            json("params[1].name"),
            "unknown parameter",
        );
        bad(
            &doc(&format!("{ok}, {}", row("MPC_Q_S", "1e9"))),
            json("params[1].value"),
            "outside",
        );
        bad(
            &doc(&format!("{ok}, {}", row("MPC_Q_S", "null"))),
            json("params[1].value"),
            "not a number",
        );
        bad(
            &doc(&format!("{ok}, {}", row("MPC_Q_S", "\"1\""))),
            json("params[1].value"),
            "not a number",
        );
        bad(
            &doc(r#"{"value": 1}"#),
            json("params[0].name"),
            "not a string",
        );
        bad(
            &doc(&format!("{ok}, {ok}")),
            json("params[1].name"),
            "given twice (first at params[0].name)",
        );
        bad(
            &doc(&row("MPC_D_MIN", "0.8")),
            Place::File,
            "d_min must be below d_max",
        );
        bad(r#"{"robot_id": "r"}"#, json("params"), "missing");
        bad(r#"{"params": [1,}"#, Place::File, "not JSON");
        bad(&doc(""), Place::File, "no parameters");
    }

    #[test]
    fn load_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("robot.parm");
        write_atomic(&path, b"MPC_ETA 2\nMPC_BK 99\n").unwrap();
        let err = load(&path, &PlannerParams::default(), EndCheck::Skip).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!("{}:2: MPC_BK: 99 is outside [0.001, 10]", path.display())
        );
        let missing = dir.path().join("missing.json");
        let err = load(&missing, &PlannerParams::default(), EndCheck::Required).unwrap_err();
        assert!(
            matches!(err.problem, Problem::Io { action: "read", .. }),
            "{err}"
        );
        assert!(err.to_string().contains("missing.json"), "{err}");
        let zero = dir.path().join("zero.parm");
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        let err = load(&zero, &PlannerParams::default(), EndCheck::Skip).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!(
                "{}: read failed: not a regular file (a character device)",
                zero.display()
            )
        );
        let json = dir.path().join("robot.json");
        write_atomic(&json, to_json(&unusual(), &info()).as_bytes()).unwrap();
        let values = load(&json, &PlannerParams::default(), EndCheck::Required).unwrap();
        assert_eq!(
            apply(&PlannerParams::default(), &values).unwrap(),
            unusual()
        );
    }

    #[test]
    fn the_end_line_is_the_crc32_of_everything_before_it() {
        // The CRC-32 check value of the IEEE polynomial (zlib, PNG, Ethernet).
        assert_eq!(crc32fast::hash(b"123456789"), 0xcbf4_3926);
        let text = to_parm(&unusual(), &info());
        let (body, last) = text.trim_end().rsplit_once('\n').unwrap();
        let crc = crc32fast::hash(format!("{body}\n").as_bytes());
        assert_eq!(last, format!("# end crc32 {crc:08x}"));
        assert!(text.ends_with(&format!("{last}\n")));
        // Whitespace after the end line is fine (an editor's final newlines).
        let padded = format!("{text}\n  \n");
        let values = parse(&padded, "x", &PlannerParams::default(), EndCheck::Required);
        assert_eq!(values.unwrap().len(), TABLE.len());
    }

    #[test]
    fn a_parm_cut_short_changed_or_joined_is_refused_unless_unchecked() {
        let mut p = PlannerParams::default();
        p.set(ParamId::Rho, 400.0).unwrap();
        let text = to_parm(&p, &info());
        let rho = text.find("MPC_RHO          400").unwrap() + "MPC_RHO          4".len();
        let cut = &text[..rho];
        let lines = text.lines().count();
        // Cut: `MPC_RHO 4` would load (4 is within bounds), but the end line is gone.
        bad_with(EndCheck::Required, cut, Place::File, "no end line");
        bad_with(EndCheck::Required, cut, Place::File, "--no-check");
        let loose = parse(cut, "x", &PlannerParams::default(), EndCheck::Skip).unwrap();
        assert!(loose.contains(&(ParamId::Rho, 4.0)), "unchecked, it loads");
        // Changed: one digit of a value.
        let changed = text.replace("MPC_RHO          400", "MPC_RHO          401");
        bad_with(
            EndCheck::Required,
            &changed,
            Place::Line(lines),
            "changed or damaged",
        );
        let values = parse(&changed, "x", &PlannerParams::default(), EndCheck::Skip).unwrap();
        assert!(values.contains(&(ParamId::Rho, 401.0)));
        // Joined: another file after the end line.
        let joined = format!("{text}\nMPC_RHO 1\n");
        bad_with(
            EndCheck::Required,
            &joined,
            Place::Line(lines + 2),
            "after the end line",
        );
        let last = text.trim_end().rsplit_once('\n').unwrap().1;
        let broken = text.replace(last, "# end crc32 xyz");
        bad_with(
            EndCheck::Required,
            &broken,
            Place::Line(lines),
            "not 8 hex digits",
        );
        // A MAVProxy file (`NAME VALUE`, no comments) loads only unchecked.
        let mavproxy = "MPC_ETA          2.000000\nMPC_Q_S          1.000000\n";
        bad_with(EndCheck::Required, mavproxy, Place::File, "MAVProxy");
        let values = parse(mavproxy, "x", &PlannerParams::default(), EndCheck::Skip).unwrap();
        assert_eq!(values, [(ParamId::Eta, 2.0), (ParamId::QS, 1.0)]);
    }

    #[test]
    fn write_atomic_replaces_the_whole_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mav.parm");
        fs::write(&path, "old contents that are longer than the new ones\n").unwrap();
        write_atomic(&path, b"new\n").unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "new\n");
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no temporary left"
        );
    }

    #[test]
    fn failed_write_leaves_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mav.parm");
        fs::write(&path, "old\n").unwrap();
        let err = write_atomic_with(&path, |f| {
            f.write_all(b"half")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert_eq!(
            err.to_string(),
            format!("{}: write failed: disk full", path.display())
        );
        assert_eq!(fs::read_to_string(&path).unwrap(), "old\n");
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "temporary removed"
        );

        let nowhere = dir.path().join("no-such-dir").join("mav.parm");
        let err = write_atomic(&nowhere, b"new\n").unwrap_err();
        assert!(matches!(
            err.problem,
            Problem::Io {
                action: "create the temporary file",
                ..
            }
        ));
        assert!(err.to_string().contains("no-such-dir"), "{err}");
        assert_eq!(fs::read_to_string(&path).unwrap(), "old\n");
    }

    #[test]
    fn rfc3339_dates() {
        let at = |s: u64| rfc3339(UNIX_EPOCH + Duration::from_secs(s));
        assert_eq!(at(0), "1970-01-01T00:00:00Z");
        assert_eq!(at(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(at(1_709_251_199), "2024-02-29T23:59:59Z");
        assert_eq!(at(4_107_542_400), "2100-03-01T00:00:00Z");
        assert_eq!(at(253_402_300_799), "9999-12-31T23:59:59Z");
        assert_eq!(
            rfc3339(UNIX_EPOCH - Duration::from_secs(5)),
            "1970-01-01T00:00:00Z"
        );
        for s in [
            0,
            951_782_400,
            1_709_251_199,
            4_107_542_400,
            253_402_300_799,
        ] {
            assert_eq!(parse_rfc3339(&at(s)), Some(s));
        }
        for bad in [
            "2024-02-30T00:00:00Z",
            "2024-13-01T00:00:00Z",
            "2024-02-29 23:59:59Z",
            "2024-02-29T23:59:60Z",
            "2024-02-29T23:59:59",
            "1969-12-31T23:59:59Z",
            "+024-02-29T23:59:59Z",
            "",
        ] {
            assert_eq!(parse_rfc3339(bad), None, "{bad}");
        }
    }

    #[test]
    fn config_hash_is_fnv1a_64() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(config_hash(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(config_hash(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(config_hash(b"foobar"), 0x8594_4171_f739_67e8);
    }
}
