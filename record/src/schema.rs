//! JSON Schemas of the wire messages, generated from the wire description
//! (`wire.json`, itself checked against the code by
//! `shared-types/tests/wire_contract.rs`), so a foreign reader of a
//! recording validates every message without anything of ours.
//!
//! The schemas describe the messages as `serde_json` writes them: structs
//! as objects with every named field, fixed arrays as arrays of their
//! length, bounded lists as arrays up to their capacity, enum tags as the
//! integers the wire carries.

use serde_json::{Map, Value, json};
use std::collections::BTreeMap;

/// The wire description this build speaks (the file at the repository root).
pub const WIRE_JSON: &str = include_str!("../../wire.json");

/// The JSON Schema dialect the schemas declare.
pub const DIALECT: &str = "https://json-schema.org/draft/2020-12/schema";

/// Why a schema could not be made: the description is not what this
/// module expects (a newer `wire.json` with a kind it does not know).
#[derive(Debug, thiserror::Error)]
pub enum SchemaError {
    /// `wire.json` is not JSON.
    #[error("wire.json does not parse: {0}")]
    Parse(#[from] serde_json::Error),
    /// A part of the description is missing or of another shape.
    #[error("wire.json: {0}")]
    Shape(String),
}

/// Every message's schema, by message name (`SensorFrame`).
#[derive(Clone, Debug)]
pub struct WireSchemas {
    messages: BTreeMap<String, Value>,
}

impl WireSchemas {
    /// Builds the schemas from the description compiled into this build.
    pub fn of_this_build() -> Result<WireSchemas, SchemaError> {
        WireSchemas::from_description(WIRE_JSON)
    }

    /// Builds the schemas from a wire description.
    pub fn from_description(text: &str) -> Result<WireSchemas, SchemaError> {
        let wire: Value = serde_json::from_str(text)?;
        let list = |key: &str| -> Result<&Vec<Value>, SchemaError> {
            wire.get(key)
                .and_then(Value::as_array)
                .ok_or_else(|| SchemaError::Shape(format!("no `{key}` list")))
        };
        let mut enums = BTreeMap::new();
        for e in list("enums")? {
            let name = str_at(e, "name")?;
            let tags: Vec<Value> = e
                .get("tags")
                .and_then(Value::as_array)
                .ok_or_else(|| SchemaError::Shape(format!("enum {name} has no tags")))?
                .iter()
                .filter_map(|t| t.get("tag").cloned())
                .collect();
            enums.insert(name.to_string(), tags);
        }
        let mut defs = Map::new();
        for s in list("structs")? {
            defs.insert(str_at(s, "name")?.to_string(), object_schema(s, &enums)?);
        }
        let mut messages = BTreeMap::new();
        for m in list("messages")? {
            let name = str_at(m, "name")?;
            let mut schema = object_schema(m, &enums)?;
            if let Value::Object(o) = &mut schema {
                o.insert("$schema".into(), json!(DIALECT));
                o.insert("title".into(), json!(name));
                if let Some(t) = m.get("type_name").and_then(Value::as_str) {
                    o.insert("$comment".into(), json!(format!("iceoryx2 type {t}")));
                }
                // only the structs this message uses, so each schema stands alone
                let mut used = Map::new();
                collect_refs(&Value::Object(o.clone()), &defs, &mut used);
                if !used.is_empty() {
                    o.insert("$defs".into(), Value::Object(used));
                }
            }
            messages.insert(name.to_string(), schema);
        }
        Ok(WireSchemas { messages })
    }

    /// The schema of one message, if the wire has it.
    pub fn message(&self, name: &str) -> Option<&Value> {
        self.messages.get(name)
    }

    /// Every message name with a schema.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.messages.keys().map(String::as_str)
    }
}

fn str_at<'a>(v: &'a Value, key: &str) -> Result<&'a str, SchemaError> {
    v.get(key)
        .and_then(Value::as_str)
        .ok_or_else(|| SchemaError::Shape(format!("an entry without `{key}`: {v}")))
}

