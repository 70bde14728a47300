//! Configuration objects cross the boundary as JSON text: the Rust structs' serde form (the
//! same keys as the TOML files), so the Python dataclass-like wrappers in `kvs/_config.py` stay
//! in step with the Rust fields without a hand-written mirror.

use kvs_core::kvs::KvsGains;
use kvs_core::optimal::OptimalConfig;
use kvs_core::qp::QpConfig;
use kvs_core::rdc::RdcConfig;
use kvs_core::vsdc::VsdcConfig;
use kvs_core::ControllerConfig;
use pyo3::prelude::*;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::errors::{kvs_err, Kind};

/// The configuration kinds the bindings know.
pub(crate) const KINDS: &[&str] = &["controller", "vsdc", "rdc", "optimal", "qp", "gains"];

fn unknown(kind: &str) -> PyErr {
    kvs_err(
        Kind::Config,
        format!("unknown configuration kind {kind:?}; one of {KINDS:?}"),
    )
}

fn to_json<T: Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| kvs_err(Kind::Config, e.to_string()))
}

/// Parses `json`; the error names the key (`gains.position[1]: invalid type ...`), without the
/// JSON text's line and column (the text is internal: the caller gave a dict).
fn from_json<T: DeserializeOwned>(kind: &str, json: &str) -> PyResult<T> {
    let mut de = serde_json::Deserializer::from_str(json);
    serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let mut msg = inner.to_string();
        if let Some(i) = msg.find(" at line ") {
            msg.truncate(i);
        }
        let msg = if path == "." || path.is_empty() {
            format!("{kind} config: {msg}")
        } else {
            format!("{kind} config: {path}: {msg}")
        };
        kvs_err(Kind::Config, msg)
    })
}

fn checked<T, E: core::fmt::Display>(
    kind: &str,
    v: T,
    check: impl Fn(&T) -> Result<(), E>,
) -> PyResult<T> {
    check(&v).map_err(|e| {
        let msg = e.to_string();
        if msg.contains("config") {
            kvs_err(Kind::Config, msg)
        } else {
            kvs_err(Kind::Config, format!("{kind} config: {msg}"))
        }
    })?;
    Ok(v)
}

/// Parses and validates a controller configuration.
pub(crate) fn controller(json: &str) -> PyResult<ControllerConfig> {
    checked(
        "controller",
        from_json("controller", json)?,
        |c: &ControllerConfig| c.validate(),
    )
}

/// Parses and validates a VSDC configuration.
pub(crate) fn vsdc(json: &str) -> PyResult<VsdcConfig> {
    checked("vsdc", from_json("vsdc", json)?, |c: &VsdcConfig| {
        c.validate()
    })
}

/// Parses and validates an RDC configuration.
pub(crate) fn rdc(json: &str) -> PyResult<RdcConfig> {
    checked("rdc", from_json("rdc", json)?, |c: &RdcConfig| c.validate())
}

/// Parses and validates an optimal-law configuration.
pub(crate) fn optimal(json: &str) -> PyResult<OptimalConfig> {
    checked(
        "optimal",
        from_json("optimal", json)?,
        |c: &OptimalConfig| c.validate(),
    )
}

/// Parses and validates a QP configuration.
pub(crate) fn qp(json: &str) -> PyResult<QpConfig> {
    checked("qp", from_json("qp", json)?, |c: &QpConfig| c.validate())
}

/// Parses and validates KVS gains.
pub(crate) fn gains(json: &str) -> PyResult<KvsGains> {
    checked("gains", from_json("gains", json)?, |c: &KvsGains| {
        c.validate()
    })
}

/// The default configuration of `kind`, as JSON.
#[pyfunction]
pub(crate) fn config_default(kind: &str) -> PyResult<String> {
    match kind {
        "controller" => to_json(&ControllerConfig::default()),
        "vsdc" => to_json(&VsdcConfig::default()),
        "rdc" => to_json(&RdcConfig::default()),
        "optimal" => to_json(&OptimalConfig::default()),
        "qp" => to_json(&QpConfig::default()),
        "gains" => to_json(&KvsGains::default()),
        _ => Err(unknown(kind)),
    }
}

/// Parses, fills missing keys with defaults, validates, and returns the full JSON. Raises
/// `kvs.ConfigError` naming the field.
#[pyfunction]
pub(crate) fn config_normalize(kind: &str, json: &str) -> PyResult<String> {
    match kind {
        "controller" => to_json(&controller(json)?),
        "vsdc" => to_json(&vsdc(json)?),
        "rdc" => to_json(&rdc(json)?),
        "optimal" => to_json(&optimal(json)?),
        "qp" => to_json(&qp(json)?),
        "gains" => to_json(&gains(json)?),
        _ => Err(unknown(kind)),
    }
}

/// The controller configuration as TOML (the format `kvs-controller` and
/// `ControllerConfig::from_toml` read).
#[pyfunction]
pub(crate) fn config_to_toml(json: &str) -> PyResult<String> {
    Ok(controller(json)?.to_toml())
}

/// A controller configuration from TOML text, as JSON.
#[pyfunction]
pub(crate) fn config_from_toml(text: &str) -> PyResult<String> {
    let c = ControllerConfig::from_toml(text).map_err(|e| kvs_err(Kind::Config, e.to_string()))?;
    to_json(&c)
}

/// The controller configurations of the paper's studies, as JSON.
#[pyfunction]
pub(crate) fn config_preset(name: &str) -> PyResult<String> {
    use kvs_sim::paper;
    // The robustness suite's laws by name: the presets its sweep runs.
    if let Some(law) = kvs_sim::suite::Law::from_name(name) {
        let c = law
            .config()
            .map_err(|e| kvs_err(Kind::Config, format!("preset {name:?}: {e}")))?;
        return to_json(&c);
    }
    let c = match name {
        "fig6" => paper::fig6_config(),
        "fig7_equal" => paper::fig7_configs()[0].1,
        "fig7_reduced" => paper::fig7_configs()[1].1,
        "fig8" => paper::fig8_config(),
        "fig10" => paper::fig10_config(),
        "fig10_jacobian" => paper::fig10_jacobian_config(),
        "fig12" => paper::fig12_config(),
        "fig12_frozen" => paper::fig12_frozen_config(),
        "fig12_baseline" => paper::fig12_tailored_baseline_config(),
        _ => {
            return Err(kvs_err(
                Kind::Config,
                format!(
                    "unknown preset {name:?}; one of [\"tailored\", \"optimal\", \"jacobian\", \"fig6\", \"fig7_equal\", \"fig7_reduced\", \"fig8\", \"fig10\", \"fig10_jacobian\", \"fig12\", \"fig12_frozen\", \"fig12_baseline\"]"
                ),
            ))
        }
    };
    to_json(&c)
}
