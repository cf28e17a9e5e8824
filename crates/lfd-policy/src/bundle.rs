//! The policy bundle: one file, bytes in and bytes out.
//!
//! Layout (all integers little-endian):
//!
//! | bytes            | content                                          |
//! |------------------|--------------------------------------------------|
//! | 8                | magic [`BUNDLE_MAGIC`]                           |
//! | 4                | format version (u32), [`BUNDLE_FORMAT_VERSION`]  |
//! | 8                | manifest length `m` (u64)                        |
//! | `m`              | manifest, UTF-8 JSON (schema: `Manifest` below)  |
//! | 8                | arrays length `a` (u64)                          |
//! | `a`              | arrays, as the manifest's `arrays` table places them |
//! | 32               | SHA-256 of every byte before it                  |
//!
//! Reading checks, in order: magic, format version, checksum, manifest, then
//! task name and version, observation spec, action spec and robot profile
//! against what the caller expects, each failure a distinct [`Error`]
//! variant saying which. Writing is deterministic: the same policy and info
//! give the same bytes.

use lfd_task::{ActionSpec, ObservationSpec, Task};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::fps::SubPolicyRole;
use crate::index::PointIndex;
use crate::lwr::{LwrParams, check_bandwidth, check_tolerance};
use crate::policy::{Model, Selector, SubPolicy};
use crate::{
    BcPolicy, Dataset, DwlSelector, DwlUpdate, Error, FpsSelector, KernelScales, LwrPolicy, Method,
    PointMeta, Policy, PolicyKind, SourceKind, SupportStats,
};

/// First bytes of every bundle: a non-ASCII byte, a name, and CR LF SUB so
/// that text-mode transfers visibly corrupt it.
pub const BUNDLE_MAGIC: [u8; 8] = *b"\x89LFDB\r\n\x1a";
/// The format version this build writes and reads.
/// Version 2 added the manifest's `policy_kind`; version 1 bundles (every
/// one an `lwr` policy) are still read.
pub const BUNDLE_FORMAT_VERSION: u32 = 2;
/// The oldest format version this build reads.
pub const BUNDLE_FORMAT_VERSION_MIN: u32 = 1;

const HEADER_LEN: usize = 8 + 4;
const CHECKSUM_LEN: usize = 32;
const NO_PRIMITIVE: u32 = u32::MAX;

/// One provenance record: a named input and its hash, as given by the caller.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProvenanceEntry {
    /// What the input is (`dataset:positioning-demos`, `annotation:run-3`).
    pub name: String,
    /// Its hash, as the caller computed it (hex SHA-256 by convention).
    pub sha256: String,
}

/// Caller-supplied facts recorded in a bundle.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BundleInfo {
    /// Version (and git hash) of the software that fitted the policy.
    pub software_version: String,
    /// Robot profile name the policy is for, if any (`rmp200`).
    pub robot_profile: Option<String>,
    /// Hashes of the datasets and annotations the policy derives from.
    pub provenance: Vec<ProvenanceEntry>,
    /// DWL: every weight update applied since the fit, in order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dwl_history: Vec<DwlHistoryEntry>,
}

/// One DWL weight update (`lfd dwl update`), as a bundle's provenance keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DwlHistoryEntry {
    /// The execution log the outcome came from (file name and SHA-256).
    pub log: ProvenanceEntry,
    /// Its episode.
    pub episode_id: u64,
    /// Fraction of the task completed.
    pub completion: f64,
    /// Mean linear speed (m/s).
    pub mean_speed_mps: f64,
    /// The update: reward and per-source scaled rewards.
    pub update: DwlUpdate,
    /// `ln w_i` per source after it.
    pub log_weights: Vec<f64>,
}

/// What a reader expects of a bundle.
#[derive(Debug, Clone, Copy)]
pub struct BundleCheck<'a> {
    /// The task the caller will compute observations with.
    pub task: &'a dyn Task,
    /// The robot profile the caller runs, if it must match.
    pub robot_profile: Option<&'a str>,
}

