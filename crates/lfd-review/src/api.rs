//! The page's routes, as a pure function of a request and the review state
//! (no sockets: the HTTP layer in [`crate::http`] only frames bytes).
//!
//! Fixed routes only; nothing maps a request path to a file:
//!
//! | route | what |
//! | --- | --- |
//! | `GET /` | the page |
//! | `GET /app.js`, `GET /app.css`, `GET /favicon.svg` | its assets, compiled in |
//! | `GET /api/review` | the execution, colours, demonstrations, track, operators, annotation |
//! | `POST /api/check` | validate a list of items as `lfd apply` will |
//! | `POST /api/preview` | what one item would add (corrected actions, points, critiques) |
//! | `POST /api/save` | validate and write the annotation file atomically |

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use lfd_feedback::{Feedback, Item, OperatorKind, Segment};

use crate::annotate::{AnnotationDoc, FileState, SaveError, check};
use crate::load::Review;

const INDEX_HTML: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
const APP_CSS: &str = include_str!("../assets/app.css");
const FAVICON_SVG: &str = include_str!("../assets/favicon.svg");

/// Largest request body accepted, bytes.
pub const MAX_BODY_BYTES: usize = 4 * 1024 * 1024;

/// Bytes of a refused annotation file shown on the page.
const SHOWN_FILE_BYTES: u64 = 64 * 1024;

/// A request, as the HTTP layer parsed it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// `GET`, `POST`, ...
    pub method: String,
    /// The path, without the query string.
    pub path: String,
    /// The body.
    pub body: Vec<u8>,
}

/// A response.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Response {
    /// HTTP status code.
    pub status: u16,
    /// `Content-Type`.
    pub content_type: &'static str,
    /// The body.
    pub body: Vec<u8>,
}

impl Response {
    fn json(status: u16, value: &Value) -> Self {
        Self {
            status,
            content_type: "application/json; charset=utf-8",
            body: serde_json::to_vec(value).unwrap_or_else(|_| b"{}".to_vec()),
        }
    }

    fn error(status: u16, kind: &str, message: &str) -> Self {
        Self::json(
            status,
            &json!({ "ok": false, "kind": kind, "error": message }),
        )
    }

    fn asset(content_type: &'static str, text: &str) -> Self {
        Self {
            status: 200,
            content_type,
            body: text.as_bytes().to_vec(),
        }
    }
}

/// What the server holds: the review (read-only) and the document.
#[derive(Debug)]
pub struct ReviewState {
    /// The execution and everything checked against it.
    pub review: Review,
    /// The annotation file being edited.
    pub doc: AnnotationDoc,
    /// Teacher name proposed when the file names none.
    pub teacher: String,
}

/// An item as the page sends and receives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ItemJson {
    /// Step indices `[first, last]`, inclusive.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<[u64; 2]>,
    /// Seconds since the episode start `[from, to]`, inclusive.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_s: Option<[f64; 2]>,
    /// `critique`, `credit` or `operator`.
    pub feedback: String,
    /// Operator name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub operator: Option<String>,
    /// Operator parameter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub param: Option<String>,
    /// The teacher's remark.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// Positions `[first, last]` into the displayed steps (from the server;
    /// ignored when sent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<[usize; 2]>,
}

impl ItemJson {
    fn to_item(&self) -> Result<Item, String> {
        let segment = match (self.steps, self.time_s) {
            (Some([first, last]), None) => Segment::Steps { first, last },
            (None, Some([from_s, to_s])) => Segment::Time { from_s, to_s },
            _ => return Err("an item needs exactly one of `steps` and `time_s`".to_owned()),
        };
        let feedback = match self.feedback.as_str() {
            "critique" => Feedback::Critique,
            "credit" => Feedback::Credit,
            "operator" => Feedback::Operator {
                name: self
                    .operator
                    .clone()
                    .ok_or_else(|| "an operator item needs `operator`".to_owned())?,
                param: self.param.clone().filter(|p| !p.is_empty()),
            },
            other => return Err(format!("unknown feedback kind `{other}`")),
        };
        if !matches!(feedback, Feedback::Operator { .. })
            && (self.operator.is_some() || self.param.is_some())
        {
            return Err(format!(
                "`{}` takes no operator or parameter",
                self.feedback
            ));
        }
        Ok(Item {
            segment,
            feedback,
            note: self.note.clone().filter(|n| !n.trim().is_empty()),
        })
    }

