//! The JSON Schema of pipeline files (`schemas/pipeline.schema.json`),
//! generated from code; a test checks the committed file is fresh and that
//! the shipped pipelines validate.

use serde_json::{Value, json};

use super::spec::{MAX_SEED_SETS, PIPELINE_VERSION};

/// Where the schema is committed, relative to the repository root.
pub const PIPELINE_SCHEMA_PATH: &str = "schemas/pipeline.schema.json";

fn name() -> Value {
    json!({
        "description": "Stage name: letters, digits, `-` and `_`; unique in the file.",
        "type": "string",
        "pattern": "^[A-Za-z0-9_-]+$"
    })
}

fn inputs(what: &str) -> Value {
    json!({
        "description": format!("Names of earlier stages: {what}."),
        "type": "array",
        "items": { "type": "string" }
    })
}

fn stage(kind: &str, description: &str, required: &[&str], props: Value) -> Value {
    let mut properties = json!({
        "name": name(),
        "kind": { "const": kind },
    });
    if let (Some(p), Some(extra)) = (properties.as_object_mut(), props.as_object()) {
        for (k, v) in extra {
            p.insert(k.clone(), v.clone());
        }
    }
    let mut req = vec!["name", "kind"];
    req.extend_from_slice(required);
    json!({
        "description": description,
        "type": "object",
        "additionalProperties": false,
        "required": req,
        "properties": properties
    })
}

fn uint(description: &str) -> Value {
    json!({ "description": description, "type": "integer", "minimum": 0 })
}

