//! The committed JSON Schemas are fresh, and every shipped or example file
//! validates against them (with a small validator for the keywords the
//! schemas use; an unknown keyword fails the test rather than passing
//! silently). Regenerate with `LFD_UPDATE_SCHEMAS=1 cargo test -p lfd-feedback --test schema`.

use std::path::PathBuf;

use lfd_feedback::schema::{
    ANNOTATION_SCHEMA_PATH, OPERATORS_SCHEMA_PATH, annotation_schema, operators_schema, schema_text,
};
use lfd_feedback::{AnnotationFile, SHIPPED_OPERATOR_SETS};
use serde_json::Value;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn committed_schemas_are_fresh() {
    for (path, schema) in [
        (ANNOTATION_SCHEMA_PATH, annotation_schema()),
        (OPERATORS_SCHEMA_PATH, operators_schema()),
    ] {
        let file = repo_root().join(path);
        let want = schema_text(&schema);
        if std::env::var_os("LFD_UPDATE_SCHEMAS").is_some() {
            let tmp = file.with_extension("json.tmp");
            std::fs::write(&tmp, &want).expect("write temp");
            std::fs::rename(&tmp, &file).expect("rename into place");
        }
        let got = std::fs::read_to_string(&file).unwrap_or_default();
        assert!(
            got == want,
            "{path} is stale; regenerate with LFD_UPDATE_SCHEMAS=1 cargo test -p lfd-feedback --test schema"
        );
    }
}

fn pattern_matches(pattern: &str, s: &str) -> bool {
    match pattern {
        "^[0-9a-fA-F]{64}$" => s.len() == 64 && s.bytes().all(|b| b.is_ascii_hexdigit()),
        "^[a-z0-9_-]+$" => {
            !s.is_empty()
                && s.bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
        }
        other => panic!("validator does not know pattern {other}"),
    }
}

fn type_ok(t: &str, v: &Value) -> bool {
    match t {
        "object" => v.is_object(),
        "array" => v.is_array(),
        "string" => v.is_string(),
        "boolean" => v.is_boolean(),
        "integer" => v.is_i64() || v.is_u64(),
        "number" => v.is_number(),
        other => panic!("validator does not know type {other}"),
    }
}

/// Errors of `v` against `schema` (a sub-schema of `root`), with paths.
fn validate(root: &Value, schema: &Value, v: &Value, path: &str, errs: &mut Vec<String>) {
    let Some(obj) = schema.as_object() else {
        panic!("schema at {path} is not an object")
    };
    for (key, s) in obj {
        let mut fail = |msg: String| errs.push(format!("{path}: {msg}"));
        match key.as_str() {
            "$schema" | "$id" | "title" | "description" | "default" | "$defs" => {}
            "$ref" => {
                let name = s
                    .as_str()
                    .and_then(|r| r.strip_prefix("#/$defs/"))
                    .expect("local $ref");
                validate(root, &root["$defs"][name], v, path, errs);
            }
            "type" => {
                if !type_ok(s.as_str().expect("type name"), v) {
                    fail(format!("expected {s}, found {v}"));
                }
            }
            "const" => {
                if v != s {
                    fail(format!("expected {s}, found {v}"));
                }
            }
            "enum" => {
                if !s.as_array().expect("enum list").contains(v) {
                    fail(format!("{v} not in {s}"));
                }
            }
            "minimum" => {
                if v.as_f64().is_some_and(|x| x < s.as_f64().expect("number")) {
                    fail(format!("{v} < {s}"));
                }
            }
            "maximum" => {
                if v.as_f64().is_some_and(|x| x > s.as_f64().expect("number")) {
                    fail(format!("{v} > {s}"));
                }
            }
            "minLength" => {
                if v.as_str()
                    .is_some_and(|x| (x.chars().count() as u64) < s.as_u64().expect("n"))
                {
                    fail(format!("{v} too short"));
                }
            }
            "pattern" => {
                if v.as_str()
                    .is_some_and(|x| !pattern_matches(s.as_str().expect("pattern"), x))
                {
                    fail(format!("{v} does not match {s}"));
                }
            }
            "minItems" | "maxItems" => {
                if let Some(a) = v.as_array() {
                    let n = s.as_u64().expect("count") as usize;
                    if (key == "minItems" && a.len() < n) || (key == "maxItems" && a.len() > n) {
                        fail(format!("{} items, {key} {n}", a.len()));
                    }
                }
            }
            "items" => {
                if let Some(a) = v.as_array() {
                    for (i, x) in a.iter().enumerate() {
                        validate(root, s, x, &format!("{path}[{i}]"), errs);
                    }
                }
            }
            "required" => {
                if let Some(o) = v.as_object() {
                    for r in s.as_array().expect("list") {
                        if !o.contains_key(r.as_str().expect("name")) {
                            fail(format!("missing {r}"));
                        }
                    }
                }
            }
            "properties" => {
                if let Some(o) = v.as_object() {
                    for (k, sub) in s.as_object().expect("map") {
                        if let Some(x) = o.get(k) {
                            validate(root, sub, x, &format!("{path}.{k}"), errs);
                        }
                    }
                }
            }
            "additionalProperties" => {
                assert_eq!(s, &Value::Bool(false), "only `false` is supported");
                if let Some(o) = v.as_object() {
                    let known = obj.get("properties").and_then(Value::as_object);
                    for k in o.keys() {
                        if !known.is_some_and(|p| p.contains_key(k)) {
                            fail(format!("unknown property {k}"));
                        }
                    }
                }
            }
            "dependentRequired" => {
                if let Some(o) = v.as_object() {
                    for (k, needs) in s.as_object().expect("map") {
                        if o.contains_key(k) {
                            for n in needs.as_array().expect("list") {
                                if !o.contains_key(n.as_str().expect("name")) {
                                    fail(format!("{k} needs {n}"));
                                }
                            }
                        }
                    }
                }
            }
            "allOf" | "anyOf" | "oneOf" | "not" => {
                let subs: Vec<&Value> = match s {
                    Value::Array(a) => a.iter().collect(),
                    one => vec![one],
                };
                let passing = subs
                    .iter()
                    .filter(|sub| {
                        let mut e = Vec::new();
                        validate(root, sub, v, path, &mut e);
                        e.is_empty()
                    })
                    .count();
                let ok = match key.as_str() {
                    "allOf" => passing == subs.len(),
                    "anyOf" => passing >= 1,
                    "oneOf" => passing == 1,
                    _ => passing == 0,
                };
                if !ok {
                    fail(format!(
                        "{key}: {passing} of {} sub-schemas hold",
                        subs.len()
                    ));
                }
            }
            other => panic!("validator does not know keyword {other}"),
        }
    }
}

