//! Wiring of the node to ros2-client: participant, parameters, topics, the
//! pixel_to_stage service, and the receiver / worker threads.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures::executor::block_on;
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, ParameterValue, Publisher,
    QosProfile, ServiceMapping, ServiceTypeName,
};

use crate::detector::{self, Detection, DetectorConfig, GrayImage};
use crate::interfaces::endpoints::{
    config_at_mapper_scale, endpoints_message, FrameCounters, PixelMapper, ScaledPixels,
};
use crate::interfaces::fiber_ends_msgs::services;
use crate::interfaces::image_convert::{compressed_to_gray, image_to_gray, ConvertLimits};
use crate::interfaces::{
    CompressedImage, FiberEndpoints, Header, Image, PixelToStageRequest, PixelToStageResponse,
    RosMessage, RosTypeName,
};

use super::args::{self, ParamSource, RosArgs};
use super::calibrated::{load_calibration, ActiveCalibration, CalibratedMapper};
use super::frames::{Frame, IncomingImage, LatestFrame};
use super::logging::{Level, Logger};
use super::params::{params_from_yaml, NodeSettings, START_UP_ONLY};

/// Default node name (`-r __node:=...` changes it).
pub const NODE_NAME: &str = "fiber_ends";

/// How often dropped frames are reported.
const DROP_REPORT_INTERVAL: Duration = Duration::from_secs(5);

pub(super) type Shared<T> = Arc<Mutex<T>>;

pub(super) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The single entry to the detector: a panic inside it becomes an error, so one
/// bad frame cannot take the node down.
pub fn run_detection(image: &GrayImage, config: &DetectorConfig) -> Result<Detection, String> {
    catch_unwind(AssertUnwindSafe(|| detector::detect(image, config))).map_err(|panic| {
        panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into())
    })
}

/// What the node works with: its parameters and the calibration they select.
#[derive(Clone, Debug, Default)]
pub struct NodeState {
    pub settings: NodeSettings,
    pub calibration: Option<ActiveCalibration>,
    /// The newest position from `table_position_topic`, with its stamp; overrides the
    /// `table_position` parameter once one has arrived.
    pub table_from_topic: Option<([f64; 3], crate::interfaces::Time)>,
}

/// Changes of declared parameters made by the node itself (not through the parameter
/// services), e.g. `calibration_name` after `set_calibration`. ros2-client keeps the declared
/// values in the `Node`, which one thread owns once set up; `set` hands the change to it and
/// waits until it is applied, so the parameter services show it afterwards.
#[derive(Clone)]
pub struct ParameterUpdates {
    sender: std::sync::mpsc::Sender<ParameterUpdate>,
}

type ParameterUpdate = (
    String,
    ParameterValue,
    std::sync::mpsc::Sender<Result<(), String>>,
);

impl ParameterUpdates {
    /// A handle and the receiving end for [`apply_parameter_updates`].
    fn channel() -> (ParameterUpdates, std::sync::mpsc::Receiver<ParameterUpdate>) {
        let (sender, receiver) = std::sync::mpsc::channel();
        (ParameterUpdates { sender }, receiver)
    }

    /// Sets `name` to `value` as a `ros2 param set` would (validator and set action run).
    pub fn set(&self, name: &str, value: ParameterValue) -> Result<(), String> {
        let (ack, done) = std::sync::mpsc::channel();
        self.sender
            .send((name.to_string(), value, ack))
            .map_err(|_| "the node is shutting down".to_string())?;
        done.recv_timeout(Duration::from_secs(5))
            .map_err(|_| "the node did not apply the change in time".to_string())?
    }
}

/// Owns the node and applies [`ParameterUpdates`] until every handle is gone.
fn apply_parameter_updates(node: Node, updates: std::sync::mpsc::Receiver<ParameterUpdate>) {
    for (name, value, ack) in updates {
        let _ = ack.send(node.set_parameter(&name, value));
    }
}

