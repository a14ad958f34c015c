//! `fiber-ends replay BAG`: runs the detector over every image of a rosbag2 recording, offline,
//! writing one result per frame to JSON lines and/or a results bag as they are produced.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;

use super::detect::{timed_detect, ImageReport};
use super::settings::DetectorArgs;
use crate::bag::{self, Bag, BagError, BagMessage, ResultBagWriter};
use crate::detector::{Detection, GrayImage};
use crate::interfaces::cdr::{from_cdr_bytes, to_cdr_bytes};
use crate::interfaces::endpoints::{
    config_at_mapper_scale, endpoints_message, FrameCounters, PixelMapper, ScaledPixels,
};
use crate::interfaces::image_convert::{compressed_to_gray, image_to_gray, ConvertLimits};
use crate::interfaces::{CompressedImage, FiberEndpoints, Header, Image, RosMessage};
use crate::ros::calibrated::{load_calibration, CalibratedMapper};
use crate::ros::params::NodeSettings;

/// Topic the results bag carries, as the node publishes it.
pub const RESULTS_TOPIC: &str = "/fiber_ends/endpoints";

/// Scale of `ends` when no calibration is given (frame `camera_pixels_scaled`).
pub const DEFAULT_METERS_PER_PIXEL: f64 = 1.0e-6;

#[derive(clap::Args, Debug, Clone)]
#[command(after_long_help = "\
Results are written as they are produced: each JSONL line is flushed with its frame, and a \
results bag gets one flushed MCAP chunk per frame with metadata.yaml renamed into place after \
each. If the run is killed, the JSONL holds every finished frame and the results bag lacks only \
its MCAP footer: this crate's bag reader (fiber_ends::bag) reads it as it is, other tools \
after `mcap recover`.

A corrupt image is skipped with a warning. Damaged or missing storage files and messages of \
another type are reported with the file name; the frames before and after are still written, \
and the exit status is 1.")]
pub struct ReplayArgs {
    /// rosbag2 directory (metadata.yaml plus .mcap or .db3 files) or a lone .mcap / .db3 file.
    pub bag: PathBuf,
    /// Image topic to replay; default: the bag's only sensor_msgs Image/CompressedImage topic.
    #[arg(long)]
    pub topic: Option<String>,
    /// Where results go, repeatable: FILE.jsonl (one JSON object per frame) or a directory
    /// (a new rosbag2 MCAP bag with fiber_ends_msgs/msg/FiberEndpoints on /fiber_ends/endpoints).
    #[arg(long = "out", value_name = "FILE.jsonl|DIR")]
    pub outputs: Vec<PathBuf>,
    #[command(flatten)]
    pub detector: DetectorArgs,
    /// Calibration file (as the node's `calibration_file`): the results bag's `ends` are then
    /// in --output-frame instead of scaled pixels.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Which calibration of the file; default: the file's active one.
    #[arg(long, value_name = "NAME", requires = "calibration")]
    pub calibration_name: Option<String>,
    /// Frame of the calibrated `ends`: the table frame or one of the calibration's grippers.
    #[arg(
        long,
        value_name = "FRAME",
        default_value = "xy_table",
        requires = "calibration"
    )]
    pub output_frame: String,
    /// XY-table position the images were taken at, meters (default: the calibration's
    /// reference position).
    #[arg(
        long,
        value_name = "X,Y,Z",
        value_delimiter = ',',
        num_args = 3,
        requires = "calibration"
    )]
    pub table_position: Option<Vec<f64>>,
    /// Scale of `ends` without a calibration (frame `camera_pixels_scaled`); the detector's
    /// micrometer settings use it too, as the node's do.
    #[arg(long, default_value_t = DEFAULT_METERS_PER_PIXEL)]
    pub meters_per_pixel: f64,
}

/// Counts of one replay, printed at the end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReplaySummary {
    /// Frames detected and written.
    pub frames: u64,
    /// Frames whose image could not be decoded (skipped with a warning).
    pub skipped: u64,
    /// Bag problems: messages of the wrong type, damaged or missing storage files.
    pub errors: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error("{0}")]
    Config(String),
    #[error("{0}")]
    Usage(String),
    #[error("{}: {source}", path.display())]
    Output {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{errors} bag error(s) (see above); the {frames} frames read before and between them were written")]
    Incomplete { frames: u64, errors: u64 },
}

