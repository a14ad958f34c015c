//! A calibration file: several named calibrations (e.g. one per zoom setting), one active,
//! loaded with every entry validated and saved atomically with a backup.
//!
//! ```yaml
//! active: zoom_1x          # optional when the file holds exactly one calibration
//! limits:                  # optional; the defaults are in ValidationLimits
//!   max_residual_px: 1.5
//! calibrations:
//!   zoom_1x: { ... }       # a CalibrationSpec
//!   zoom_3x: { ... }
//! ```

use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use super::error::CalibrationError;
use super::mapping::{Calibration, CalibrationSpec};
use super::validate::{validate, ValidationLimits};

/// Calibration files larger than this are refused unread (a full fit record of the maximum
/// number of points is about 2 MB).
pub const MAX_FILE_BYTES: u64 = 16 * 1024 * 1024;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    active: Option<String>,
    #[serde(default)]
    limits: ValidationLimits,
    #[serde(deserialize_with = "super::mapping::unique_keys")]
    calibrations: BTreeMap<String, CalibrationSpec>,
}

/// All calibrations of one file, each validated, and which one is active.
#[derive(Clone, Debug, Default)]
pub struct CalibrationSet {
    active: Option<String>,
    limits: ValidationLimits,
    calibrations: BTreeMap<String, Calibration>,
}

fn check_name(name: &str) -> Result<(), CalibrationError> {
    if name.is_empty() || name.len() > 200 || name.chars().any(char::is_control) {
        return Err(CalibrationError::invalid(
            "calibration name",
            format!("{name:?} must be 1 to 200 printable characters"),
        ));
    }
    Ok(())
}

impl CalibrationSet {
    /// An empty set that will check calibrations against `limits`.
    pub fn new(limits: ValidationLimits) -> Result<Self, CalibrationError> {
        limits.check()?;
        Ok(CalibrationSet {
            active: None,
            limits,
            calibrations: BTreeMap::new(),
        })
    }