/// The pixel-to-stage mapping for the current state: the calibration when one is
/// loaded, else pixel scaling in `camera_pixels_scaled`.
pub fn mapper_for(state: &NodeState) -> Box<dyn PixelMapper> {
    if let Some(active) = &state.calibration {
        let mut settings = state.settings.clone();
        if let Some((position, _)) = state.table_from_topic {
            settings.table_position = position.to_vec();
        }
        return Box::new(CalibratedMapper::new(active.clone(), &settings));
    }
    // with_param refuses bad scales; the default scale is only a last resort.
    Box::new(ScaledPixels::new(state.settings.meters_per_pixel).unwrap_or_default())
}

/// Answers one PixelToStage request.
pub fn pixel_to_stage(
    mapper: &dyn PixelMapper,
    request: &PixelToStageRequest,
) -> PixelToStageResponse {
    let frame = if request.target_frame.is_empty() {
        mapper.output_frame().to_string()
    } else {
        request.target_frame.clone()
    };
    let mut points = Vec::with_capacity(request.pixels.len());
    for (i, p) in request.pixels.iter().enumerate() {
        match mapper.map([p.x, p.y], &request.target_frame) {
            Ok(point) => points.push(point),
            Err(e) => {
                return PixelToStageResponse {
                    success: false,
                    message: format!("pixel {i}: {e}"),
                    points: vec![],
                    frame_id: String::new(),
                }
            }
        }
    }
    let message = if mapper.calibration_name().is_empty() {
        format!(
            "no calibration loaded: points are pixels scaled into `{}`",
            mapper.output_frame()
        )
    } else {
        format!("mapped with calibration `{}`", mapper.calibration_name())
    };
    PixelToStageResponse {
        success: true,
        message,
        points,
        frame_id: frame,
    }
}

fn env_domain_id() -> Result<u16, String> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => match s.trim().parse::<u16>() {
            Ok(id) if id <= 232 => Ok(id),
            _ => Err(format!("ROS_DOMAIN_ID `{s}` is not a domain id in 0..=232")),
        },
    }
}

/// Whether discovery must stay on this host: `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`,
/// or the older `ROS_LOCALHOST_ONLY=1`.
fn env_localhost_only() -> bool {
    let range = std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE").unwrap_or_default();
    range.eq_ignore_ascii_case("LOCALHOST")
        || std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| v.trim() == "1")
}

pub(super) fn ros_name(full: &str) -> Result<Name, String> {
    Name::parse(full).map_err(|e| format!("invalid ROS name `{full}`: {e:?}"))
}

pub(super) fn message_type(t: RosTypeName) -> MessageTypeName {
    MessageTypeName::new(t.package, t.name)
}

/// Applies the command line's parameter sources in order. Names the node does
/// not have are skipped (a `/**` section may be meant for other nodes).
fn apply_param_sources(
    settings: NodeSettings,
    args: &RosArgs,
    fqn: &str,
    log: &Logger,
) -> Result<NodeSettings, String> {
    let known: Vec<String> = settings.parameters().into_iter().map(|(n, _)| n).collect();
    let mut settings = settings;
    let mut apply = |name: &str, value: &ParameterValue, origin: &str| -> Result<(), String> {
        if !known.iter().any(|k| k == name) {
            if name != "use_sim_time" {
                log.warn(&format!("{origin}: ignoring unknown parameter `{name}`"));
            }
            return Ok(());
        }
        settings = settings
            .with_param(name, value)
            .map_err(|e| format!("{origin}: {e}"))?;
        Ok(())
    };
    for source in &args.params {
        match source {
            ParamSource::Value(name, value) => apply(name, value, "-p")?,
            ParamSource::File(path) => {
                let text = std::fs::read_to_string(path)
                    .map_err(|e| format!("cannot read params file {}: {e}", path.display()))?;
                let origin = path.display().to_string();
                for (name, value) in params_from_yaml(&text, fqn)
                    .map_err(|e| format!("params file {origin}: {e}"))?
                {
                    apply(&name, &value, &origin)?;
                }
            }
        }
    }
    Ok(settings)
}

