//! `header.json` (and the stream header): the [`DatasetHeader`] fields plus `format` and
//! `record_layout`, parsed field by field so that every error names the field at fault.

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{Map, Value};

use super::layout::{RecordCodec, RecordLayout};
use super::{DatasetError, DatasetHeader, SensorInfo, Storage, FORMAT_NAME, FORMAT_VERSION, OLDEST_FORMAT_VERSION};

#[derive(Serialize)]
struct HeaderFileOut<'a> {
    format: &'static str,
    #[serde(flatten)]
    header: &'a DatasetHeader,
    record_layout: &'a RecordLayout,
}

/// The JSON text of a header file (pretty-printed, trailing newline).
pub(crate) fn header_to_json(codec: &RecordCodec) -> Result<String, serde_json::Error> {
    let out = HeaderFileOut {
        format: FORMAT_NAME,
        header: &codec.header,
        record_layout: &codec.layout,
    };
    let mut text = serde_json::to_string_pretty(&out)?;
    text.push('\n');
    Ok(text)
}

fn invalid(path: &str, field: &str, message: impl std::fmt::Display) -> DatasetError {
    DatasetError::Invalid {
        path: path.to_string(),
        message: format!("field `{field}`: {message}"),
    }
}

fn take<T: DeserializeOwned>(
    obj: &mut Map<String, Value>,
    key: &str,
    path: &str,
) -> Result<T, DatasetError> {
    let value = obj
        .remove(key)
        .ok_or_else(|| invalid(path, key, "missing"))?;
    serde_json::from_value(value).map_err(|e| invalid(path, key, e))
}

/// Parses and validates a header file's text; `path` names the file in errors. Checks, in order: JSON
/// syntax, `format`, `format_version` (before anything else, so another version gets a version error),
/// every header field, then that `record_layout` equals the layout the header implies.
pub(crate) fn header_from_json(text: &str, path: &str) -> Result<RecordCodec, DatasetError> {
    let value: Value = serde_json::from_str(text).map_err(|e| DatasetError::Invalid {
        path: path.to_string(),
        message: format!("not valid JSON: {e}"),
    })?;
    let Value::Object(mut obj) = value else {
        return Err(DatasetError::Invalid {
            path: path.to_string(),
            message: "expected a JSON object at the top level".to_string(),
        });
    };
    let format: String = take(&mut obj, "format", path)?;
    if format != FORMAT_NAME {
        return Err(invalid(
            path,
            "format",
            format!("`{format}` is not `{FORMAT_NAME}`"),
        ));
    }
    let format_version: u32 = take(&mut obj, "format_version", path)?;
    if !(OLDEST_FORMAT_VERSION..=FORMAT_VERSION).contains(&format_version) {
        return Err(invalid(
            path,
            "format_version",
            format!(
                "version {format_version} is not supported (this reader knows versions {OLDEST_FORMAT_VERSION}–{FORMAT_VERSION})"
            ),
        ));
    }
    let sensor_values: Vec<Value> = take(&mut obj, "sensors", path)?;
    let mut sensors = Vec::with_capacity(sensor_values.len());
    for (i, v) in sensor_values.into_iter().enumerate() {
        let sensor: SensorInfo =
            serde_json::from_value(v).map_err(|e| invalid(path, &format!("sensors[{i}]"), e))?;
        sensors.push(sensor);
    }
    let header = DatasetHeader {
        format_version,
        sensors,
        mounts: take(&mut obj, "mounts", path)?,
        ticks_per_revolution: take(&mut obj, "ticks_per_revolution", path)?,
        wheel_radius_m: take(&mut obj, "wheel_radius_m", path)?,
        track_m: take(&mut obj, "track_m", path)?,
        provenance: take(&mut obj, "provenance", path)?,
        storage: match obj.contains_key("storage") {
            true => take(&mut obj, "storage", path)?,
            false => Storage::FULL,
        },
    };
    let layout: RecordLayout = take(&mut obj, "record_layout", path)?;
    if let Some(unknown) = obj.keys().next() {
        return Err(invalid(
            path,
            unknown,
            format!("unknown field (not part of format version {format_version})"),
        ));
    }
    header
        .check()
        .map_err(|(field, message)| invalid(path, &field, message))?;
    let codec =
        RecordCodec::new(header).map_err(|(field, message)| invalid(path, &field, message))?;
    if layout != codec.layout {
        let detail = describe_layout_difference(&layout, &codec.layout);
        return Err(invalid(
            path,
            "record_layout",
            format!("does not match the sensors and mounts: {detail}"),
        ));
    }
    Ok(codec)
}

fn describe_layout_difference(found: &RecordLayout, expected: &RecordLayout) -> String {
    if found.byte_order != expected.byte_order {
        return format!(
            "byte_order `{}`, expected `{}`",
            found.byte_order, expected.byte_order
        );
    }
    for (i, (f, e)) in found.fields.iter().zip(&expected.fields).enumerate() {
        if f != e {
            return format!(
                "fields[{i}] is {} {} {:?} at byte {}, expected {} {} {:?} at byte {}",
                f.name, f.dtype, f.shape, f.offset, e.name, e.dtype, e.shape, e.offset
            );
        }
    }
    if found.fields.len() != expected.fields.len() {
        return format!(
            "{} fields, expected {}",
            found.fields.len(),
            expected.fields.len()
        );
    }
    format!(
        "record_bytes {}, expected {}",
        found.record_bytes, expected.record_bytes
    )
}