/// One line of the JSON-lines output: where the frame is in the bag, then exactly the fields
/// of `detect --json` (with the topic as `image`).
#[derive(Serialize)]
struct FrameRecord<'a> {
    bag_time_ns: u64,
    header_stamp: Stamp,
    frame_index: u64,
    #[serde(flatten)]
    report: ImageReport<'a>,
}

#[derive(Serialize)]
struct Stamp {
    sec: i32,
    nanosec: u32,
}

enum Output {
    Jsonl {
        path: PathBuf,
        file: BufWriter<File>,
    },
    Bag(Box<ResultBagWriter>),
}

impl Output {
    fn open(path: &Path) -> Result<Output, ReplayError> {
        let is_jsonl = path
            .extension()
            .is_some_and(|ext| ext == "jsonl" || ext == "ndjson");
        if is_jsonl {
            let file = File::create(path).map_err(|source| ReplayError::Output {
                path: path.to_path_buf(),
                source,
            })?;
            return Ok(Output::Jsonl {
                path: path.to_path_buf(),
                file: BufWriter::new(file),
            });
        }
        if path.extension().is_some() && !path.is_dir() {
            return Err(ReplayError::Usage(format!(
                "--out {}: give a FILE.jsonl or a directory for a results bag",
                path.display()
            )));
        }
        let schema = bag::schema::fiber_endpoints_definition()
            .map_err(|err| ReplayError::Usage(err.to_string()))?;
        let writer = ResultBagWriter::create(
            path,
            RESULTS_TOPIC,
            &FiberEndpoints::TYPE_NAME.full(),
            &schema,
        )?;
        Ok(Output::Bag(Box::new(writer)))
    }
}

/// Decodes one image message into its header and the detector's image.
fn decode_frame(
    message: &BagMessage,
    limits: &ConvertLimits,
) -> Result<(Header, GrayImage), String> {
    if message.message_type == bag::COMPRESSED_IMAGE_TYPE {
        let image: CompressedImage =
            from_cdr_bytes(&message.data).map_err(|err| err.to_string())?;
        let gray = compressed_to_gray(&image, limits).map_err(|err| err.to_string())?;
        Ok((image.header, gray))
    } else {
        let image: Image = from_cdr_bytes(&message.data).map_err(|err| err.to_string())?;
        let gray = image_to_gray(&image, limits).map_err(|err| err.to_string())?;
        Ok((image.header, gray))
    }
}

/// The calibrated mapping the node would use with the same file and frame, or scaled pixels.
fn pixel_mapper(args: &ReplayArgs) -> Result<Box<dyn PixelMapper>, ReplayError> {
    let Some(file) = &args.calibration else {
        let scaled = ScaledPixels::new(args.meters_per_pixel).map_err(ReplayError::Usage)?;
        return Ok(Box::new(scaled));
    };
    let settings = NodeSettings {
        calibration_file: file.display().to_string(),
        calibration_name: args.calibration_name.clone().unwrap_or_default(),
        output_frame: args.output_frame.clone(),
        table_position: args.table_position.clone().unwrap_or_default(),
        ..NodeSettings::default()
    };
    let active = load_calibration(&settings)
        .map_err(|reason| ReplayError::Config(format!("{}: {reason}", file.display())))?
        .ok_or_else(|| ReplayError::Usage("--calibration needs a file name".into()))?;
    Ok(Box::new(CalibratedMapper::new(active, &settings)))
}

fn progress_bar(total: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}")
    {
        bar.set_style(style);
    }
    bar
}