/// A bundle read back: the policy, the caller facts, and its checksum.
#[derive(Debug)]
pub struct PolicyBundle {
    /// The policy, ready to predict.
    pub policy: Policy,
    /// Software version, robot profile, provenance.
    pub info: BundleInfo,
    /// Version of this crate that wrote the bundle.
    pub writer_crate_version: String,
    /// Hex SHA-256 recorded in (and verified against) the bundle.
    pub sha256: String,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    format: String,
    format_version: u32,
    writer: Writer,
    /// `lwr`, `bc`, `fps` or `dwl` (absent in format version 1: `lwr`).
    /// Kept as text so that an unknown kind is its own error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    policy_kind: Option<String>,
    task: TaskManifest,
    info: BundleInfo,
    kernel: KernelScales,
    selector: SelectorManifest,
    sub_policies: Vec<SubPolicyManifest>,
    arrays: Vec<ArrayEntry>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Writer {
    crate_name: String,
    crate_version: String,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskManifest {
    name: String,
    version: u32,
    observation: ObservationSpec,
    action: ActionSpec,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum SelectorManifest {
    Single,
    Fps { fps: FpsSelector },
    Dwl { dwl: DwlSelector },
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SubPolicyManifest {
    name: String,
    role: SubPolicyRole,
    method: Method,
    lwr: Option<LwrParams>,
    points: usize,
    support: SupportStats,
    /// String tables the per-point `teacher` and `primitive` arrays index.
    teachers: Vec<String>,
    primitives: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Dtype {
    F64,
    U64,
    U32,
    U8,
}

impl Dtype {
    fn width(self) -> usize {
        match self {
            Dtype::F64 | Dtype::U64 => 8,
            Dtype::U32 => 4,
            Dtype::U8 => 1,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ArrayEntry {
    name: String,
    dtype: Dtype,
    /// Byte offset from the start of the arrays section.
    offset: u64,
    /// Number of elements.
    count: u64,
}

fn source_code(s: SourceKind) -> u8 {
    match s {
        SourceKind::Demonstration => 0,
        SourceKind::PositiveCredit => 1,
        SourceKind::Correction => 2,
    }
}

fn source_from_code(c: u8) -> Option<SourceKind> {
    match c {
        0 => Some(SourceKind::Demonstration),
        1 => Some(SourceKind::PositiveCredit),
        2 => Some(SourceKind::Correction),
        _ => None,
    }
}

struct ArrayWriter {
    bytes: Vec<u8>,
    table: Vec<ArrayEntry>,
}

impl ArrayWriter {
    fn start(&mut self, name: String, dtype: Dtype, count: usize) {
        self.table.push(ArrayEntry {
            name,
            dtype,
            offset: self.bytes.len() as u64,
            count: count as u64,
        });
    }
    fn f64s(&mut self, name: String, values: &[f64]) {
        self.start(name, Dtype::F64, values.len());
        values
            .iter()
            .for_each(|v| self.bytes.extend_from_slice(&v.to_le_bytes()));
    }
    fn u64s(&mut self, name: String, values: impl ExactSizeIterator<Item = u64>) {
        self.start(name, Dtype::U64, values.len());
        values.for_each(|v| self.bytes.extend_from_slice(&v.to_le_bytes()));
    }
    fn u32s(&mut self, name: String, values: impl ExactSizeIterator<Item = u32>) {
        self.start(name, Dtype::U32, values.len());
        values.for_each(|v| self.bytes.extend_from_slice(&v.to_le_bytes()));
    }
    fn u8s(&mut self, name: String, values: impl ExactSizeIterator<Item = u8>) {
        self.start(name, Dtype::U8, values.len());
        self.bytes.extend(values);
    }
}

/// Position of `s` in `table`, adding it if new.
fn intern(table: &mut Vec<String>, s: &str) -> u32 {
    match table.iter().position(|t| t == s) {
        Some(i) => i as u32,
        None => {
            table.push(s.to_owned());
            (table.len() - 1) as u32
        }
    }
}

impl Policy {
    /// The policy as bundle bytes, recording `info`. Deterministic.
    pub fn to_bundle_bytes(&self, info: &BundleInfo) -> Result<Vec<u8>, Error> {
        let mut arrays = ArrayWriter {
            bytes: Vec::new(),
            table: Vec::new(),
        };
        let mut subs = Vec::with_capacity(self.sub_policies().len());
        for (k, s) in self.sub_policies().iter().enumerate() {
            let d = s.dataset();
            let metas = d.metas();
            let mut teachers = Vec::new();
            let mut primitives = Vec::new();
            let teacher_idx: Vec<u32> = metas
                .iter()
                .map(|m| intern(&mut teachers, &m.teacher))
                .collect();
            let primitive_idx: Vec<u32> = metas
                .iter()
                .map(|m| {
                    m.primitive
                        .as_deref()
                        .map_or(NO_PRIMITIVE, |p| intern(&mut primitives, p))
                })
                .collect();
            let p = format!("sub_policies/{k}/");
            arrays.u64s(format!("{p}id"), metas.iter().map(|m| m.id));
            arrays.f64s(format!("{p}observation"), d.observations());
            arrays.f64s(format!("{p}action"), d.actions());
            let scales: Vec<f64> = metas.iter().map(|m| m.critique_scale).collect();
            arrays.f64s(format!("{p}critique_scale"), &scales);
            arrays.u8s(
                format!("{p}source"),
                metas.iter().map(|m| source_code(m.source)),
            );
            arrays.u32s(format!("{p}teacher"), teacher_idx.into_iter());
            arrays.u32s(format!("{p}primitive"), primitive_idx.into_iter());
            let lwr = match s.model() {
                Model::Lwr(l) => Some(LwrParams {
                    bandwidth: l.bandwidth(),
                    truncation_tolerance: l.truncation_tolerance(),
                }),
                Model::Bc(_) => None,
            };
            subs.push(SubPolicyManifest {
                name: s.name().to_owned(),
                role: s.role(),
                method: s.method(),
                lwr,
                points: d.len(),
                support: *s.support(),
                teachers,
                primitives,
            });
        }
        let selector = match self.selector() {
            Selector::Single => SelectorManifest::Single,
            Selector::Fps(f) => SelectorManifest::Fps { fps: *f },
            Selector::Dwl(d) => SelectorManifest::Dwl { dwl: d.clone() },
        };
        let manifest = Manifest {
            format: "lfd-policy-bundle".into(),
            format_version: BUNDLE_FORMAT_VERSION,
            writer: Writer {
                crate_name: env!("CARGO_PKG_NAME").into(),
                crate_version: env!("CARGO_PKG_VERSION").into(),
            },
            policy_kind: Some(self.kind().as_str().to_owned()),
            task: TaskManifest {
                name: self.task_name().to_owned(),
                version: self.task_version(),
                observation: self.observation_spec().clone(),
                action: self.action_spec().clone(),
            },
            info: info.clone(),
            kernel: self.scales().clone(),
            selector,
            sub_policies: subs,
            arrays: arrays.table,
        };
        let json = serde_json::to_vec(&manifest).map_err(|e| Error::Manifest {
            reason: e.to_string(),
        })?;
        let mut out =
            Vec::with_capacity(HEADER_LEN + 16 + json.len() + arrays.bytes.len() + CHECKSUM_LEN);
        out.extend_from_slice(&BUNDLE_MAGIC);
        out.extend_from_slice(&BUNDLE_FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(json.len() as u64).to_le_bytes());
        out.extend_from_slice(&json);
        out.extend_from_slice(&(arrays.bytes.len() as u64).to_le_bytes());
        out.extend_from_slice(&arrays.bytes);
        let digest = Sha256::digest(&out);
        out.extend_from_slice(&digest);
        Ok(out)
    }
}

/// A cursor that reports truncation instead of panicking.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: u64, what: &'static str) -> Result<&'a [u8], Error> {
        let available = (self.bytes.len() - self.pos) as u64;
        if n > available {
            return Err(Error::Truncated {
                what,
                needed: n,
                available,
            });
        }
        let n = n as usize;
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u64(&mut self, what: &'static str) -> Result<u64, Error> {
        let mut b = [0u8; 8];
        b.copy_from_slice(self.take(8, what)?);
        Ok(u64::from_le_bytes(b))
    }
}

fn manifest_error(reason: String) -> Error {
    Error::Manifest { reason }
}

struct Arrays<'a> {
    bytes: &'a [u8],
    table: &'a [ArrayEntry],
}

impl<'a> Arrays<'a> {
    fn get(&self, name: &str, dtype: Dtype, count: usize) -> Result<&'a [u8], Error> {
        let e = self
            .table
            .iter()
            .find(|e| e.name == name)
            .ok_or_else(|| manifest_error(format!("array `{name}` is missing")))?;
        if e.dtype != dtype {
            return Err(manifest_error(format!(
                "array `{name}` has dtype {:?}, expected {dtype:?}",
                e.dtype
            )));
        }
        if e.count != count as u64 {
            return Err(manifest_error(format!(
                "array `{name}` has {} elements, expected {count}",
                e.count
            )));
        }
        let len = e.count.checked_mul(dtype.width() as u64);
        let end = len.and_then(|l| e.offset.checked_add(l));
        match end {
            Some(end) if end <= self.bytes.len() as u64 => {
                Ok(&self.bytes[e.offset as usize..end as usize])
            }
            _ => Err(manifest_error(format!(
                "array `{name}` lies outside the arrays section"
            ))),
        }
    }
    fn f64s(&self, name: &str, count: usize) -> Result<Vec<f64>, Error> {
        Ok(self
            .get(name, Dtype::F64, count)?
            .chunks_exact(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b.copy_from_slice(c);
                f64::from_le_bytes(b)
            })
            .collect())
    }
    fn u64s(&self, name: &str, count: usize) -> Result<Vec<u64>, Error> {
        Ok(self
            .get(name, Dtype::U64, count)?
            .chunks_exact(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b.copy_from_slice(c);
                u64::from_le_bytes(b)
            })
            .collect())
    }
    fn u32s(&self, name: &str, count: usize) -> Result<Vec<u32>, Error> {
        Ok(self
            .get(name, Dtype::U32, count)?
            .chunks_exact(4)
            .map(|c| {
                let mut b = [0u8; 4];
                b.copy_from_slice(c);
                u32::from_le_bytes(b)
            })
            .collect())
    }
}

impl PolicyBundle {
    /// Reads a bundle and checks it against what the caller runs: task name
    /// and version, observation and action specs, and (if given) robot
    /// profile.
    pub fn from_bytes(bytes: &[u8], check: &BundleCheck<'_>) -> Result<Self, Error> {
        let (manifest, arrays, sha256) = parse_verified(bytes)?;
        let task = check.task;
        if manifest.task.name != task.name() || manifest.task.version != task.version() {
            return Err(Error::TaskMismatch {
                expected_name: task.name().to_owned(),
                expected_version: task.version(),
                found_name: manifest.task.name.clone(),
                found_version: manifest.task.version,
            });
        }
        let spec_json = |v: &dyn erased::Json| v.json();
        if manifest.task.observation != task.observation_spec() {
            return Err(Error::SpecMismatch {
                what: "observation",
                expected: spec_json(&task.observation_spec()),
                found: spec_json(&manifest.task.observation),
            });
        }
        if manifest.task.action != task.action_spec() {
            return Err(Error::SpecMismatch {
                what: "action",
                expected: spec_json(&task.action_spec()),
                found: spec_json(&manifest.task.action),
            });
        }
        if let Some(expected) = check.robot_profile
            && manifest.info.robot_profile.as_deref() != Some(expected)
        {
            return Err(Error::RobotProfileMismatch {
                expected: expected.to_owned(),
                found: manifest
                    .info
                    .robot_profile
                    .clone()
                    .unwrap_or_else(|| "<none>".into()),
            });
        }
        build(manifest, arrays, sha256)
    }

    /// Reads a bundle checking only its integrity (magic, format version,
    /// checksum, manifest), not what it is for: for inspection tools.
    pub fn inspect(bytes: &[u8]) -> Result<Self, Error> {
        let (manifest, arrays, sha256) = parse_verified(bytes)?;
        build(manifest, arrays, sha256)
    }

    /// The manifest of a verified bundle, as JSON text (for display).
    pub fn manifest_json(bytes: &[u8]) -> Result<String, Error> {
        let (manifest, _, _) = parse_verified(bytes)?;
        serde_json::to_string_pretty(&manifest).map_err(|e| manifest_error(e.to_string()))
    }
}

mod erased {
    pub(super) trait Json {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> String {
            serde_json::to_string(self).unwrap_or_else(|e| format!("<unprintable: {e}>"))
        }
    }
}

fn parse_verified(bytes: &[u8]) -> Result<(Manifest, &[u8], String), Error> {
    let mut r = Reader { bytes, pos: 0 };
    let magic = r.take(8, "magic").map_err(|_| Error::NotABundle {
        found: bytes[..bytes.len().min(8)].to_vec(),
    })?;
    if magic != BUNDLE_MAGIC {
        return Err(Error::NotABundle {
            found: magic.to_vec(),
        });
    }
    let mut v = [0u8; 4];
    v.copy_from_slice(r.take(4, "format version")?);
    let version = u32::from_le_bytes(v);
    if !(BUNDLE_FORMAT_VERSION_MIN..=BUNDLE_FORMAT_VERSION).contains(&version) {
        return Err(Error::UnsupportedFormatVersion {
            found: version,
            supported: BUNDLE_FORMAT_VERSION,
        });
    }
    if bytes.len() < HEADER_LEN + CHECKSUM_LEN {
        return Err(Error::Truncated {
            what: "checksum",
            needed: CHECKSUM_LEN as u64,
            available: (bytes.len() - HEADER_LEN) as u64,
        });
    }
    let body_end = bytes.len() - CHECKSUM_LEN;
    let recorded = &bytes[body_end..];
    let computed = Sha256::digest(&bytes[..body_end]);
    if recorded != computed.as_slice() {
        return Err(Error::ChecksumMismatch {
            expected: format!("{:x}", sha2::digest::Output::<Sha256>::from_slice(recorded)),
            found: format!("{computed:x}"),
        });
    }
    let mut r = Reader {
        bytes: &bytes[..body_end],
        pos: HEADER_LEN,
    };
    let manifest_len = r.u64("manifest length")?;
    let json = r.take(manifest_len, "manifest")?;
    let arrays_len = r.u64("arrays length")?;
    let arrays = r.take(arrays_len, "arrays")?;
    if r.pos != body_end {
        return Err(manifest_error(format!(
            "{} unexpected bytes before the checksum",
            body_end - r.pos
        )));
    }
    // The kind first: a kind this build does not know says so, whatever
    // else of its manifest this build cannot parse.
    let value: serde_json::Value =
        serde_json::from_slice(json).map_err(|e| manifest_error(e.to_string()))?;
    match (version, value.get("policy_kind")) {
        (1, None) => {}
        (1, Some(_)) => {
            return Err(manifest_error(
                "format version 1 has no `policy_kind`".into(),
            ));
        }
        (_, None) => return Err(manifest_error("no `policy_kind`".into())),
        (_, Some(kind)) => {
            let kind = kind.as_str().unwrap_or_default();
            if PolicyKind::parse(kind).is_none() {
                return Err(Error::UnknownPolicyKind {
                    kind: kind.to_owned(),
                    known: PolicyKind::known(),
                });
            }
        }
    }
    let manifest: Manifest =
        serde_json::from_value(value).map_err(|e| manifest_error(e.to_string()))?;
    if manifest.format != "lfd-policy-bundle" || manifest.format_version != version {
        return Err(manifest_error(format!(
            "manifest names format `{}` v{}, header says v{version}",
            manifest.format, manifest.format_version
        )));
    }
    Ok((manifest, arrays, format!("{computed:x}")))
}

fn build(manifest: Manifest, arrays: &[u8], sha256: String) -> Result<PolicyBundle, Error> {
    let obs_dim = manifest.task.observation.len();
    let action_dim = manifest.task.action.len();
    manifest.kernel.validate()?;
    if manifest.kernel.dim() != obs_dim {
        return Err(Error::DimensionMismatch {
            what: "bundle kernel scales",
            expected: obs_dim,
            found: manifest.kernel.dim(),
        });
    }
    let table = Arrays {
        bytes: arrays,
        table: &manifest.arrays,
    };
    let mut subs = Vec::with_capacity(manifest.sub_policies.len());
    for (k, sm) in manifest.sub_policies.iter().enumerate() {
        let n = sm.points;
        let p = format!("sub_policies/{k}/");
        let ids = table.u64s(&format!("{p}id"), n)?;
        let obs = table.f64s(&format!("{p}observation"), n.saturating_mul(obs_dim))?;
        let actions = table.f64s(&format!("{p}action"), n.saturating_mul(action_dim))?;
        let scales = table.f64s(&format!("{p}critique_scale"), n)?;
        let sources = table.get(&format!("{p}source"), Dtype::U8, n)?;
        let teachers = table.u32s(&format!("{p}teacher"), n)?;
        let primitives = table.u32s(&format!("{p}primitive"), n)?;
        let mut dataset = Dataset::new(obs_dim, action_dim)?;
        for i in 0..n {
            let source = source_from_code(sources[i]).ok_or_else(|| {
                manifest_error(format!(
                    "{p}source[{i}] = {} is not a source kind",
                    sources[i]
                ))
            })?;
            let teacher = sm.teachers.get(teachers[i] as usize).ok_or_else(|| {
                manifest_error(format!("{p}teacher[{i}] indexes past the teacher table"))
            })?;
            let primitive = match primitives[i] {
                NO_PRIMITIVE => None,
                j => Some(
                    sm.primitives
                        .get(j as usize)
                        .ok_or_else(|| {
                            manifest_error(format!(
                                "{p}primitive[{i}] indexes past the primitive table"
                            ))
                        })?
                        .clone(),
                ),
            };
            let meta = PointMeta {
                id: ids[i],
                source,
                teacher: teacher.clone(),
                primitive,
                critique_scale: scales[i],
            };
            dataset.push(
                meta,
                &obs[i * obs_dim..(i + 1) * obs_dim],
                &actions[i * action_dim..(i + 1) * action_dim],
            )?;
        }
        sm.support.validate()?;
        let index = PointIndex::new(dataset, manifest.kernel.clone())?;
        let sub = match (sm.method, sm.lwr) {
            (Method::Lwr, Some(params)) => {
                check_bandwidth(params.bandwidth)?;
                check_tolerance(params.truncation_tolerance)?;
                SubPolicy::lwr(
                    &sm.name,
                    sm.role,
                    LwrPolicy::from_index(
                        index,
                        params.bandwidth,
                        params.truncation_tolerance,
                        sm.support,
                    ),
                )
            }
            (Method::BcNearest, None) => {
                SubPolicy::bc(&sm.name, sm.role, BcPolicy::from_index(index, sm.support))
            }
            (m, _) => {
                return Err(manifest_error(format!(
                    "sub-policy {k}: method {m:?} with mismatched parameters"
                )));
            }
        };
        subs.push(sub);
    }
    let declared = manifest
        .policy_kind
        .as_deref()
        .map_or(Some(PolicyKind::Lwr), PolicyKind::parse);
    let selector = match manifest.selector {
        SelectorManifest::Single => Selector::Single,
        SelectorManifest::Fps { fps } => Selector::Fps(fps),
        SelectorManifest::Dwl { dwl } => Selector::Dwl(dwl),
    };
    let policy = Policy::from_parts(
        manifest.task.name,
        manifest.task.version,
        manifest.task.observation,
        manifest.task.action,
        subs,
        selector,
    )?;
    if declared != Some(policy.kind()) {
        return Err(manifest_error(format!(
            "manifest says `{}` but holds a `{}` policy",
            manifest.policy_kind.as_deref().unwrap_or("lwr"),
            policy.kind()
        )));
    }
    Ok(PolicyBundle {
        policy,
        info: manifest.info,
        writer_crate_version: manifest.writer.crate_version,
        sha256,
    })
}