fn object_schema(s: &Value, enums: &BTreeMap<String, Vec<Value>>) -> Result<Value, SchemaError> {
    let name = str_at(s, "name")?;
    let fields = s
        .get("fields")
        .and_then(Value::as_array)
        .ok_or_else(|| SchemaError::Shape(format!("{name} has no fields")))?;
    let mut props = Map::new();
    let mut required = Vec::new();
    for f in fields {
        let ty = f
            .get("type")
            .ok_or_else(|| SchemaError::Shape(format!("{name}: a field without a type")))?;
        if ty.get("kind").and_then(Value::as_str) == Some("padding") {
            continue; // unnamed padding is not a field serde writes
        }
        let field = str_at(f, "name")?;
        let mut schema = type_schema(ty, enums).map_err(|e| match e {
            SchemaError::Shape(m) => SchemaError::Shape(format!("{name}.{field}: {m}")),
            other => other,
        })?;
        if let (Value::Object(o), Some(doc)) = (&mut schema, f.get("doc").and_then(Value::as_str)) {
            o.insert("description".into(), json!(doc));
        }
        props.insert(field.to_string(), schema);
        required.push(json!(field));
    }
    Ok(json!({
        "type": "object",
        "properties": props,
        "required": required,
        "additionalProperties": false,
    }))
}

fn scalar(name: &str) -> Result<Value, SchemaError> {
    Ok(match name {
        "u8" => json!({"type": "integer", "minimum": 0, "maximum": u8::MAX}),
        "u16" => json!({"type": "integer", "minimum": 0, "maximum": u16::MAX}),
        "u32" => json!({"type": "integer", "minimum": 0, "maximum": u32::MAX}),
        "u64" => json!({"type": "integer", "minimum": 0, "maximum": u64::MAX}),
        // NaN and infinities never pass the wire's validation, and JSON has
        // no spelling for them: a number is always finite here
        "f32" | "f64" => json!({"type": "number"}),
        other => return Err(SchemaError::Shape(format!("unknown scalar `{other}`"))),
    })
}

fn element(ty: &Value) -> Result<Value, SchemaError> {
    let e = str_at(ty, "element")?;
    scalar(e).or_else(|_| Ok(json!({"$ref": format!("#/$defs/{e}")})))
}

fn type_schema(ty: &Value, enums: &BTreeMap<String, Vec<Value>>) -> Result<Value, SchemaError> {
    let count = |key: &str| {
        ty.get(key)
            .and_then(Value::as_u64)
            .ok_or_else(|| SchemaError::Shape(format!("no `{key}`")))
    };
    match str_at(ty, "kind")? {
        "scalar" => {
            let base = scalar(str_at(ty, "type")?)?;
            match ty.get("enum").and_then(Value::as_str) {
                Some(e) => {
                    let tags = enums
                        .get(e)
                        .ok_or_else(|| SchemaError::Shape(format!("unknown enum `{e}`")))?;
                    Ok(json!({"enum": tags, "$comment": format!("{e} tag")}))
                }
                None => Ok(base),
            }
        }
        "struct" => Ok(json!({"$ref": format!("#/$defs/{}", str_at(ty, "type")?)})),
        "array" => {
            let n = count("length")?;
            Ok(json!({"type": "array", "items": element(ty)?, "minItems": n, "maxItems": n}))
        }
        "static_vec" => {
            let n = count("capacity")?;
            Ok(json!({"type": "array", "items": element(ty)?, "maxItems": n}))
        }
        other => Err(SchemaError::Shape(format!("unknown kind `{other}`"))),
    }
}

/// Copies into `used` every struct `schema` refers to, transitively.
fn collect_refs(schema: &Value, defs: &Map<String, Value>, used: &mut Map<String, Value>) {
    match schema {
        Value::Object(o) => {
            if let Some(r) = o.get("$ref").and_then(Value::as_str) {
                let name = r.trim_start_matches("#/$defs/");
                if !used.contains_key(name)
                    && let Some(def) = defs.get(name)
                {
                    used.insert(name.to_string(), def.clone());
                    collect_refs(def, defs, used);
                }
            }
            for v in o.values() {
                collect_refs(v, defs, used);
            }
        }
        Value::Array(a) => a.iter().for_each(|v| collect_refs(v, defs, used)),
        _ => {}
    }
}

/// Checks `value` against a schema of the subset this module writes
/// (objects, arrays, integer ranges, enums, local `$ref`s): `inspect` and
/// the tests use it; the CI's Python test checks with a full validator.
/// Returns the path of the first mismatch.
pub fn check(schema: &Value, value: &Value) -> Result<(), String> {
    check_at(schema, schema, value, "$")
}

