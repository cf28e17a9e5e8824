//! The committed JSON Schemas are fresh, and every shipped or example file
//! validates against them (the workspace's JSON Schema validator,
//! `lfd-testkit`, draft 2020-12). Regenerate with `LFD_UPDATE_SCHEMAS=1 cargo test -p lfd-feedback --test schema`.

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

fn errors(schema: &Value, toml_text: &str) -> Vec<String> {
    let doc: toml::Value = toml::from_str(toml_text).expect("TOML");
    let json = serde_json::to_value(&doc).expect("TOML maps to JSON");
    lfd_testkit::errors(schema, &json)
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
    let spec = lfd_task::Task::action_spec(&lfd_task::Positioning::new());
    let c = "constraint = \"eta\"\n";
    for text in [
        format!("version = 1\nname = \"a.b\"\n{c}"),
        format!("version = 1\nname = \"t\"\n{c}[[operator]]\nname = \"x\"\n"),
        format!(
            "version = 1\nname = \"t\"\n{c}[[operator]]\nname = \"x\"\nobservation = \"reset_goal\"\nchildren = [{{ operator = \"zero.v\" }}]\n"
        ),
        format!(
            "version = 1\nname = \"t\"\n{c}[[operator]]\nname = \"x\"\nchildren = [{{ operator = \"zero.v\", percent = [0, 101] }}]\n"
        ),
        // The constraint: missing, or not one of the two.
        "version = 1\nname = \"t\"\n".to_owned(),
        "version = 1\nname = \"t\"\nconstraint = \"none\"\n".to_owned(),
    ] {
        assert!(!errors(&ops, &text).is_empty(), "schema accepts:\n{text}");
        assert!(
            lfd_feedback::OperatorSet::parse("x.toml", &text, &spec).is_err(),
            "parser accepts:\n{text}"
        );
    }
    for constraint in ["eta", "limits"] {
        let text = format!("version = 1\nname = \"t\"\nconstraint = \"{constraint}\"\n");
        assert_eq!(errors(&ops, &text), Vec::<String>::new(), "{text}");
        assert!(lfd_feedback::OperatorSet::parse("x.toml", &text, &spec).is_ok());
    }
}