fn errors(schema: &Value, toml_text: &str) -> Vec<String> {
    let doc: toml::Value = toml::from_str(toml_text).expect("TOML");
    let json = serde_json::to_value(&doc).expect("TOML maps to JSON");
    let mut errs = Vec::new();
    validate(schema, schema, &json, "$", &mut errs);
    errs
}

fn example_annotations() -> Vec<(String, String)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/annotations");
    let mut out: Vec<(String, String)> = std::fs::read_dir(&dir)
        .expect("examples dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| {
            let text = std::fs::read_to_string(&p).expect("utf-8");
            (p.display().to_string(), text)
        })
        .collect();
    out.sort();
    assert!(out.len() >= 2, "found the examples");
    out
}

#[test]
fn every_example_and_canonical_annotation_validates() {
    let schema = annotation_schema();
    for (name, text) in example_annotations() {
        assert_eq!(errors(&schema, &text), Vec::<String>::new(), "{name}");
        let parsed = AnnotationFile::parse(&name, &text).expect("example parses");
        let canonical = parsed.annotation().to_toml();
        assert_eq!(
            errors(&schema, &canonical),
            Vec::<String>::new(),
            "canonical {name}"
        );
    }
}

#[test]
fn every_shipped_operator_set_validates() {
    let schema = operators_schema();
    for s in SHIPPED_OPERATOR_SETS {
        assert_eq!(errors(&schema, s.text), Vec::<String>::new(), "{}", s.path);
    }
}

#[test]
fn the_schemas_refuse_what_the_parsers_refuse() {
    let schema = annotation_schema();
    let head = "version = 1\nteacher = \"t\"\n[execution]\nlog_sha256 = \"27ba4c110e28d18d46d93ef74bbb0fc332cf5ad1f993033bcfbc726573b8eabe\"\nepisode = 0\n";
    let bad_items = [
        "[[item]]\nsteps = [1, 2]\n",
        "[[item]]\nsteps = [1, 2]\ncredit = true\ncritique = true\n",
        "[[item]]\ncredit = true\n",
        "[[item]]\nsteps = [1, 2]\ntime_s = [0.0, 1.0]\ncredit = true\n",
        "[[item]]\nsteps = [1]\ncredit = true\n",
        "[[item]]\nsteps = [1, 2]\ncredit = false\n",
        "[[item]]\nsteps = [1, 2]\ncritique = true\nparam = \"inc\"\n",
        "[[item]]\nsteps = [1, 2]\ncredit = true\ncolour = \"red\"\n",
    ];
    for body in bad_items {
        let text = format!("{head}{body}");
        assert!(
            !errors(&schema, &text).is_empty(),
            "schema accepts:\n{text}"
        );
        assert!(
            AnnotationFile::parse("x.toml", &text).is_err(),
            "parser accepts:\n{text}"
        );
    }
    assert!(!errors(&schema, "version = 1\nteacher = \"t\"\n").is_empty());
    let ops = operators_schema();
    for text in [
        "version = 1\nname = \"a.b\"\n",
        "version = 1\nname = \"t\"\n[[operator]]\nname = \"x\"\n",
        "version = 1\nname = \"t\"\n[[operator]]\nname = \"x\"\nobservation = \"reset_goal\"\nchildren = [{ operator = \"zero.v\" }]\n",
        "version = 1\nname = \"t\"\n[[operator]]\nname = \"x\"\nchildren = [{ operator = \"zero.v\", percent = [0, 101] }]\n",
    ] {
        assert!(!errors(&ops, text).is_empty(), "schema accepts:\n{text}");
    }
}