/// The schema.
pub fn pipeline_schema() -> Value {
    let teacher = json!({
        "description": "The programmed demonstration teacher's settings (lfd_world::DemonstrationTeacherConfig, every field); default: lfd-world's.",
        "type": "object"
    });
    let feedback_teacher = json!({
        "description": "The programmed feedback teacher's settings (lfd_world::FeedbackTeacherConfig, every field); default: lfd-world's.",
        "type": "object"
    });
    let stages = vec![
        stage(
            "demonstrate",
            "Simulated teleoperated demonstrations by the programmed teacher, one MCAP log each, in the robot's format.",
            &["goals", "seed"],
            json!({
                "goals": {
                    "description": "`baseline` (the positioning study's nine demonstrations to five goals), `sinusoid` (the trajectory-following study's one demonstration along its sinusoid; that world's only choice), `ball-starts` (ball interception: `starts` uniform starts drawn from the seed; that world's only choice), `track-runs` (the racetrack: `starts` demonstrations from the track's start; that world's only choice) or a list of [x_m, y_m, theta_rad] goals in the odometry frame.",
                    "oneOf": [
                        { "enum": ["baseline", "sinusoid", "ball-starts", "track-runs"] },
                        { "type": "array", "minItems": 1, "items": { "type": "array", "minItems": 3, "maxItems": 3, "items": { "type": "number" } } }
                    ]
                },
                "seed": uint("Seed of the teacher's and the plant's randomness."),
                "first_episode": uint("Episode id of the first demonstration (default 0)."),
                "starts": { "description": "With goals = \"ball-starts\" or \"track-runs\" (and only with them): the number of starts, one demonstration each.", "type": "integer", "minimum": 1 },
                "track": { "description": "Racetracks: the track file these runs drive instead of the world's, relative to the pipeline file (a primitive's subset of the racetrack, thesis Fig. 6.2).", "type": "string", "minLength": 1 },
                "primitive": { "description": "The motion primitive these runs demonstrate or practise (lfd-record/lfd-run --primitive): the dataset an fps policy gives their data; feedback on an execution of one primitive's own policy goes to that primitive (FPS phase 1, thesis 6.1.2).", "type": "string", "minLength": 1 },
                "teacher": teacher
            }),
        ),
        stage(
            "convert",
            "MCAP logs to one Parquet steps dataset (`lfd convert`).",
            &[],
            json!({
                "inputs": inputs("demonstrate stages whose logs to convert"),
                "files": { "description": "Log files, relative to the pipeline file, converted after the inputs' logs.", "type": "array", "items": { "type": "string" } }
            }),
        ),
        stage(
            "train",
            "Datasets and annotation files to a training set, a fit and a bundle (`lfd apply`, `lfd fit`, `lfd export`).",
            &["inputs"],
            json!({
                "inputs": inputs("convert stages, or practice stages to continue from their data and feedback (FPS phase 2)"),
                "annotations": { "description": "Annotation files, relative to the pipeline file, applied in order.", "type": "array", "items": { "type": "string" } },
                "policy": { "description": "Policy kind: lwr (A-OPI, default), bc (Binary Critiquing), fps (policy scaffolding), dwl (demonstration weight learning). Practice stages that start from this stage keep it.", "enum": lfd_policy::PolicyKind::ALL.map(lfd_policy::PolicyKind::as_str) },
                "takeover_as_demonstration": { "description": "Teacher takeovers in the executions enter the training set as demonstration points (lfd apply --takeover-as-demonstration); practice stages from this stage keep it unless they set it (default false).", "type": "boolean" },
                "dwl_selection_loocv": { "description": "dwl: select sources with the whole training set's LOOCV bandwidth (lfd fit --dwl-selection-loocv) instead of h = 1; practice stages from this stage keep it (default false).", "type": "boolean" }
            }),
        ),
        stage(
            "practice",
            "Practice runs on goals drawn from the practice seed: execute, review by the feedback teacher, apply, fit, export (improvement = feedback) or demonstrate, apply, fit, export (improvement = demonstration).",
            &["inputs", "improvement", "runs", "practice_seed"],
            json!({
                "inputs": inputs("exactly one train stage to start from"),
                "improvement": { "description": "What each practice run adds.", "enum": ["feedback", "demonstration"] },
                "runs": uint("Practice runs in all, counting those taken over by start_from."),
                "practice_seed": uint("Seed of the practice goals and the runs' noise; never the test seed."),
                "first_episode": uint("Episode id of the first practice run (default 0)."),
                "snapshot_every": { "description": "Keep the policy after every this many runs, for learning curves (default 10).", "type": "integer", "minimum": 1 },
                "start_from": { "description": "An earlier practice stage (same train stage and practice seed) whose first start_run runs are taken over.", "type": "string" },
                "start_run": uint("Runs taken over from start_from (1..=runs)."),
                "teacher": teacher,
                "feedback_teacher": feedback_teacher,
                "takeover_as_demonstration": { "description": "Takeover steps as demonstration points (default: the train stage's choice).", "type": "boolean" },
                "reexecute": { "description": "After each feedback run that changed the policy, run the same start again with the updated policy, measured only (thesis 3.2.1.3; the post-feedback column of Table 3.1; default false).", "type": "boolean" },
                "track": { "description": "Racetracks: the track file these runs drive instead of the world's, relative to the pipeline file (a primitive's subset of the racetrack, thesis Fig. 6.2).", "type": "string", "minLength": 1 },
                "primitive": { "description": "The motion primitive these runs demonstrate or practise (lfd-record/lfd-run --primitive): the dataset an fps policy gives their data; feedback on an execution of one primitive's own policy goes to that primitive (FPS phase 1, thesis 6.1.2).", "type": "string", "minLength": 1 }
            }),
        ),
        stage(
            "evaluate",
            "Final (and, with curves, every kept) policies of train and practice stages on a test set in the simulator (`lfd eval`); results only, nothing feeds back.",
            &["inputs", "test_seed"],
            json!({
                "inputs": inputs("train and practice stages"),
                "test_seed": uint("Seed of the test goals and their noise."),
                "goals": { "description": "Test goals (default 25).", "type": "integer", "minimum": 1 },
                "first_episode": uint("Episode id of the first test execution (default 10000)."),
                "curves": { "description": "Evaluate the kept intermediate policies too (default true).", "type": "boolean" },
                "references": { "description": "Also evaluate the programmed reference controllers (drive straight 1.7 m and stop; reach the goal position ignoring heading) on the same goals (default false).", "type": "boolean" },
                "goal_set": { "description": "Goal stream: `test` (default) or `dev`, a development set, the only one a set-up choice may be calibrated on.", "enum": ["test", "dev"] },
                "generated_tracks": { "description": "Racetrack generalisation: run on this many tracks drawn by the track generator (default options, the world track's length) from seeds derived from test_seed, instead of the world's track; the runs are shared out evenly (default 0: the world's track).", "type": "integer", "minimum": 0 },
                "track": { "description": "Racetracks: the track file these runs drive instead of the world's, relative to the pipeline file (a primitive's subset of the racetrack, thesis Fig. 6.2).", "type": "string", "minLength": 1 }
            }),
        ),
        stage(
            "report",
            "Markdown report with SVG plots: final policies beside published figures, learning curves, ground paths coloured by support.",
            &["inputs"],
            json!({
                "inputs": inputs("evaluate stages: the first gives the learning curves and paths, each a table of final policies with paired comparisons"),
                "title": { "type": "string" },
                "thesis": {
                    "description": "Published figures shown beside ours.",
                    "type": "object",
                    "additionalProperties": false,
                    "properties": {
                        "source": { "type": "string" },
                        "success_percent": { "description": "Test-set success (%) by stage name.", "type": "object", "additionalProperties": { "type": "number" } },
                        "execution_time_s": { "description": "Mean execution time (s) by stage name, `demonstration` for the teacher's (trajectory following, thesis Table 5.2).", "type": "object", "additionalProperties": { "type": "number" } },
                        "labels": { "description": "Display label by stage name.", "type": "object", "additionalProperties": { "type": "string" } },
                        "speed_mps": { "description": "Mean executed speed and its standard deviation over the test runs, [mean, sd] in m/s, by stage name (racetrack, thesis 7.2.2.2).", "type": "object", "additionalProperties": { "type": "array", "minItems": 2, "maxItems": 2, "items": { "type": "number" } } },
                        "practice_blocks": {
                            "description": "Practice-round success before and after feedback per block of rounds (ball interception, thesis Table 3.1).",
                            "type": "array",
                            "items": {
                                "type": "object",
                                "additionalProperties": false,
                                "required": ["first", "last", "pre_percent", "post_percent"],
                                "properties": {
                                    "first": { "type": "integer", "minimum": 1 },
                                    "last": { "type": "integer", "minimum": 1 },
                                    "pre_percent": { "type": "number" },
                                    "post_percent": { "type": "number" }
                                }
                            }
                        }
                    }
                }
            }),
        ),
    ];
    let seed_sets = json!({
        "description": "A multi-seed study: the study file run once per seed set (set 0 with its own seeds, set k with every seed s replaced by derive_seed(s, \"seed-set\", k)), `threads` sets at a time, then a report across seed sets. A file with seed_sets has no stage or world of its own.",
        "type": "object",
        "additionalProperties": false,
        "required": ["study", "count"],
        "properties": {
            "study": { "description": "The study: a pipeline file with stages, relative to this file.", "type": "string" },
            "curves": { "description": "Keep the study's learning curves in every seed set (default true); false evaluates final policies only, all the report across seed sets reads.", "type": "boolean" },
            "count": { "description": "Seed sets (2 to 1000).", "type": "integer", "minimum": 2, "maximum": MAX_SEED_SETS },
            "claim": {
                "description": "Published findings the report checks across seed sets.",
                "type": "array",
                "items": {
                    "type": "object",
                    "additionalProperties": false,
                    "required": ["text", "metric", "better", "worse"],
                    "properties": {
                        "text": { "description": "The finding in words, with where it is published.", "type": "string" },
                        "metric": { "description": "success (higher is better), heading_error, position_error (lower is better), points (fewer is better); trajectory following: execution_time, precision, point_turns (lower is better); ball interception: common_interception_time (mean time on the test starts every final policy and reference intercepted, lower is better), practice_success (better = STAGE:post, worse = STAGE:pre: a reexecute practice stage's rounds after and before feedback, higher is better); racetrack: completion (mean percent of the track completed), speed (mean executed speed, m/s), both higher is better; DWL: final_weight (better = STAGE:SOURCE, worse = STAGE:OTHER: the sources' normalized weights after the stage's last practice run, higher is favoured).", "enum": ["success", "heading_error", "position_error", "points", "execution_time", "precision", "point_turns", "common_interception_time", "practice_success", "completion", "speed", "final_weight"] },
                        "better": { "description": "The study stage the finding says is better (or reference:NAME; STAGE:post for practice_success; STAGE:SOURCE for final_weight; an evaluate stage's STAGE:equal or STAGE:source:NAME).", "type": "string" },
                        "worse": { "description": "The study stage the finding says is worse.", "type": "string" },
                        "evaluate": { "description": "The study's evaluate stage compared (not needed for points).", "type": "string" }
                    }
                }
            }
        }
    });
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://example.invalid/lfd/schemas/pipeline.schema.json",
        "title": "lfd pipeline file",
        "description": "A declarative pipeline (pipelines/*.toml), run by `lfd pipeline run FILE`. Stages run in file order and read earlier stages by name; every output is stamped with the hashes of its inputs, its parameters and the software version, and recomputed only when they change. Generated from crates/lfd-pipeline/src/pipeline/schema.rs; checked fresh by a test; validated with file and line by lfd_pipeline::pipeline::Pipeline::parse.",
        "type": "object",
        "additionalProperties": false,
        "required": ["version", "name"],
        "properties": {
            "version": { "description": "Format version.", "const": PIPELINE_VERSION },
            "name": { "description": "Pipeline name.", "type": "string" },
            "title": { "description": "Report title.", "type": "string" },
            "out_dir": { "description": "Output directory, relative to the pipeline file (default ../target/lfd/NAME).", "type": "string" },
            "threads": { "description": "Threads for evaluations (default 2); results do not depend on it.", "type": "integer", "minimum": 1 },
            "world": {
                "description": "The simulated world.",
                "type": "object",
                "additionalProperties": false,
                "properties": {
                    "profile": { "description": "Built-in robot profile (default rmp200).", "enum": ["rmp200", "rmp100", "ball-sim", "track-sim", "camera-sim"] },
                    "noise_level": { "description": "Plant noise level, 0 off, 1 default.", "type": "number", "minimum": 0 },
                    "task": { "description": "Task (default positioning): a task with a simulated world.", "enum": ["positioning", "positioning-with-action", "trajectory-following", "ball-interception", "racetrack-ranges", "racetrack-camera"] },
                    "track": { "description": "The track file a racetrack world drives on (tracks/*.toml), relative to the pipeline file.", "type": "string" }
                }
            },
            "stage": {
                "description": "The stages, in order.",
                "type": "array",
                "items": { "oneOf": stages }
            },
            "extends": { "description": "Another pipeline file (relative to this one) whose stages this file runs, with this file's name, title, out_dir and, where given, threads, world and operators.", "type": "string" },
            "operators": { "description": "The shipped operator set feedback is given and applied with (default: the task's; positioning: positioning-table-5-3).", "type": "string" },
            "seed_sets": seed_sets
        }
    })
}

/// The schema as committed: pretty JSON with a final newline.
pub fn schema_text() -> String {
    let mut s = serde_json::to_string_pretty(&pipeline_schema()).unwrap_or_default();
    s.push('\n');
    s
}