    fn from_item(item: &Item, review: &Review) -> Self {
        let (steps, time_s) = match item.segment {
            Segment::Steps { first, last } => (Some([first, last]), None),
            Segment::Time { from_s, to_s } => (None, Some([from_s, to_s])),
        };
        let (feedback, operator, param) = match &item.feedback {
            Feedback::Critique => ("critique", None, None),
            Feedback::Credit => ("credit", None, None),
            Feedback::Operator { name, param } => ("operator", Some(name.clone()), param.clone()),
        };
        Self {
            steps,
            time_s,
            feedback: feedback.to_owned(),
            operator,
            param,
            note: item.note.clone(),
            range: positions(review, &item.segment),
        }
    }
}

/// Positions into the displayed steps that a segment covers, if any.
fn positions(review: &Review, segment: &Segment) -> Option<[usize; 2]> {
    let s = &review.steps;
    let (start, end) = match *segment {
        Segment::Steps { first, last } => (
            s.partition_point(|v| v.step_index < first),
            s.partition_point(|v| v.step_index <= last),
        ),
        Segment::Time { from_s, to_s } => (
            s.partition_point(|v| v.t_s < from_s),
            s.partition_point(|v| v.t_s <= to_s),
        ),
    };
    (start < end).then(|| [start, end - 1])
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ItemsBody {
    teacher: String,
    items: Vec<ItemJson>,
    #[serde(default)]
    save_as: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PreviewBody {
    item: ItemJson,
}

fn kind_name(k: OperatorKind) -> &'static str {
    match k {
        OperatorKind::ActionModifying => "action",
        OperatorKind::ObservationModifying => "observation",
    }
}

/// Finite floats as numbers, others as null (JSON has no NaN).
fn num(v: f64) -> Value {
    serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
}

fn review_json(state: &ReviewState) -> Value {
    let r = &state.review;
    let col = |f: &dyn Fn(&crate::load::StepView) -> Value| -> Value {
        Value::Array(r.steps.iter().map(f).collect())
    };
    // The colour key: the policy's sub-policies, then other names the
    // steps use; the steps' `sub_policy` column indexes it.
    let sub_policies: Vec<String> = r
        .policy
        .sub_policies
        .iter()
        .map(|k| k.name.clone())
        .collect();
    let spec = r.operators.action_spec();
    let action_dims: Vec<Value> = spec
        .dims
        .iter()
        .map(|d| json!({ "name": d.name, "min": num(d.min), "max": num(d.max) }))
        .collect();
    let a_cols: Vec<Value> = (0..spec.dims.len())
        .map(|i| col(&|s| num(s.a.get(i).copied().unwrap_or(f64::NAN))))
        .collect();
    let operators: Vec<Value> = r
        .operators
        .offered()
        .iter()
        .map(|o| {
            json!({
                "name": o.name,
                "label": o.label,
                "number": o.number,
                "params": o.params,
                "kind": kind_name(o.kind),
            })
        })
        .collect();
    let goal = r.trace.context.world_from_goal.map(|g| {
        json!([
            num(g.translation.vector.x),
            num(g.translation.vector.y),
            num(g.rotation.angle())
        ])
    });
    // Trajectory following: the reference path, drawn under the robot's.
    let trajectory = r.trace.context.trajectory.as_ref().map(|t| {
        t.waypoints_world()
            .iter()
            .map(|p| json!([num(p.x), num(p.y)]))
            .collect::<Vec<_>>()
    });
    // Ball interception: the ball where the robot's sensor saw it at each
    // step (odometry frame, from the step's observation), drawn beside the
    // robot's path as thesis Fig. 3.4 draws both.
    let ball = (r.task_name == lfd_task::BallInterception::NAME).then(|| {
        // The trace's steps are the displayed ones, in order (`trace_of`).
        r.steps
            .iter()
            .zip(&r.trace.steps)
            .map(|(s, t)| {
                lfd_task::ball::ball_from_observation(s.pose, &t.z)
                    .map_or(Value::Null, |b| json!([num(b[0]), num(b[1])]))
            })
            .collect::<Vec<_>>()
    });
    let track = r.track.as_ref().map(track_json);
    let doc = &state.doc;
    // Only the head of a regular file: a file replaced by a FIFO or a device
    // since it was opened must not hang or flood the page.
    let text = (doc.state == FileState::Refused)
        .then(|| lfd_fs::open_regular(&doc.path).ok())
        .flatten()
        .and_then(|f| {
            let mut b = Vec::new();
            std::io::Read::read_to_end(&mut std::io::Read::take(f, SHOWN_FILE_BYTES), &mut b)
                .ok()
                .map(|_| String::from_utf8_lossy(&b).into_owned())
        });
    let items: Vec<ItemJson> = doc
        .items
        .iter()
        .map(|i| ItemJson::from_item(i, r))
        .collect();
    json!({
        "input": r.input.display().to_string(),
        "input_kind": r.input_kind,
        "task": r.task_name,
        "log_sha256": r.log_sha256,
        "episode": r.episode_id,
        "executions": r.executions.iter().map(|(s, e)| json!({"log_sha256": s, "episode": e})).collect::<Vec<_>>(),
        "dt_s": num(r.dt_s),
        "goal": goal,
        "trajectory": trajectory,
        "ball": ball,
        "track": track,
        "support": r.support,
        "policy": r.policy,
        "feedback": crate::kinds::offered(r.policy.kind),
        "sub_policies": sub_policies,
        "action_dims": action_dims,
        "steps": {
            "step_index": col(&|s| json!(s.step_index)),
            "t_s": col(&|s| num(s.t_s)),
            "x": col(&|s| num(s.pose[0])),
            "y": col(&|s| num(s.pose[1])),
            "theta": col(&|s| num(s.pose[2])),
            "v": col(&|s| num(s.v_mps)),
            "omega": col(&|s| num(s.omega_radps)),
            "a": a_cols,
            "support": col(&|s| s.support_distance.map_or(Value::Null, num)),
            "class": col(&|s| match s.class {
                Some(lfd_policy::SupportClass::Black) => json!(0),
                Some(lfd_policy::SupportClass::DarkBlue) => json!(1),
                Some(lfd_policy::SupportClass::LightBlue) => json!(2),
                None => json!(-1),
            }),
            "sub_policy": col(&|s| s.sub_policy.as_ref().and_then(|n| sub_policies.iter().position(|m| m == n)).map_or(json!(-1), |i| json!(i))),
            "takeover": col(&|s| json!(u8::from(s.takeover))),
        },
        // Where a teacher drove instead of the policy (positions into the
        // steps, and their times).
        "takeovers": crate::load::takeover_spans(&r.steps).iter().map(|&[a, b]| json!({
            "first": a,
            "last": b,
            "t_start_s": num(r.steps[a].t_s),
            "t_end_s": num(r.steps[b].t_s),
        })).collect::<Vec<_>>(),
        "demos": r.demos.iter().map(|d| json!({
            "label": d.label,
            "x": d.xy.iter().map(|p| num(p[0])).collect::<Vec<_>>(),
            "y": d.xy.iter().map(|p| num(p[1])).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "operator_set": {
            "name": r.operators.name(),
            "title": r.operators.title(),
            "operators": operators,
        },
        "annotation": {
            "path": doc.path.display().to_string(),
            "state": doc.state,
            "message": doc.message,
            "text": text,
            "force": doc.force,
            "save_as_path": doc.save_as_path().display().to_string(),
            "teacher": doc.teacher.clone().unwrap_or_else(|| state.teacher.clone()),
            "items": items,
        },
    })
}

/// A racetrack run's track as the page draws it, every point in the run's
/// odometry frame (the frame of the steps' poses): its borders, the
/// borders moved in by the thesis's robot radius (where a robot's centre
/// must stay; absent when the track is narrower than the robot) and its
/// centreline.
fn track_json(view: &crate::load::TrackView) -> Value {
    let t = &view.track;
    let points = |ps: &[[f64; 2]]| -> Value {
        Value::Array(
            ps.iter()
                .map(|&p| {
                    let q = view.to_odometry(p);
                    json!([num(q[0]), num(q[1])])
                })
                .collect(),
        )
    };
    let (left, right) = t.borders_m();
    let inset_m = lfd_track::THESIS_ROBOT_RADIUS_M;
    let inset = (t.width_m() / 2.0 > inset_m).then(|| {
        let (l, r) = t.offsets(t.width_m() / 2.0 - inset_m);
        json!({ "left": points(&l), "right": points(&r) })
    });
    let [x, y, theta] = view.odometry_origin;
    json!({
        "name": t.name(),
        "title": t.title(),
        "closed": t.closed(),
        "width_m": num(t.width_m()),
        "length_m": num(t.length_m()),
        "inset_m": num(inset_m),
        "odometry_origin": [num(x), num(y), num(theta)],
        "origin": if view.origin_logged { "log" } else { "track_start" },
        "left": points(&left),
        "right": points(&right),
        "centreline": points(t.centreline_m()),
        "inset": inset,
    })
}

fn parse_items(items: &[ItemJson]) -> Result<Vec<Item>, String> {
    items
        .iter()
        .enumerate()
        .map(|(i, it)| it.to_item().map_err(|e| format!("item {}: {e}", i + 1)))
        .collect()
}

fn batch_summary(batch: &lfd_feedback::FeedbackBatch) -> Value {
    json!({ "points": batch.points.len(), "critique_steps": batch.critiques.len() })
}

fn handle_check(state: &ReviewState, body: &[u8]) -> Response {
    let req: ItemsBody = match serde_json::from_slice(body) {
        Ok(r) => r,
        Err(e) => return Response::error(400, "bad_request", &format!("request body: {e}")),
    };
    let items = match parse_items(&req.items) {
        Ok(i) => i,
        Err(e) => return Response::error(422, "invalid", &e),
    };
    let a = state.doc.annotation(&state.review, &req.teacher, items);
    match check(&state.review, &a) {
        Ok((_, batch)) => Response::json(
            200,
            &json!({ "ok": true, "summary": batch_summary(&batch) }),
        ),
        Err(e) => Response::error(422, "invalid", &e.to_string()),
    }
}

fn handle_preview(state: &ReviewState, body: &[u8]) -> Response {
    let req: PreviewBody = match serde_json::from_slice(body) {
        Ok(r) => r,
        Err(e) => return Response::error(400, "bad_request", &format!("request body: {e}")),
    };
    let item = match req.item.to_item() {
        Ok(i) => i,
        Err(e) => return Response::error(422, "invalid", &e),
    };
    let review = &state.review;
    let Some([p0, p1]) = positions(review, &item.segment) else {
        return Response::error(422, "invalid", "the segment selects no step");
    };
    let a = state.doc.annotation(review, "preview", vec![item]);
    let batch = match check(review, &a) {
        Ok((_, b)) => b,
        Err(e) => return Response::error(422, "invalid", &e.to_string()),
    };
    let points: Vec<Value> = batch
        .points
        .iter()
        .map(|p| {
            json!({
                "step_index": p.origin.step_index,
                "a": p.action.iter().map(|v| num(*v)).collect::<Vec<_>>(),
                "z": p.observation.iter().map(|v| num(*v)).collect::<Vec<_>>(),
            })
        })
        .collect();
    let critiques: Vec<Value> = batch
        .critiques
        .iter()
        .map(|c| {
            json!({
                "step_index": c.origin.step_index,
                "point_id": c.point_id,
                "increment": num(c.increment),
            })
        })
        .collect();
    let executed: Vec<Value> = review.steps[p0..=p1]
        .iter()
        .map(|s| json!({ "step_index": s.step_index, "a": s.a.iter().map(|v| num(*v)).collect::<Vec<_>>() }))
        .collect();
    Response::json(
        200,
        &json!({
            "ok": true,
            "range": [p0, p1],
            "executed": executed,
            "points": points,
            "critiques": critiques,
            "summary": batch_summary(&batch),
        }),
    )
}

fn handle_save(state: &mut ReviewState, body: &[u8]) -> Response {
    let req: ItemsBody = match serde_json::from_slice(body) {
        Ok(r) => r,
        Err(e) => return Response::error(400, "bad_request", &format!("request body: {e}")),
    };
    let items = match parse_items(&req.items) {
        Ok(i) => i,
        Err(e) => return Response::error(422, "invalid", &e),
    };
    let a = state.doc.annotation(&state.review, &req.teacher, items);
    match state.doc.save(&state.review, &a, req.save_as) {
        Ok(path) => Response::json(
            200,
            &json!({ "ok": true, "path": path.display().to_string(), "items": a.items.len() }),
        ),
        Err(e) => {
            let (status, kind) = match &e {
                SaveError::Invalid(_) => (422, "invalid"),
                SaveError::Refused(_) => (409, "refused"),
                SaveError::Conflict(_) => (409, "conflict"),
                SaveError::Io(_) => (500, "io"),
            };
            Response::error(status, kind, &e.to_string())
        }
    }
}

/// Answers one request.
pub fn handle(state: &mut ReviewState, req: &Request) -> Response {
    match (req.method.as_str(), req.path.as_str()) {
        ("GET" | "HEAD", "/") => Response::asset("text/html; charset=utf-8", INDEX_HTML),
        ("GET" | "HEAD", "/app.js") => Response::asset("text/javascript; charset=utf-8", APP_JS),
        ("GET" | "HEAD", "/app.css") => Response::asset("text/css; charset=utf-8", APP_CSS),
        ("GET" | "HEAD", "/favicon.svg" | "/favicon.ico") => {
            Response::asset("image/svg+xml", FAVICON_SVG)
        }
        ("GET" | "HEAD", "/api/review") => Response::json(200, &review_json(state)),
        ("POST", "/api/check") => handle_check(state, &req.body),
        ("POST", "/api/preview") => handle_preview(state, &req.body),
        ("POST", "/api/save") => handle_save(state, &req.body),
        (
            _,
            "/" | "/app.js" | "/app.css" | "/favicon.svg" | "/favicon.ico" | "/api/review"
            | "/api/check" | "/api/preview" | "/api/save",
        ) => Response::error(
            405,
            "method",
            &format!("{} is not allowed on {}", req.method, req.path),
        ),
        _ => Response::error(404, "not_found", &format!("no route {}", req.path)),
    }
}
