//! The benchmark's text files: worlds (occupancy grids), their reference paths and runs in
//! the `world success collided timeout time_s metric` format (the published DWA runs, and
//! what `serp-experiments barn` writes). Every parse error names the file, the line and what
//! is wrong; nothing is guessed.

use nalgebra::Vector2;
use std::fmt;
use std::path::Path;

/// Cells per side of a world's grid.
pub const SIDE: usize = 30;
/// Side of a cell [m].
pub const CELL: f64 = 0.15;
/// World x of the centre of row 0 [m] (x = CELL·i + X0).
pub const X0: f64 = -4.575;
/// World y of the centre of column 0 [m] (y = CELL·j + Y0).
pub const Y0: f64 = 5.075;
/// Number of worlds.
pub const WORLDS: usize = 300;

/// A file could not be read or does not follow its format.
#[derive(Clone, Debug, PartialEq)]
pub struct DataError {
    /// The file.
    pub file: String,
    /// 1-based line, 0 for the file as a whole.
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for DataError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            0 => write!(f, "{}: {}", self.file, self.message),
            n => write!(f, "{}:{n}: {}", self.file, self.message),
        }
    }
}

impl std::error::Error for DataError {}

/// One world: which of its 30 × 30 cells are occupied, by row `i` then column `j`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    occupied: Vec<bool>,
}

impl Grid {
    /// Whether cell (`i`, `j`) is occupied (false outside the grid).
    pub fn occupied(&self, i: usize, j: usize) -> bool {
        i < SIDE && j < SIDE && self.occupied[i * SIDE + j]
    }

    /// World centres [m] of the occupied cells.
    pub fn occupied_centres(&self) -> impl Iterator<Item = Vector2<f64>> + '_ {
        (0..SIDE * SIDE)
            .filter(|&k| self.occupied[k])
            .map(|k| cell_centre(k / SIDE, k % SIDE))
    }

    /// Fraction of occupied cells.
    pub fn fill(&self) -> f64 {
        self.occupied.iter().filter(|&&o| o).count() as f64 / (SIDE * SIDE) as f64
    }
}

/// World coordinates [m] of the centre of cell (`i`, `j`).
pub fn cell_centre(i: usize, j: usize) -> Vector2<f64> {
    Vector2::new(CELL * i as f64 + X0, CELL * j as f64 + Y0)
}

/// One run: the `world success collided timeout time_s metric` line.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Run {
    /// World index.
    pub world: usize,
    /// Reached the goal without a collision in time.
    pub success: bool,
    /// Touched an obstacle.
    pub collided: bool,
    /// Ran out of time.
    pub timeout: bool,
    /// Time driven [s].
    pub time_s: f64,
    /// The run's score as the file gives it (ours: the benchmark score; the published DWA
    /// file's column is on another scale and is not used).
    pub metric: f64,
}

impl fmt::Display for Run {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {} {} {} {:.4} {:.4}",
            self.world,
            u8::from(self.success),
            u8::from(self.collided),
            u8::from(self.timeout),
            self.time_s,
            self.metric
        )
    }
}

/// Reads a file of at most 4 MiB as text.
pub fn read(path: &Path) -> Result<String, DataError> {
    const LIMIT: u64 = 4 << 20;
    let error = |message: String| DataError {
        file: path.display().to_string(),
        line: 0,
        message,
    };
    let meta = std::fs::metadata(path).map_err(|e| error(e.to_string()))?;
    if !meta.is_file() {
        return Err(error("not a regular file".into()));
    }
    if meta.len() > LIMIT {
        return Err(error(format!(
            "{} bytes; at most {LIMIT} expected",
            meta.len()
        )));
    }
    std::fs::read_to_string(path).map_err(|e| error(e.to_string()))
}

/// Lines that carry data: 1-based number and text, comments (`#`) and blank lines skipped.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(n, line)| (n + 1, line.trim()))
        .filter(|(_, line)| !line.is_empty() && !line.starts_with('#'))
}

/// Parses the grids file: exactly [`WORLDS`] lines of `SIDE²` characters `0`/`1`.
pub fn parse_grids(file: &str, text: &str) -> Result<Vec<Grid>, DataError> {
    let err = |line, message: String| DataError {
        file: file.to_owned(),
        line,
        message,
    };
    let mut grids = Vec::with_capacity(WORLDS);
    for (n, line) in data_lines(text) {
        let occupied = line
            .bytes()
            .map(|b| match b {
                b'0' => Ok(false),
                b'1' => Ok(true),
                other => Err(err(n, format!("{:?} is not 0 or 1", char::from(other)))),
            })
            .collect::<Result<Vec<bool>, _>>()?;
        if occupied.len() != SIDE * SIDE {
            let found = occupied.len();
            return Err(err(n, format!("{found} cells; {} expected", SIDE * SIDE)));
        }
        grids.push(Grid { occupied });
    }
    if grids.len() != WORLDS {
        return Err(err(0, format!("{} worlds; {WORLDS} expected", grids.len())));
    }
    Ok(grids)
}

