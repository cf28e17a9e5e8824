//! `schemas/pipeline.schema.json` is fresh, and the shipped pipelines and
//! the test pipeline validate against it (the workspace's JSON Schema
//! validator, `lfd-testkit`, draft 2020-12). Regenerate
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
fn validate(schema: &Value, value: &Value, errors: &mut Vec<String>) {
    errors.extend(lfd_testkit::errors(schema, value));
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
        validate(&schema, &as_json(&text), &mut errors);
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
        validate(&schema, &as_json(&bad), &mut errors);
        assert!(!errors.is_empty(), "validator accepted:\n{bad}");
        assert!(Pipeline::parse(std::path::Path::new("bad.toml"), &bad).is_err());
    }
}