/// Runs the node until the process is stopped. `argv` follows the `node` subcommand.
pub fn run(argv: &[String]) -> ExitCode {
    match run_inner(argv) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("[FATAL] fiber-ends node: {e}");
            ExitCode::FAILURE
        }
    }
}

struct Topics {
    image: String,
    compressed: String,
    endpoints: String,
    debug_image: String,
    pixel_to_stage: String,
    set_calibration: String,
    get_calibration: String,
    table_position: String,
}

fn run_inner(argv: &[String]) -> Result<(), String> {
    let args = args::parse(argv).map_err(|e| e.to_string())?;
    if let Some(extra) = args.other.first() {
        return Err(format!(
            "unexpected argument `{extra}` (node options go after --ros-args)"
        ));
    }
    let node_name = args.node_name.clone().unwrap_or_else(|| NODE_NAME.into());
    let namespace = args.namespace.clone().unwrap_or_else(|| "/".into());
    let fqn = args::resolve_name(&node_name, &namespace, &node_name);
    let level = Level::parse(args.log_level.as_deref().unwrap_or("info"));
    let boot_log = Logger::stderr_only(&node_name, level);

    let settings = apply_param_sources(NodeSettings::default(), &args, &fqn, &boot_log)?;
    let remap = |name: &str| args::remap(name, &args, &namespace, &node_name);
    let topics = Topics {
        image: remap(&settings.image_topic),
        compressed: remap(&format!("{}/compressed", settings.image_topic)),
        endpoints: remap(&settings.endpoints_topic),
        debug_image: remap(&settings.debug_image_topic),
        pixel_to_stage: remap(&settings.pixel_to_stage_service),
        set_calibration: remap(&settings.set_calibration_service),
        get_calibration: remap(&settings.get_calibration_service),
        table_position: if settings.table_position_topic.is_empty() {
            String::new()
        } else {
            remap(&settings.table_position_topic)
        },
    };

    let domain_id = env_domain_id()?;
    let localhost_only = env_localhost_only();
    let mut participant = rustdds::DomainParticipantBuilder::new(domain_id);
    if localhost_only {
        participant = participant.with_only_networks([std::net::Ipv4Addr::LOCALHOST]);
    }
    let participant = participant
        .build()
        .map_err(|e| format!("cannot create the DDS participant on domain {domain_id}: {e:?}"))?;
    let context = Context::from_domain_participant(participant)
        .map_err(|e| format!("cannot create the ROS context: {e:?}"))?;

    let calibration = match load_calibration(&settings) {
        Ok(c) => c,
        Err(e) => {
            boot_log.error(&format!(
                "CALIBRATION NOT LOADED: {e}. Running WITHOUT calibration: ends are published \
                 in `{}` (pixels x meters_per_pixel), not in stage coordinates",
                ScaledPixels::FRAME
            ));
            None
        }
    };
    let state = NodeState {
        settings: settings.clone(),
        calibration,
        table_from_topic: None,
    };
    let shared: Shared<NodeState> = Arc::new(Mutex::new(state.clone()));
    let validate = {
        let shared = shared.clone();
        move |name: &str, value: &ParameterValue| {
            check_runtime_set(&lock(&shared), name, value).map(|_| ())
        }
    };
    let set_action = {
        let shared = shared.clone();
        move |name: &str, value: &ParameterValue| {
            let mut current = lock(&shared);
            *current = check_runtime_set(&current, name, value)?;
            Ok(())
        }
    };
    let mut options = NodeOptions::new()
        .enable_rosout(args.rosout.unwrap_or(true))
        .start_parameter_services(true)
        .parameter_validator(Box::new(validate))
        .parameter_set_action(Box::new(set_action));
    for (name, value) in settings.parameters() {
        options = options.declare_parameter(&name, value);
    }
    let node_name_ros = NodeName::new(&namespace, &node_name)
        .map_err(|e| format!("invalid node name {fqn}: {e:?}"))?;
    let mut node = context
        .new_node(node_name_ros, options)
        .map_err(|e| format!("cannot create node {fqn}: {e}"))?;
    let log = Arc::new(Logger::with_rosout(
        &node_name,
        level,
        node.logging_handle(),
    ));

    let spinner = node
        .spinner()
        .map_err(|e| format!("cannot start the spinner: {e:?}"))?;
    std::thread::Builder::new()
        .name("ros-spinner".into())
        .spawn(move || block_on(spinner.spin()))
        .map_err(|e| e.to_string())?;

    match &state.calibration {
        Some(active) => log.info(&format!(
            "calibration `{}` from {}: ends in `{}`",
            active.name, settings.calibration_file, settings.output_frame
        )),
        None => log.warn(&format!(
            "no calibration: ends are pixels x {} m/px in frame `{}`",
            settings.meters_per_pixel,
            ScaledPixels::FRAME
        )),
    }

    let slot = Arc::new(LatestFrame::new());
    start_image_subscriptions(&mut node, &topics, &settings, &slot, &log)?;

    let endpoints_qos = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 });
    let endpoints_topic = node
        .create_topic(
            &ros_name(&topics.endpoints)?,
            message_type(FiberEndpoints::TYPE_NAME),
            &endpoints_qos,
        )
        .map_err(|e| format!("topic {}: {e:?}", topics.endpoints))?;
    let endpoints_pub: Publisher<FiberEndpoints> = node
        .create_publisher(&endpoints_topic, None)
        .map_err(|e| format!("publisher {}: {e:?}", topics.endpoints))?;

    let debug_qos = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .history(History::KeepLast { depth: 1 });
    let debug_topic = node
        .create_topic(
            &ros_name(&topics.debug_image)?,
            message_type(Image::TYPE_NAME),
            &debug_qos,
        )
        .map_err(|e| format!("topic {}: {e:?}", topics.debug_image))?;
    let debug_pub: Publisher<Image> = node
        .create_publisher(&debug_topic, None)
        .map_err(|e| format!("publisher {}: {e:?}", topics.debug_image))?;

    start_pixel_to_stage(&mut node, &topics, &shared, &log)?;
    let (parameter_updates, parameter_update_queue) = ParameterUpdates::channel();
    super::calibration_services::start(
        &mut node,
        &super::calibration_services::Names {
            set_calibration: &topics.set_calibration,
            get_calibration: &topics.get_calibration,
            table_position: &topics.table_position,
        },
        &shared,
        parameter_updates,
        &log,
    )?;

    log.info(&format!(
        "{fqn} ready on domain {domain_id}{}: images {}{}, endpoints {}, service {}",
        if localhost_only {
            " (localhost only)"
        } else {
            ""
        },
        topics.image,
        if settings.subscribe_compressed {
            format!(" and {}", topics.compressed)
        } else {
            String::new()
        },
        topics.endpoints,
        topics.pixel_to_stage,
    ));

    // The node lives on in the thread applying parameter updates; the worker runs here.
    std::thread::Builder::new()
        .name("parameter-updates".into())
        .spawn(move || apply_parameter_updates(node, parameter_update_queue))
        .map_err(|e| e.to_string())?;
    detection_worker(&slot, &shared, &endpoints_pub, &debug_pub, &log);
    Ok(())
}