fn check_at(root: &Value, schema: &Value, value: &Value, path: &str) -> Result<(), String> {
    let fail = |why: &str| Err(format!("{path}: {why}"));
    if let Some(r) = schema.get("$ref").and_then(Value::as_str) {
        let name = r.trim_start_matches("#/$defs/");
        let Some(def) = root.get("$defs").and_then(|d| d.get(name)) else {
            return fail(&format!("unresolved {r}"));
        };
        return check_at(root, def, value, path);
    }
    if let Some(tags) = schema.get("enum").and_then(Value::as_array)
        && !tags.contains(value)
    {
        return fail(&format!(
            "{value} is not one of {}",
            Value::Array(tags.clone())
        ));
    }
    match schema.get("type").and_then(Value::as_str) {
        Some("object") => {
            let Some(obj) = value.as_object() else {
                return fail("not an object");
            };
            let props = schema.get("properties").and_then(Value::as_object);
            for key in schema
                .get("required")
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
                .filter_map(Value::as_str)
            {
                if !obj.contains_key(key) {
                    return fail(&format!("missing `{key}`"));
                }
            }
            let closed = schema.get("additionalProperties") == Some(&Value::Bool(false));
            for (k, v) in obj {
                match props.and_then(|p| p.get(k)) {
                    Some(s) => check_at(root, s, v, &format!("{path}.{k}"))?,
                    None if closed => return fail(&format!("unexpected `{k}`")),
                    None => {}
                }
            }
        }
        Some("array") => {
            let Some(items) = value.as_array() else {
                return fail("not an array");
            };
            let len = items.len() as u64;
            if schema
                .get("minItems")
                .and_then(Value::as_u64)
                .is_some_and(|m| len < m)
                || schema
                    .get("maxItems")
                    .and_then(Value::as_u64)
                    .is_some_and(|m| len > m)
            {
                return fail(&format!("{len} items out of bounds"));
            }
            if let Some(s) = schema.get("items") {
                for (i, v) in items.iter().enumerate() {
                    check_at(root, s, v, &format!("{path}[{i}]"))?;
                }
            }
        }
        Some("integer") => {
            let Some(n) = value.as_u64() else {
                return fail(&format!("{value} is not a non-negative integer"));
            };
            let max = schema
                .get("maximum")
                .and_then(Value::as_u64)
                .unwrap_or(u64::MAX);
            if n > max {
                return fail(&format!("{n} above {max}"));
            }
        }
        Some("number") if !value.is_number() => return fail(&format!("{value} is not a number")),
        _ => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_has_a_schema_with_its_structs() {
        let s = WireSchemas::of_this_build().expect("schemas");
        for name in [
            "SensorFrame",
            "MotorCommand",
            "AgentReport",
            "ActionCommand",
            "EpisodeStatus",
            "TaskBrief",
            "OperatorStop",
        ] {
            let m = s.message(name).unwrap_or_else(|| panic!("{name}"));
            assert_eq!(m["$schema"], DIALECT);
            assert!(
                m["$defs"].get("Header").is_some(),
                "{name} refers to Header"
            );
        }
    }

    #[test]
    fn the_checker_finds_what_is_wrong() {
        let s = WireSchemas::of_this_build().expect("schemas");
        let schema = s.message("MotorCommand").expect("motor");
        let good = serde_json::to_value(shared_types::MotorCommand::default()).expect("json");
        check(schema, &good).expect("a default command fits");
        let mut extra = good.clone();
        extra["surprise"] = json!(1);
        assert!(check(schema, &extra).unwrap_err().contains("surprise"));
        let mut big = good.clone();
        big["robot"] = json!(300);
        assert!(check(schema, &big).unwrap_err().contains("robot"));
        let mut tag = good;
        tag["mode"] = json!(9);
        assert!(check(schema, &tag).unwrap_err().contains("mode"));
    }

    #[test]
    fn an_unknown_kind_is_named() {
        let text = r#"{"enums": [], "structs": [], "messages": [
            {"name": "M", "fields": [{"name": "f", "type": {"kind": "union"}}]}]}"#;
        let e = WireSchemas::from_description(text).unwrap_err().to_string();
        assert!(e.contains("M.f") && e.contains("union"), "{e}");
    }
}
