//! `schemas/pipeline.schema.json` is fresh, and the shipped pipelines and
//! the test pipeline validate against it (with a small validator for the
//! keywords the schema uses; an unknown keyword fails the test). Regenerate
//! with `LFD_UPDATE_SCHEMAS=1 cargo test -p lfd-pipeline --test schema`.

use std::path::PathBuf;

use lfd_pipeline::pipeline::Pipeline;
use lfd_pipeline::pipeline::schema::{PIPELINE_SCHEMA_PATH, schema_text};
use serde_json::Value;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn committed_schema_is_fresh() {
    let file = repo_root().join(PIPELINE_SCHEMA_PATH);
    let want = schema_text();
    if std::env::var_os("LFD_UPDATE_SCHEMAS").is_some() {
        let tmp = file.with_extension("json.tmp");
        std::fs::write(&tmp, &want).expect("write temp");
        std::fs::rename(&tmp, &file).expect("rename into place");
    }
    let got = std::fs::read_to_string(&file).unwrap_or_default();
    assert!(
        got == want,
        "{PIPELINE_SCHEMA_PATH} is stale; regenerate with LFD_UPDATE_SCHEMAS=1 cargo test -p lfd-pipeline --test schema"
    );
}

/// Errors of `value` against `schema`, as `path: reason` strings.
fn validate(schema: &Value, value: &Value, path: &str, errors: &mut Vec<String>) {
    let Some(obj) = schema.as_object() else {
        panic!("schema at {path} is not an object");
    };
    for key in obj.keys() {
        assert!(
            [
                "$schema",
                "$id",
                "title",
                "description",
                "type",
                "properties",
                "required",
                "additionalProperties",
                "items",
                "minItems",
                "maxItems",
                "enum",
                "const",
                "oneOf",
                "minimum",
                "pattern",
            ]
            .contains(&key.as_str()),
            "validator does not know keyword {key}"
        );
    }
    if let Some(t) = obj.get("type").and_then(Value::as_str) {
        let ok = match t {
            "object" => value.is_object(),
            "array" => value.is_array(),
            "string" => value.is_string(),
            "boolean" => value.is_boolean(),
            "integer" => value.is_i64() || value.is_u64(),
            "number" => value.is_number(),
            other => panic!("unknown type {other}"),
        };
        if !ok {
            errors.push(format!("{path}: not a {t}"));
            return;
        }
    }
    if let Some(c) = obj.get("const")
        && c != value
    {
        errors.push(format!("{path}: must be {c}"));
    }
    if let Some(e) = obj.get("enum").and_then(Value::as_array)
        && !e.contains(value)
    {
        errors.push(format!("{path}: {value} not in {e:?}"));
    }
    if let (Some(m), Some(v)) = (obj.get("minimum").and_then(Value::as_f64), value.as_f64())
        && v < m
    {
        errors.push(format!("{path}: below {m}"));
    }
    if let (Some("^[A-Za-z0-9_-]+$"), Some(s)) =
        (obj.get("pattern").and_then(Value::as_str), value.as_str())
        && (s.is_empty()
            || !s
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_'))
    {
        errors.push(format!("{path}: `{s}` does not match the pattern"));
    } else if let Some(p) = obj.get("pattern").and_then(Value::as_str) {
        assert_eq!(p, "^[A-Za-z0-9_-]+$", "validator does not know pattern {p}");
    }
    if let Some(arr) = value.as_array() {
        if let Some(n) = obj.get("minItems").and_then(Value::as_u64)
            && (arr.len() as u64) < n
        {
            errors.push(format!("{path}: fewer than {n} items"));
        }
        if let Some(n) = obj.get("maxItems").and_then(Value::as_u64)
            && (arr.len() as u64) > n
        {
            errors.push(format!("{path}: more than {n} items"));
        }
        if let Some(items) = obj.get("items") {
            for (i, v) in arr.iter().enumerate() {
                validate(items, v, &format!("{path}[{i}]"), errors);
            }
        }
    }
    if let Some(map) = value.as_object() {
        let props = obj.get("properties").and_then(Value::as_object);
        for r in obj
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            if let Some(r) = r.as_str()
                && !map.contains_key(r)
            {
                errors.push(format!("{path}: missing `{r}`"));
            }
        }
        for (k, v) in map {
            match props.and_then(|p| p.get(k)) {
                Some(s) => validate(s, v, &format!("{path}.{k}"), errors),
                None => match obj.get("additionalProperties") {
                    Some(Value::Bool(false)) => errors.push(format!("{path}: unknown key `{k}`")),
                    Some(s @ Value::Object(_)) => validate(s, v, &format!("{path}.{k}"), errors),
                    _ => {}
                },
            }
        }
    }
    if let Some(alts) = obj.get("oneOf").and_then(Value::as_array) {
        let passing = alts
            .iter()
            .filter(|a| {
                let mut e = Vec::new();
                validate(a, value, path, &mut e);
                e.is_empty()
            })
            .count();
        if passing != 1 {
            errors.push(format!(
                "{path}: matches {passing} of the oneOf alternatives"
            ));
        }
    }
}

fn as_json(text: &str) -> Value {
    let v: toml::Value = toml::from_str(text).expect("TOML");
    serde_json::to_value(v).expect("JSON")
}

#[test]
fn shipped_pipelines_validate_and_parse() {
    let schema: Value = serde_json::from_str(&schema_text()).expect("schema JSON");
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo_root().join("pipelines"))
        .expect("pipelines/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.push(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny.toml"));
    assert!(files.len() >= 2);
    for f in files {
        let text = std::fs::read_to_string(&f).expect("read");
        let mut errors = Vec::new();
        validate(&schema, &as_json(&text), "$", &mut errors);
        assert!(errors.is_empty(), "{}: {errors:#?}", f.display());
        Pipeline::parse(&f, &text).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn the_validator_catches_what_the_parser_refuses() {
    let schema: Value = serde_json::from_str(&schema_text()).expect("schema JSON");
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny.toml"),
    )
    .expect("read");
    for bad in [
        text.replace("kind = \"convert\"", "kind = \"konvert\""),
        text.replace("seed = 1\n", "seed = 1\nsede = 2\n"),
        text.replace("improvement = \"feedback\"", "improvement = \"advice\""),
        text.replace("name = \"demos\"", "name = \"de mos\""),
    ] {
        let mut errors = Vec::new();
        validate(&schema, &as_json(&bad), "$", &mut errors);
        assert!(!errors.is_empty(), "validator accepted:\n{bad}");
        assert!(Pipeline::parse(std::path::Path::new("bad.toml"), &bad).is_err());
    }
}
