//! Validation of a log's derived Foxglove channels (`lfd_log::foxglove`)
//! against Foxglove's own JSON Schemas (npm `@foxglove/schemas`, unpacked by
//! `tests/install-deps.sh` into `target/foxglove-schemas/<version>/`, or the
//! directory `LFD_FOXGLOVE_SCHEMAS` names) and against the schemas we store
//! with each channel. Foxglove's files are never copied into the repository.
//!
//! Without Foxglove's schemas a check prints why it only checked ours;
//! under CI (`LFD_REQUIRE_BROWSER=1` or `LFD_REQUIRE_PYTHON_INTEROP=1`) it
//! fails instead.

use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::PathBuf;

use lfd_log::{LogReader, LogRecord, foxglove};
use serde_json::Value;

use crate::Schema;

/// The version `tests/install-deps.sh` installs.
pub const FOXGLOVE_SCHEMAS_VERSION: &str = "2.1.0";

/// Where Foxglove's schemas are looked for.
pub fn foxglove_schemas_dir() -> PathBuf {
    match std::env::var_os("LFD_FOXGLOVE_SCHEMAS") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../target/foxglove-schemas")
            .join(FOXGLOVE_SCHEMAS_VERSION),
    }
}

fn required() -> bool {
    ["LFD_REQUIRE_BROWSER", "LFD_REQUIRE_PYTHON_INTEROP"]
        .iter()
        .any(|k| std::env::var(k).is_ok_and(|v| v == "1"))
}

/// Foxglove's schemas by schema name (`foxglove.PoseInFrame`, ...), or
/// `None` (with the reason printed) when they are not installed outside CI.
/// Panics under CI when they are missing.
pub fn foxglove_schemas() -> Option<HashMap<String, Schema>> {
    let dir = foxglove_schemas_dir();
    let mut out = HashMap::new();
    for (_, name, _) in foxglove::CHANNELS {
        let Some(short) = name.strip_prefix("foxglove.") else {
            continue;
        };
        let path = dir.join(format!("{short}.json"));
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                out.insert(name.to_string(), Schema::parse(&text));
            }
            Err(e) => {
                let msg = format!(
                    "Foxglove's JSON Schemas are not installed ({}: {e}); run tests/install-deps.sh",
                    path.display()
                );
                if required() {
                    panic!("{msg}; CI requires them, so this is a failure");
                }
                eprintln!("skipping the check against Foxglove's schemas: {msg}");
                return None;
            }
        }
    }
    Some(out)
}

/// Reads every message of the derived channels in `reader`, validates each
/// against the schema stored with its channel and against Foxglove's own
/// (when installed; see the module documentation), and returns the number of
/// messages per topic with each value, in log order. Panics (a test
/// failure) on the first message that does not conform, naming it.
pub fn check_foxglove_channels<R: Read>(reader: LogReader<R>) -> BTreeMap<String, Vec<Value>> {
    let ours: HashMap<&str, (&str, Schema)> = foxglove::CHANNELS
        .iter()
        .map(|(topic, name, text)| (*topic, (*name, Schema::parse(text))))
        .collect();
    let theirs = foxglove_schemas();
    let mut out: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    for rec in reader {
        let rec = rec.unwrap_or_else(|e| panic!("log reads: {e}"));
        let LogRecord::Json { channel, value, .. } = rec else {
            continue;
        };
        if !foxglove::is_foxglove_topic(&channel) {
            continue;
        }
        let (name, schema) = ours
            .get(channel.as_str())
            .unwrap_or_else(|| panic!("unknown derived channel {channel}"));
        let errors = schema.errors(&value);
        assert!(
            errors.is_empty(),
            "{channel} message {value} against our {name}: {errors:?}"
        );
        if let Some(theirs) = &theirs
            && let Some(fox) = theirs.get(*name)
        {
            let errors = fox.errors(&value);
            assert!(
                errors.is_empty(),
                "{channel} message {value} against Foxglove's {name}: {errors:?}"
            );
        }
        out.entry(channel).or_default().push(value);
    }
    out
}