    /// Reads and validates a calibration file. Any entry that fails [`validate`] fails the
    /// whole file: a node must not run on a file it only half understands.
    ///
    /// ```
    /// use fiber_ends::calibration::CalibrationSet;
    /// let path = concat!(env!("CARGO_MANIFEST_DIR"), "/launch-config/calibration.example.yaml");
    /// let set = CalibrationSet::load(path).unwrap();
    /// let active = set.get(None).unwrap();
    /// assert_eq!(active.table_frame(), "xy_table");
    /// assert_eq!(active.frames(), ["xy_table", "gripper_1", "gripper_2"]);
    /// let zoom = set.get(Some("zoom_3x")).unwrap();
    /// let end = zoom.pixel_to_frame([900.0, 600.0], "xy_table", Some([0.06, 0.05, 0.0])).unwrap();
    /// // 100 px right of the centre at 1.26 µm/px, with the table 10 mm further in +x.
    /// assert!((end[0] - (1e-3 + 100.0 * 1.26e-6 - 0.01)).abs() < 1e-12);
    /// ```
    pub fn load(path: impl AsRef<Path>) -> Result<CalibrationSet, CalibrationError> {
        let path = path.as_ref();
        let read_error = |source| CalibrationError::Read {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(read_error)?;
        // Read one byte past the limit to tell "at the limit" from "too large".
        let mut bytes = Vec::new();
        file.take(MAX_FILE_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(read_error)?;
        if bytes.len() as u64 > MAX_FILE_BYTES {
            return Err(CalibrationError::Parse {
                path: path.to_path_buf(),
                message: format!("larger than {MAX_FILE_BYTES} bytes; not a calibration file"),
            });
        }
        let text = String::from_utf8(bytes).map_err(|_| CalibrationError::Parse {
            path: path.to_path_buf(),
            message: "not UTF-8 text".into(),
        })?;
        Self::parse(&text, path)
    }

    /// Like [`load`](Self::load), from YAML text.
    pub fn from_yaml_str(text: &str) -> Result<CalibrationSet, CalibrationError> {
        Self::parse(text, Path::new("<text>"))
    }

    fn parse(text: &str, path: &Path) -> Result<CalibrationSet, CalibrationError> {
        let file: FileSpec = serde_norway::from_str(text).map_err(|e| CalibrationError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let in_file = |e: CalibrationError| CalibrationError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut set = CalibrationSet::new(file.limits).map_err(in_file)?;
        if file.calibrations.is_empty() {
            return Err(in_file(CalibrationError::invalid(
                "calibrations",
                "the file holds none",
            )));
        }
        for (name, spec) in file.calibrations {
            set.insert_spec(&name, &spec)
                .map_err(|source| CalibrationError::InCalibration {
                    name: format!("{name}` in `{}", path.display()),
                    source: Box::new(source),
                })?;
        }
        if let Some(active) = file.active {
            set.set_active(&active).map_err(in_file)?;
        }
        Ok(set)
    }

    /// The file text for this set (what [`save_atomic`](Self::save_atomic) writes).
    pub fn to_yaml_string(&self) -> Result<String, CalibrationError> {
        let file = FileSpec {
            active: self.active.clone(),
            limits: self.limits.clone(),
            calibrations: self
                .calibrations
                .iter()
                .map(|(name, c)| (name.clone(), c.spec().clone()))
                .collect(),
        };
        serde_norway::to_string(&file)
            .map_err(|e| CalibrationError::invalid("calibration file", e.to_string()))
    }

    /// The calibration called `name`, or the active one for `None`. Without an `active` entry a
    /// file with exactly one calibration uses that one.
    pub fn get(&self, name: Option<&str>) -> Result<&Calibration, CalibrationError> {
        let name = match name {
            Some(name) => name,
            None => match (&self.active, self.calibrations.len()) {
                (Some(active), _) => active.as_str(),
                (None, 1) => self
                    .calibrations
                    .keys()
                    .next()
                    .map(String::as_str)
                    .unwrap_or_default(),
                (None, _) => {
                    return Err(CalibrationError::NoActiveCalibration {
                        known: self.names(),
                    })
                }
            },
        };
        self.calibrations
            .get(name)
            .ok_or_else(|| CalibrationError::UnknownCalibration {
                name: name.to_string(),
                known: self.names(),
            })
    }

    /// The names of all calibrations, sorted.
    pub fn names(&self) -> Vec<String> {
        self.calibrations.keys().cloned().collect()
    }

    /// The name `get(None)` resolves to, if any.
    pub fn active_name(&self) -> Option<&str> {
        match &self.active {
            Some(active) => Some(active),
            None if self.calibrations.len() == 1 => {
                self.calibrations.keys().next().map(String::as_str)
            }
            None => None,
        }
    }

    /// Makes `name` the active calibration.
    pub fn set_active(&mut self, name: &str) -> Result<(), CalibrationError> {
        if !self.calibrations.contains_key(name) {
            return Err(CalibrationError::UnknownCalibration {
                name: name.to_string(),
                known: self.names(),
            });
        }
        self.active = Some(name.to_string());
        Ok(())
    }

    pub fn limits(&self) -> &ValidationLimits {
        &self.limits
    }

    /// Replaces the limits, if every calibration already in the set passes the new ones.
    pub fn set_limits(&mut self, limits: ValidationLimits) -> Result<(), CalibrationError> {
        limits.check()?;
        for (name, calibration) in &self.calibrations {
            validate(calibration.spec(), &limits).map_err(|source| {
                CalibrationError::InCalibration {
                    name: name.clone(),
                    source: Box::new(source),
                }
            })?;
        }
        self.limits = limits;
        Ok(())
    }

    /// A copy of this set with `calibration` stored as `name` (and made active when `activate`),
    /// or why not; this set is unchanged either way, so a caller can swap it in only on
    /// success.
    pub fn updated(
        &self,
        name: &str,
        calibration: &Calibration,
        activate: bool,
    ) -> Result<CalibrationSet, CalibrationError> {
        let mut next = self.clone();
        next.insert(name, calibration)?;
        if activate {
            next.set_active(name)?;
        }
        Ok(next)
    }

    /// Adds or replaces the calibration `name` after checking it against this set's limits
    /// (which may be stricter than those it was fitted with). Returns the one it replaced.
    pub fn insert(
        &mut self,
        name: &str,
        calibration: &Calibration,
    ) -> Result<Option<Calibration>, CalibrationError> {
        self.insert_spec(name, calibration.spec())
    }

    fn insert_spec(
        &mut self,
        name: &str,
        spec: &CalibrationSpec,
    ) -> Result<Option<Calibration>, CalibrationError> {
        check_name(name)?;
        let calibration = validate(spec, &self.limits)?;
        Ok(self.calibrations.insert(name.to_string(), calibration))
    }

    /// Writes the set to `path` so that a crash at any moment leaves either the old or the new
    /// file, complete: the text is checked to load back, written to a temporary file in the
    /// same directory and fsynced; the previous file is copied to `<name>.bak` (also via a
    /// fsynced temporary); the temporary is renamed over `path`; the directory is fsynced.
    pub fn save_atomic(&self, path: impl AsRef<Path>) -> Result<(), CalibrationError> {
        let path = path.as_ref();
        let text = self.to_yaml_string()?;
        // Never write what would be refused at start-up.
        Self::parse(&text, path)?;
        write_atomic(path, text.as_bytes(), |file| Box::new(file)).map_err(|source| {
            CalibrationError::Write {
                path: path.to_path_buf(),
                source,
            }
        })
    }
}

/// The backup that [`CalibrationSet::save_atomic`] keeps of the file it replaces.
pub fn backup_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".bak");
    path.with_file_name(name)
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

fn temp_sibling(path: &Path, purpose: &str) -> io::Result<PathBuf> {
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "the path names no file"))?;
    let unique = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut temp = std::ffi::OsString::from(".");
    temp.push(name);
    temp.push(format!(".{purpose}-{}-{unique}", std::process::id()));
    Ok(path.with_file_name(temp))
}