/// A run-time parameter set: start-up-only parameters may not change, and a
/// change of calibration file, name or output frame must load, or it is refused
/// and the active calibration kept.
fn check_runtime_set(
    current: &NodeState,
    name: &str,
    value: &ParameterValue,
) -> Result<NodeState, String> {
    let settings = current.settings.with_param(name, value)?;
    if settings == current.settings {
        return Ok(current.clone());
    }
    if START_UP_ONLY.contains(&name) {
        return Err(format!(
            "`{name}` is read at start-up only; restart the node to change it"
        ));
    }
    let calibration = if matches!(
        name,
        "calibration_file" | "calibration_name" | "output_frame"
    ) {
        load_calibration(&settings)?
    } else {
        current.calibration.clone()
    };
    Ok(NodeState {
        settings,
        calibration,
        ..current.clone()
    })
}

fn image_qos() -> QosProfile {
    // Best effort matches both reliable and best-effort (sensor data) publishers.
    QosProfile::subscription_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

fn start_image_subscriptions(
    node: &mut Node,
    topics: &Topics,
    settings: &NodeSettings,
    slot: &Arc<LatestFrame>,
    log: &Arc<Logger>,
) -> Result<(), String> {
    let qos = image_qos();
    let raw_topic = node
        .create_topic(
            &ros_name(&topics.image)?,
            message_type(Image::TYPE_NAME),
            &qos,
        )
        .map_err(|e| format!("topic {}: {e:?}", topics.image))?;
    let raw_sub = node
        .create_subscription::<Image>(&raw_topic, Some(qos.clone()))
        .map_err(|e| format!("subscription {}: {e:?}", topics.image))?;
    {
        let (slot, log, topic) = (slot.clone(), log.clone(), topics.image.clone());
        std::thread::Builder::new()
            .name("image-receiver".into())
            .spawn(move || loop {
                match block_on(raw_sub.async_take()) {
                    Ok((msg, _)) => slot.put(Frame {
                        image: IncomingImage::Raw(msg),
                        received: Instant::now(),
                    }),
                    Err(e) => {
                        log.warn(&format!("{topic}: cannot read a message: {e:?}"));
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
            })
            .map_err(|e| e.to_string())?;
    }
    if settings.subscribe_compressed {
        let topic = node
            .create_topic(
                &ros_name(&topics.compressed)?,
                message_type(CompressedImage::TYPE_NAME),
                &qos,
            )
            .map_err(|e| format!("topic {}: {e:?}", topics.compressed))?;
        let sub = node
            .create_subscription::<CompressedImage>(&topic, Some(qos))
            .map_err(|e| format!("subscription {}: {e:?}", topics.compressed))?;
        let (slot, log, topic) = (slot.clone(), log.clone(), topics.compressed.clone());
        std::thread::Builder::new()
            .name("compressed-receiver".into())
            .spawn(move || loop {
                match block_on(sub.async_take()) {
                    Ok((msg, _)) => slot.put(Frame {
                        image: IncomingImage::Compressed(msg),
                        received: Instant::now(),
                    }),
                    Err(e) => {
                        log.warn(&format!("{topic}: cannot read a message: {e:?}"));
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
            })
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn start_pixel_to_stage(
    node: &mut Node,
    topics: &Topics,
    shared: &Shared<NodeState>,
    log: &Arc<Logger>,
) -> Result<(), String> {
    let (shared, refusal_log, name) = (shared.clone(), log.clone(), topics.pixel_to_stage.clone());
    serve(
        node,
        &topics.pixel_to_stage,
        services::PIXEL_TO_STAGE,
        log,
        move |request: PixelToStageRequest| -> PixelToStageResponse {
            let mapper = mapper_for(&lock(&shared));
            let response = pixel_to_stage(mapper.as_ref(), &request);
            if !response.success {
                refusal_log.warn(&format!("{name}: refused: {}", response.message));
            }
            response
        },
    )
}

/// Reliable, volatile, keep-last 10: what rclpy service clients use.
pub(super) fn service_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// Answers requests of one service on a thread of its own, with `answer`.
pub(super) fn serve<Req, Resp>(
    node: &mut Node,
    name: &str,
    service: RosTypeName,
    log: &Arc<Logger>,
    answer: impl Fn(Req) -> Resp + Send + 'static,
) -> Result<(), String>
where
    Req: ros2_client::Message + Clone + Send + 'static,
    Resp: ros2_client::Message + Send + 'static,
{
    let server = node
        .create_server::<Req, Resp>(
            ServiceMapping::Enhanced,
            &ros_name(name)?,
            &ServiceTypeName::new(service.package, service.name),
            service_qos(),
            service_qos(),
        )
        .map_err(|e| format!("service {name}: {e:?}"))?;
    let (log, name) = (log.clone(), name.to_string());
    std::thread::Builder::new()
        .name(format!("service {name}"))
        .spawn(move || loop {
            match block_on(server.async_receive_request()) {
                Ok((id, request)) => {
                    if let Err(e) = server.send_response(id, answer(request)) {
                        log.warn(&format!("{name}: cannot send the response: {e:?}"));
                    }
                }
                Err(e) => {
                    log.warn(&format!("{name}: cannot read a request: {e:?}"));
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        })
        .map_err(|e| e.to_string())?;
    Ok(())
}

fn describe(header: &Header) -> String {
    format!(
        "frame stamped {}.{:09} (frame_id `{}`)",
        header.stamp.sec, header.stamp.nanosec, header.frame_id
    )
}

fn debug_image(
    detection: &Detection,
    gray: &GrayImage,
    header: &Header,
    config: &DetectorConfig,
    scale: f64,
) -> Image {
    let clearance = config.graph.in_pixels(config.meters_per_pixel);
    let mut rgb = crate::overlay::draw(detection, gray, clearance.clearance_radius_px);
    if scale < 1.0 {
        let w = ((rgb.width() as f64 * scale).round() as u32).max(1);
        let h = ((rgb.height() as f64 * scale).round() as u32).max(1);
        rgb = image::imageops::resize(&rgb, w, h, image::imageops::FilterType::Triangle);
    }
    Image {
        header: header.clone(),
        height: rgb.height(),
        width: rgb.width(),
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: rgb.width() * 3,
        data: rgb.into_raw(),
    }
}

fn detection_worker(
    slot: &LatestFrame,
    shared: &Shared<NodeState>,
    endpoints_pub: &Publisher<FiberEndpoints>,
    debug_pub: &Publisher<Image>,
    log: &Logger,
) {
    let mut last_report = Instant::now();
    let mut dropped_at_report = 0;
    loop {
        if last_report.elapsed() >= DROP_REPORT_INTERVAL {
            let dropped = slot.dropped();
            if dropped > dropped_at_report {
                log.warn(&format!(
                    "{} frames dropped in the last {} s (detection slower than the camera; \
                     the newest frame is processed), {dropped} since start",
                    dropped - dropped_at_report,
                    last_report.elapsed().as_secs()
                ));
            }
            dropped_at_report = dropped;
            last_report = Instant::now();
        }
        let Some(frame) = slot.take(Duration::from_millis(500)) else {
            if slot.is_closed() {
                return;
            }
            continue;
        };
        let state = lock(shared).clone();
        let settings = &state.settings;
        let started = Instant::now();
        let limits = ConvertLimits {
            max_pixels: u64::try_from(settings.max_image_pixels).unwrap_or(0),
        };
        let header = frame.image.header().clone();
        let gray = match &frame.image {
            IncomingImage::Raw(m) => image_to_gray(m, &limits),
            IncomingImage::Compressed(m) => compressed_to_gray(m, &limits),
        };
        let gray = match gray {
            Ok(g) => g,
            Err(e) => {
                log.error(&format!("image rejected, {}: {e}", describe(&header)));
                continue;
            }
        };
        // The micrometer settings use the scale the published lengths use.
        let mapper = mapper_for(&state);
        let config = config_at_mapper_scale(
            &settings.detector,
            mapper.as_ref(),
            gray.width(),
            gray.height(),
        );
        let detection = match run_detection(&gray, &config) {
            Ok(d) => d,
            Err(e) => {
                log.error(&format!(
                    "detector failed on the {}: {e}",
                    describe(&header)
                ));
                continue;
            }
        };
        let message = endpoints_message(
            &detection,
            &header,
            mapper.as_ref(),
            started.elapsed(),
            FrameCounters {
                received: slot.received(),
                dropped: slot.dropped(),
            },
        );
        if let Err(e) = endpoints_pub.publish(message) {
            log.error(&format!("cannot publish endpoints: {e:?}"));
        }
        if settings.publish_debug_image {
            if let Err(e) = debug_pub.publish(debug_image(
                &detection,
                &gray,
                &header,
                &config,
                settings.debug_image_scale,
            )) {
                log.warn(&format!("debug image not published: {e:?}"));
            }
        }
        log.debug(&format!(
            "{}: {} fibers in {:.1} ms",
            describe(&header),
            detection.fibers.len(),
            started.elapsed().as_secs_f64() * 1e3
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interfaces::Point;

    #[test]
    fn pixel_to_stage_without_calibration_scales_and_says_so() {
        let m = ScaledPixels::new(1e-6).unwrap();
        let r = pixel_to_stage(
            &m,
            &PixelToStageRequest {
                pixels: vec![Point::new(100.0, 200.0, 0.0)],
                target_frame: String::new(),
            },
        );
        assert!(r.success);
        assert_eq!(r.frame_id, ScaledPixels::FRAME);
        assert!(r.message.contains("no calibration"));
        assert!((r.points[0].y - 2e-4).abs() < 1e-15);
    }

    #[test]
    fn pixel_to_stage_refuses_unknown_frames_and_nan() {
        let m = ScaledPixels::new(1e-6).unwrap();
        let r = pixel_to_stage(
            &m,
            &PixelToStageRequest {
                pixels: vec![Point::new(1.0, 1.0, 0.0)],
                target_frame: "gripper_7".into(),
            },
        );
        assert!(!r.success && r.points.is_empty());
        assert!(r.message.contains("gripper_7"));
        let r = pixel_to_stage(
            &m,
            &PixelToStageRequest {
                pixels: vec![Point::new(1.0, 1.0, 0.0), Point::new(f64::NAN, 1.0, 0.0)],
                target_frame: String::new(),
            },
        );
        assert!(!r.success && r.message.contains("pixel 1"));
    }

    #[test]
    fn start_up_only_parameters_are_refused_at_run_time() {
        let s = NodeState::default();
        let e =
            check_runtime_set(&s, "image_topic", &ParameterValue::String("/x".into())).unwrap_err();
        assert!(e.contains("start-up"));
        // Setting the same value again is harmless.
        assert!(check_runtime_set(
            &s,
            "image_topic",
            &ParameterValue::String(s.settings.image_topic.clone())
        )
        .is_ok());
        assert!(check_runtime_set(
            &s,
            "calibration_file",
            &ParameterValue::String("c.yaml".into())
        )
        .is_err());
        assert!(
            check_runtime_set(&s, "detector.median_window", &ParameterValue::Integer(5)).is_ok()
        );
    }

    #[test]
    fn calibration_changes_load_or_are_refused_keeping_the_active_one() {
        let example = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/launch-config/calibration.example.yaml"
        );
        let s = NodeState::default();
        let with = check_runtime_set(
            &s,
            "calibration_file",
            &ParameterValue::String(example.into()),
        )
        .unwrap();
        assert_eq!(with.calibration.as_ref().unwrap().name, "zoom_1x");
        assert_eq!(mapper_for(&with).output_frame(), "xy_table");
        let e = check_runtime_set(
            &with,
            "calibration_name",
            &ParameterValue::String("zoom_99x".into()),
        )
        .unwrap_err();
        assert!(e.contains("zoom_99x"), "{e}");
        let zoom3 = check_runtime_set(
            &with,
            "calibration_name",
            &ParameterValue::String("zoom_3x".into()),
        )
        .unwrap();
        assert_eq!(mapper_for(&zoom3).calibration_name(), "zoom_3x");
        let to_gripper = check_runtime_set(
            &with,
            "output_frame",
            &ParameterValue::String("gripper_1".into()),
        )
        .unwrap();
        assert_eq!(mapper_for(&to_gripper).output_frame(), "gripper_1");
        assert!(check_runtime_set(
            &with,
            "output_frame",
            &ParameterValue::String("nowhere".into())
        )
        .is_err());
        let none = check_runtime_set(
            &with,
            "calibration_file",
            &ParameterValue::String(String::new()),
        )
        .unwrap();
        assert_eq!(mapper_for(&none).output_frame(), ScaledPixels::FRAME);
    }
}
