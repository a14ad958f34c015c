//! The node's calibration endpoints on ROS 2: `set_calibration` and `get_calibration`
//! (`fiber_ends_msgs/srv`, Enhanced service mapping) and the optional table position topic
//! (`geometry_msgs/PointStamped`). The answers themselves come from [`super::calibration`].

use std::sync::Arc;
use std::time::Duration;

use futures::executor::block_on;
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Node, QosProfile, ServiceMapping, ServiceTypeName,
};

use crate::interfaces::fiber_ends_msgs::services;
use crate::interfaces::{
    GetCalibrationRequest, GetCalibrationResponse, PointStamped, RosMessage, SetCalibrationRequest,
    SetCalibrationResponse,
};

use super::calibration::CalibrationState;
use super::logging::Logger;
use super::node::{lock, message_type, ros_name, Shared};
use super::params::NodeSettings;

/// Resolved (remapped) names; an empty `table_position` means no topic.
pub struct Names<'a> {
    pub set_calibration: &'a str,
    pub get_calibration: &'a str,
    pub table_position: &'a str,
}

fn service_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// Starts both services and, when configured, the table position subscription.
pub fn start(
    node: &mut Node,
    names: &Names<'_>,
    settings: &Shared<NodeSettings>,
    calibration: &Shared<CalibrationState>,
    log: &Arc<Logger>,
) -> Result<(), String> {
    let t = services::SET_CALIBRATION;
    let set_server = node
        .create_server::<SetCalibrationRequest, SetCalibrationResponse>(
            ServiceMapping::Enhanced,
            &ros_name(names.set_calibration)?,
            &ServiceTypeName::new(t.package, t.name),
            service_qos(),
            service_qos(),
        )
        .map_err(|e| format!("service {}: {e:?}", names.set_calibration))?;
    {
        let (settings, calibration, log) = (settings.clone(), calibration.clone(), log.clone());
        let name = names.set_calibration.to_string();
        std::thread::Builder::new()
            .name("set-calibration".into())
            .spawn(move || loop {
                match block_on(set_server.async_receive_request()) {
                    Ok((id, request)) => {
                        let allow = lock(&settings).allow_calibration_updates;
                        let response = lock(&calibration).set_calibration(&request, allow);
                        if response.success {
                            log.info(&format!("{name}: {}", response.message));
                        } else {
                            log.warn(&format!("{name}: refused: {}", response.message));
                        }
                        if let Err(e) = set_server.send_response(id, response) {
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
    }

    let t = services::GET_CALIBRATION;
    let get_server = node
        .create_server::<GetCalibrationRequest, GetCalibrationResponse>(
            ServiceMapping::Enhanced,
            &ros_name(names.get_calibration)?,
            &ServiceTypeName::new(t.package, t.name),
            service_qos(),
            service_qos(),
        )
        .map_err(|e| format!("service {}: {e:?}", names.get_calibration))?;
    {
        let (calibration, log) = (calibration.clone(), log.clone());
        let name = names.get_calibration.to_string();
        std::thread::Builder::new()
            .name("get-calibration".into())
            .spawn(move || loop {
                match block_on(get_server.async_receive_request()) {
                    Ok((id, request)) => {
                        let response = lock(&calibration).get_calibration(&request);
                        if let Err(e) = get_server.send_response(id, response) {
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
    }

    if !names.table_position.is_empty() {
        // Best effort keep-last: matches reliable and sensor-data publishers; only the newest
        // position matters.
        let qos = QosProfile::subscription_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 1 });
        let topic = node
            .create_topic(
                &ros_name(names.table_position)?,
                message_type(PointStamped::TYPE_NAME),
                &qos,
            )
            .map_err(|e| format!("topic {}: {e:?}", names.table_position))?;
        let subscription = node
            .create_subscription::<PointStamped>(&topic, Some(qos))
            .map_err(|e| format!("subscription {}: {e:?}", names.table_position))?;
        let (calibration, log) = (calibration.clone(), log.clone());
        let name = names.table_position.to_string();
        std::thread::Builder::new()
            .name("table-position".into())
            .spawn(move || loop {
                match block_on(subscription.async_take()) {
                    Ok((msg, _)) => {
                        let p = [msg.point.x, msg.point.y, msg.point.z];
                        if let Err(e) = lock(&calibration).set_topic_position(p, msg.header.stamp) {
                            log.warn(&format!("{name}: {e}"));
                        }
                    }
                    Err(e) => {
                        log.warn(&format!("{name}: cannot read a message: {e:?}"));
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
            })
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}