/// Writes `contents` to a fresh temporary next to `path` through the writer `wrap` makes of it
/// (tests wrap it in one that fails), fsyncs it, and returns the temporary's path. The
/// temporary is removed on any error.
fn write_temp(
    path: &Path,
    purpose: &str,
    contents: &[u8],
    wrap: impl FnOnce(&mut File) -> Box<dyn Write + '_>,
) -> io::Result<PathBuf> {
    let temp = temp_sibling(path, purpose)?;
    let result = (|| {
        let mut file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temp)?;
        {
            let mut writer = wrap(&mut file);
            writer.write_all(contents)?;
            writer.flush()?;
        }
        file.sync_all()
    })();
    match result {
        Ok(()) => Ok(temp),
        Err(e) => {
            let _ = fs::remove_file(&temp);
            Err(e)
        }
    }
}

pub(crate) fn write_atomic(
    path: &Path,
    contents: &[u8],
    wrap: impl FnOnce(&mut File) -> Box<dyn Write + '_>,
) -> io::Result<()> {
    let directory = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let temp = write_temp(path, "tmp", contents, wrap)?;
    let result = (|| {
        match fs::read(path) {
            Ok(previous) => {
                let backup = backup_path(path);
                let backup_temp = write_temp(&backup, "tmp", &previous, |f| Box::new(f))?;
                if let Err(e) = fs::rename(&backup_temp, &backup) {
                    let _ = fs::remove_file(&backup_temp);
                    return Err(e);
                }
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        fs::rename(&temp, path)?;
        File::open(&directory)?.sync_all()
    })();
    if result.is_err() {
        let _ = fs::remove_file(&temp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    const ONE: &str = r#"
calibrations:
  zoom_1x:
    model: affine
    pixel_to_table: [[5.0e-6, 0, 0], [0, 5.0e-6, 0], [0, 0, 1]]
"#;

    /// Writes `budget` bytes, then fails as a crash or full disk would.
    struct FailingWriter<'f> {
        file: &'f mut File,
        budget: usize,
    }

    impl Write for FailingWriter<'_> {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if self.budget == 0 {
                return Err(io::Error::other("simulated crash mid-write"));
            }
            let n = buf.len().min(self.budget);
            self.budget -= n;
            self.file.write(&buf[..n])
        }
        fn flush(&mut self) -> io::Result<()> {
            self.file.flush()
        }
    }

    fn two_calibrations() -> CalibrationSet {
        let mut set = CalibrationSet::from_yaml_str(ONE).unwrap();
        let mut spec = set.get(None).unwrap().spec().clone();
        spec.pixel_to_table[0][0] = 2.0e-6;
        spec.pixel_to_table[1][1] = 2.0e-6;
        let zoom = validate(&spec, set.limits()).unwrap();
        set.insert("zoom_3x", &zoom).unwrap();
        set.set_active("zoom_3x").unwrap();
        set
    }

    #[test]
    fn failing_writer_leaves_the_old_file_loadable() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calib.yaml");
        let old = CalibrationSet::from_yaml_str(ONE).unwrap();
        old.save_atomic(&path).unwrap();
        let before = fs::read(&path).unwrap();

        let new_text = two_calibrations().to_yaml_string().unwrap();
        for budget in [0, 1, new_text.len() / 2, new_text.len() - 1] {
            let result = write_atomic(&path, new_text.as_bytes(), |file| {
                Box::new(FailingWriter { file, budget })
            });
            assert!(result.is_err(), "budget {budget}");
            assert_eq!(fs::read(&path).unwrap(), before, "budget {budget}");
            let reloaded = CalibrationSet::load(&path).unwrap();
            assert_eq!(reloaded.names(), vec!["zoom_1x".to_string()]);
        }
        let leftovers: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            leftovers,
            vec!["calib.yaml".to_string()],
            "no temporaries left behind"
        );
    }

    #[test]
    fn save_keeps_the_previous_file_as_backup() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calib.yaml");
        CalibrationSet::from_yaml_str(ONE)
            .unwrap()
            .save_atomic(&path)
            .unwrap();
        assert!(!backup_path(&path).exists());
        let first = fs::read(&path).unwrap();
        let two = two_calibrations();
        two.save_atomic(&path).unwrap();
        assert_eq!(fs::read(backup_path(&path)).unwrap(), first);
        let reloaded = CalibrationSet::load(&path).unwrap();
        assert_eq!(reloaded.names(), two.names());
        assert_eq!(reloaded.active_name(), Some("zoom_3x"));
        // Saved with full precision: the matrices survive exactly.
        assert_eq!(
            reloaded.get(Some("zoom_3x")).unwrap().spec(),
            two.get(Some("zoom_3x")).unwrap().spec()
        );
    }

    #[test]
    fn get_resolves_names_and_the_active_one() {
        let set = CalibrationSet::from_yaml_str(ONE).unwrap();
        assert!(
            set.get(None).is_ok(),
            "a single calibration is active by default"
        );
        assert!(set.get(Some("zoom_1x")).is_ok());
        let err = set.get(Some("zoom_9x")).unwrap_err();
        assert!(err.to_string().contains("zoom_1x"), "{err}");

        let mut two = two_calibrations();
        assert_eq!(two.active_name(), Some("zoom_3x"));
        two.active = None;
        assert!(matches!(
            two.get(None),
            Err(CalibrationError::NoActiveCalibration { .. })
        ));
    }

    #[test]
    fn broken_files_are_refused_with_a_reason() {
        let cases = [
            ("not yaml at all: [", "does not parse"),
            ("calibrations: {}", "holds none"),
            ("calibrations:\n  a:\n    model: affine\n", "pixel_to_table"),
            (
                "calibrations:\n  a:\n    model: affine\n    pixel_to_table: [[5.0e-6, 0, 0], [0, 5.0e-6, 0], [0, 0, 1]]\n    colour: red\n",
                "colour",
            ),
            (
                "active: b\ncalibrations:\n  a:\n    model: affine\n    pixel_to_table: [[5.0e-6, 0, 0], [0, 5.0e-6, 0], [0, 0, 1]]\n",
                "unknown calibration `b`",
            ),
            (
                "calibrations:\n  a:\n    model: affine\n    pixel_to_table: [[5.0e-6, 0, 0], [0, 5.0e-6, 0], [0, 0, 1]]\n  a:\n    model: affine\n    pixel_to_table: [[6.0e-6, 0, 0], [0, 6.0e-6, 0], [0, 0, 1]]\n",
                "duplicate",
            ),
            (
                "calibrations:\n  a:\n    model: affine\n    pixel_to_table: [[.nan, 0, 0], [0, 5.0e-6, 0], [0, 0, 1]]\n",
                "not a finite number",
            ),
            (
                "limits: { min_meters_per_pixel: 1.0e-5, max_meters_per_pixel: 1.0e-6 }\ncalibrations:\n  a:\n    model: affine\n    pixel_to_table: [[5.0e-6, 0, 0], [0, 5.0e-6, 0], [0, 0, 1]]\n",
                "must be below",
            ),
        ];
        for (text, expected) in cases {
            let err = CalibrationSet::from_yaml_str(text).unwrap_err().to_string();
            assert!(err.contains(expected), "{text:?}: {err}");
        }
    }

    #[test]
    fn huge_and_binary_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let huge = dir.path().join("huge.yaml");
        let file = File::create(&huge).unwrap();
        file.set_len(MAX_FILE_BYTES + 1).unwrap();
        let err = CalibrationSet::load(&huge).unwrap_err().to_string();
        assert!(err.contains("larger than"), "{err}");
        let binary = dir.path().join("binary.yaml");
        fs::write(&binary, [0xff, 0xfe, 0x00, 0x81]).unwrap();
        let err = CalibrationSet::load(&binary).unwrap_err().to_string();
        assert!(err.contains("not UTF-8"), "{err}");
    }

    #[test]
    fn missing_file_is_a_read_error() {
        let dir = tempfile::tempdir().unwrap();
        let err = CalibrationSet::load(dir.path().join("none.yaml")).unwrap_err();
        assert!(matches!(err, CalibrationError::Read { .. }), "{err}");
    }
}