/// Parses the paths file: per world `index i,j i,j …`, every index 0..WORLDS exactly once,
/// cells inside the grid. Returns the cell paths by world index.
pub fn parse_paths(file: &str, text: &str) -> Result<Vec<Vec<(usize, usize)>>, DataError> {
    let err = |line, message: String| DataError {
        file: file.to_owned(),
        line,
        message,
    };
    let mut paths: Vec<Option<Vec<(usize, usize)>>> = vec![None; WORLDS];
    for (n, line) in data_lines(text) {
        let mut fields = line.split_whitespace();
        let world = fields
            .next()
            .and_then(|w| w.parse::<usize>().ok())
            .filter(|&w| w < WORLDS)
            .ok_or_else(|| err(n, format!("no world index 0..{WORLDS} first")))?;
        let cells = fields
            .map(|field| parse_cell(field).ok_or_else(|| err(n, format!("bad cell {field:?}"))))
            .collect::<Result<Vec<_>, _>>()?;
        if cells.is_empty() {
            return Err(err(n, format!("world {world} has no path cells")));
        }
        if paths[world].replace(cells).is_some() {
            return Err(err(n, format!("world {world} given twice")));
        }
    }
    paths
        .into_iter()
        .enumerate()
        .map(|(w, p)| p.ok_or_else(|| err(0, format!("no path for world {w}"))))
        .collect()
}

fn parse_cell(field: &str) -> Option<(usize, usize)> {
    let (i, j) = field.split_once(',')?;
    let (i, j) = (i.parse::<usize>().ok()?, j.parse::<usize>().ok()?);
    (i < SIDE && j < SIDE).then_some((i, j))
}

/// Parses a runs file (`world success collided timeout time_s metric` per line).
pub fn parse_runs(file: &str, text: &str) -> Result<Vec<Run>, DataError> {
    data_lines(text)
        .map(|(n, line)| {
            parse_run(line).map_err(|message| DataError {
                file: file.to_owned(),
                line: n,
                message,
            })
        })
        .collect()
}

fn parse_run(line: &str) -> Result<Run, String> {
    let fields: Vec<&str> = line.split_whitespace().collect();
    let [world, success, collided, timeout, time_s, metric] = fields[..] else {
        return Err(format!("{} fields; 6 expected", fields.len()));
    };
    let flag = |name: &str, s: &str| match s {
        "0" => Ok(false),
        "1" => Ok(true),
        _ => Err(format!("{name} = {s:?} is not 0 or 1")),
    };
    let number = |name: &str, s: &str| {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| format!("{name} = {s:?} is not a finite number ≥ 0"))
    };
    let world = world
        .parse::<usize>()
        .ok()
        .filter(|&w| w < WORLDS)
        .ok_or_else(|| format!("world = {world:?} is not an index 0..{WORLDS}"))?;
    Ok(Run {
        world,
        success: flag("success", success)?,
        collided: flag("collided", collided)?,
        timeout: flag("timeout", timeout)?,
        time_s: number("time_s", time_s)?,
        metric: number("metric", metric)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_centres_follow_the_report_script() {
        assert_eq!(cell_centre(0, 0), Vector2::new(-4.575, 5.075));
        let far = cell_centre(29, 29);
        assert!((far.x - (0.15 * 29.0 - 4.575)).abs() < 1e-12);
        assert!((far.y - (0.15 * 29.0 + 5.075)).abs() < 1e-12);
    }

    #[test]
    fn bad_grids_name_the_line_and_what() {
        let row = "0".repeat(SIDE * SIDE);
        let e = parse_grids("g", &format!("{row}\n{}2\n", &row[1..])).unwrap_err();
        assert_eq!((e.line, e.message.as_str()), (2, "'2' is not 0 or 1"));
        let e = parse_grids("g", &format!("# c\n{}\n", &row[1..])).unwrap_err();
        assert_eq!(e.to_string(), "g:2: 899 cells; 900 expected");
        let e = parse_grids("g", &format!("{row}\n")).unwrap_err();
        assert_eq!(e.to_string(), "g: 1 worlds; 300 expected");
    }

    #[test]
    fn bad_paths_and_runs_name_the_line_and_what() {
        let e = parse_paths("p", "0 1,2\n0 3,4\n").unwrap_err();
        assert_eq!(e.to_string(), "p:2: world 0 given twice");
        let e = parse_paths("p", "7 1,2 30,1\n").unwrap_err();
        assert_eq!(e.to_string(), "p:1: bad cell \"30,1\"");
        let e = parse_paths("p", "0 1,2\n").unwrap_err();
        assert_eq!(e.to_string(), "p: no path for world 1");
        let e = parse_runs("r", "# h\n3 1 0 0 12.5\n").unwrap_err();
        assert_eq!(e.to_string(), "r:2: 5 fields; 6 expected");
        let e = parse_runs("r", "3 1 0 2 12.5 0.3\n").unwrap_err();
        assert_eq!(e.message, "timeout = \"2\" is not 0 or 1");
        let e = parse_runs("r", "3 1 0 0 NaN 0.3\n").unwrap_err();
        assert!(e.message.starts_with("time_s"), "{e}");
    }

    #[test]
    fn a_run_line_reads_back_as_written() {
        let run = Run {
            world: 42,
            success: true,
            collided: false,
            timeout: false,
            time_s: 9.25,
            metric: 0.4321,
        };
        let line = run.to_string();
        assert_eq!(line, "42 1 0 0 9.2500 0.4321");
        assert_eq!(parse_runs("r", &line).unwrap(), vec![run]);
    }
}