/// Runs the replay; see [`ReplayArgs`]. Returns the counts, or why it could not finish.
pub fn run(args: ReplayArgs) -> Result<ReplaySummary, ReplayError> {
    let config = args.detector.resolve().map_err(ReplayError::Config)?;
    let mapper = pixel_mapper(&args)?;
    let bag = Bag::open(&args.bag)?;
    let topic = bag.image_topic(args.topic.as_deref())?.clone();
    let mut outputs = args
        .outputs
        .iter()
        .map(|path| Output::open(path))
        .collect::<Result<Vec<_>, _>>()?;
    let limits = ConvertLimits::default();
    let bar = progress_bar(topic.message_count);
    let warn = |text: String| bar.suspend(|| eprintln!("fiber-ends: warning: {text}"));

    let started = Instant::now();
    let mut summary = ReplaySummary::default();
    let mut messages = bag.messages(&topic);
    let mut frame_index = 0u64;
    for item in messages.by_ref() {
        let message = match item {
            Ok(message) => message,
            Err(err) => {
                summary.errors += 1;
                bar.suspend(|| eprintln!("fiber-ends: error: {err}"));
                continue;
            }
        };
        let index = frame_index;
        frame_index += 1;
        bar.inc(1);
        let frame_started = Instant::now();
        let (header, image) = match decode_frame(&message, &limits) {
            Ok(frame) => frame,
            Err(reason) => {
                summary.skipped += 1;
                warn(format!(
                    "{}: skipping frame {index} (bag time {} ns): {reason}",
                    message.path.display(),
                    message.log_time_ns
                ));
                continue;
            }
        };
        // At the scale of the published lengths, as the node detects.
        let scaled =
            config_at_mapper_scale(&config, mapper.as_ref(), image.width(), image.height());
        let (detection, detect_ms) = timed_detect(&image, &scaled);
        // Conversion included, as the node reports it in processing_time.
        let processing = frame_started.elapsed();
        for output in &mut outputs {
            write_result(
                output,
                &message,
                &header,
                index,
                &detection,
                Timing {
                    detect_ms,
                    processing,
                },
                mapper.as_ref(),
                &topic.name,
            )?;
        }
        summary.frames += 1;
    }
    bar.finish_and_clear();
    for file in &messages.unfinished_files {
        warn(format!(
            "{}: no MCAP summary/footer (an unfinished recording); recovered by reading it linearly",
            file.display()
        ));
    }
    for output in outputs {
        if let Output::Bag(writer) = output {
            writer.finish()?;
        }
    }
    report(&args.bag, &topic.name, &summary, started.elapsed());
    if summary.errors > 0 {
        return Err(ReplayError::Incomplete {
            frames: summary.frames,
            errors: summary.errors,
        });
    }
    Ok(summary)
}

/// How long one frame took: detection alone (as `detect` reports it) and with conversion.
#[derive(Clone, Copy)]
struct Timing {
    detect_ms: f64,
    processing: Duration,
}

#[allow(clippy::too_many_arguments)]
fn write_result(
    output: &mut Output,
    message: &BagMessage,
    header: &Header,
    index: u64,
    detection: &Detection,
    timing: Timing,
    mapper: &dyn PixelMapper,
    topic: &str,
) -> Result<(), ReplayError> {
    match output {
        Output::Jsonl { path, file } => {
            let record = FrameRecord {
                bag_time_ns: message.log_time_ns,
                header_stamp: Stamp {
                    sec: header.stamp.sec,
                    nanosec: header.stamp.nanosec,
                },
                frame_index: index,
                report: ImageReport::new(topic.to_string(), detection, timing.detect_ms, None),
            };
            let line = serde_json::to_string(&record).map_err(|err| ReplayError::Output {
                path: path.clone(),
                source: err.into(),
            })?;
            // One flushed line per frame: an interrupted run keeps every finished frame.
            writeln!(file, "{line}")
                .and_then(|()| file.flush())
                .map_err(|source| ReplayError::Output {
                    path: path.clone(),
                    source,
                })
        }
        Output::Bag(writer) => {
            let counters = FrameCounters {
                received: index + 1,
                dropped: 0,
            };
            let result = endpoints_message(detection, header, mapper, timing.processing, counters);
            let data = to_cdr_bytes(&result).map_err(|err| ReplayError::Output {
                path: writer.path().to_path_buf(),
                source: std::io::Error::other(err.to_string()),
            })?;
            writer.write(message.log_time_ns, &data)?;
            Ok(())
        }
    }
}

fn report(bag: &Path, topic: &str, summary: &ReplaySummary, elapsed: Duration) {
    let seconds = elapsed.as_secs_f64();
    let rate = if seconds > 0.0 {
        summary.frames as f64 / seconds
    } else {
        0.0
    };
    eprintln!(
        "fiber-ends: replayed {} ({topic}): {} frames, {} skipped, {} errors in {seconds:.2} s ({rate:.1} frames/s)",
        bag.display(),
        summary.frames,
        summary.skipped,
        summary.errors
    );
}
