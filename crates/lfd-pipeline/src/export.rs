//! `export`: a training set and its fit to a policy bundle (`.lfdb`) of
//! the fit's policy kind ([`crate::kinds::policy_from_fit`]).
//!
//! The bundle's provenance lists the training set, the fit report, every
//! steps dataset and every annotation the training set was made from, each
//! with its SHA-256, and the software version; the bundle format itself
//! (magic, format version, manifest, arrays, checksum) is the policy core's.

use std::path::{Path, PathBuf};

use lfd_policy::{BundleInfo, PolicyBundle, PolicyKind, ProvenanceEntry};
use lfd_task::task_by_name;
use serde::Serialize;

use crate::files::{
    check_output, file_name, read_bytes, sha256_bytes, sha256_file, write_atomically,
};
use crate::fit::read_fit;
use crate::kinds::policy_from_fit;
use crate::trainset::TrainingSet;
use crate::{Error, SOFTWARE_VERSION};

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportReport {
    /// The bundle.
    pub out: PathBuf,
    /// Its checksum (the bundle's own SHA-256).
    pub sha256: String,
    /// Bytes.
    pub bytes: u64,
    /// Points.
    pub points: u64,
    /// The policy kind.
    pub policy: PolicyKind,
    /// Sub-policies (name and points), in the policy's order.
    pub sub_policies: Vec<(String, u64)>,
    /// Bandwidth of the whole training set (0 for `bc`).
    pub bandwidth: f64,
    /// Provenance recorded.
    pub provenance: Vec<ProvenanceEntry>,
}

/// The provenance of a bundle made from this training set and fit.
pub fn provenance(
    set: &TrainingSet,
    train: &Path,
    train_sha256: &str,
    fit: &Path,
) -> Result<Vec<ProvenanceEntry>, Error> {
    let mut out = vec![
        ProvenanceEntry {
            name: format!("training_set:{}", file_name(train)),
            sha256: train_sha256.to_owned(),
        },
        ProvenanceEntry {
            name: format!("fit:{}", file_name(fit)),
            sha256: sha256_file(fit)?,
        },
    ];
    for d in &set.manifest.datasets {
        out.push(ProvenanceEntry {
            name: format!("dataset:{}", d.name),
            sha256: d.sha256.clone(),
        });
    }
    for a in &set.manifest.annotations {
        out.push(ProvenanceEntry {
            name: format!("annotation:{}", a.name),
            sha256: a.sha256.clone(),
        });
    }
    if let Some(ops) = &set.manifest.operator_set {
        out.push(ProvenanceEntry {
            name: format!("operator_set:{}", ops.name),
            sha256: ops.sha256.clone(),
        });
    }
    Ok(out)
}

/// Runs `export`. `robot_profile` is recorded when given (the runtime then
/// refuses the bundle on another profile). `weights_from`, for a `dwl`
/// policy, is the bundle whose learned source weights the new one keeps
/// ([`carry_dwl_weights`]): a refit after feedback re-derives the policies
/// with the weights learned so far (Algorithm 6, line 18), not from 1.
pub fn export(
    train: &Path,
    fit_path: &Path,
    out: &Path,
    robot_profile: Option<&str>,
    weights_from: Option<&Path>,
) -> Result<ExportReport, Error> {
    let mut inputs = vec![train, fit_path];
    inputs.extend(weights_from);
    check_output(out, &inputs)?;
    let train_bytes = read_bytes(train)?;
    let train_sha = sha256_bytes(&train_bytes);
    let fit = read_fit(fit_path)?;
    if fit.training_set.sha256 != train_sha {
        return Err(Error::Mismatch {
            path: fit_path.to_path_buf(),
            reason: format!(
                "this fit is of training set {} (sha256 {}), but {} hashes to {}: run `lfd fit` on it again",
                fit.training_set.name,
                fit.training_set.sha256,
                train.display(),
                train_sha
            ),
        });
    }
    let set = TrainingSet::read(train)?;
    let task = task_by_name(&set.manifest.task.name).map_err(|source| Error::Task {
        path: train.to_path_buf(),
        source,
    })?;
    if task.version() != set.manifest.task.version {
        return Err(Error::Mismatch {
            path: train.to_path_buf(),
            reason: format!(
                "training set is for task `{}` v{}, this build has v{}",
                set.manifest.task.name,
                set.manifest.task.version,
                task.version()
            ),
        });
    }
    let mut policy = policy_from_fit(&set, &fit, task.as_ref(), train, fit_path)?;
    let mut info = BundleInfo {
        software_version: SOFTWARE_VERSION.to_owned(),
        robot_profile: robot_profile.map(str::to_owned),
        provenance: provenance(&set, train, &train_sha, fit_path)?,
        dwl_history: Vec::new(),
    };
    if let Some(from) = weights_from {
        let old = read_bundle(from)?;
        carry_dwl_weights(&mut policy, &old.policy, from)?;
        info.dwl_history = old.info.dwl_history;
        info.provenance.push(ProvenanceEntry {
            name: format!("dwl_weights_from:{}", file_name(from)),
            sha256: sha256_file(from)?,
        });
    }
    let bytes = policy
        .to_bundle_bytes(&info)
        .map_err(|e| Error::policy(out, "writing the bundle", e))?;
    // Read it back as a runtime would before putting it in place.
    let back = PolicyBundle::from_bytes(
        &bytes,
        &lfd_policy::BundleCheck {
            task: task.as_ref(),
            robot_profile,
        },
    )
    .map_err(|e| Error::policy(out, "reading the bundle back", e))?;
    write_atomically(out, &bytes)?;
    Ok(ExportReport {
        out: out.to_path_buf(),
        sha256: back.sha256,
        bytes: bytes.len() as u64,
        points: set.dataset.len() as u64,
        policy: policy.kind(),
        sub_policies: policy
            .sub_policies()
            .iter()
            .map(|s| (s.name().to_owned(), s.dataset().len() as u64))
            .collect(),
        bandwidth: fit.bandwidth,
        provenance: info.provenance,
    })
}

/// Gives `policy` (a `dwl` policy) the learned source weights and reward
/// baseline of `old` (the `dwl` bundle at `old_path`), by source name: a
/// source `old` has keeps its log weight, a source new to this policy
/// starts at weight 1 (log 0, Algorithm 6 line 2: every source starts at
/// 1). The selection parameters stay the new fit's.
pub fn carry_dwl_weights(
    policy: &mut lfd_policy::Policy,
    old: &lfd_policy::Policy,
    old_path: &Path,
) -> Result<(), Error> {
    let (lfd_policy::Selector::Dwl(new), lfd_policy::Selector::Dwl(from)) =
        (policy.selector().clone(), old.selector())
    else {
        return Err(Error::bad(
            old_path,
            format!(
                "source weights pass only from a `dwl` bundle to a `dwl` policy (this is a `{}` \
                 bundle, the new policy is `{}`)",
                old.kind(),
                policy.kind()
            ),
        ));
    };
    let old_names: Vec<&str> = old.sub_policies().iter().map(|s| s.name()).collect();
    let mut carried = new;
    for (i, sub) in policy.sub_policies().iter().enumerate() {
        carried.log_weights[i] = old_names
            .iter()
            .position(|n| *n == sub.name())
            .map_or(0.0, |j| from.log_weights[j]);
    }
    carried.baseline = from.baseline;
    policy
        .set_dwl(carried)
        .map_err(|e| Error::policy(old_path, "carrying the DWL weights", e))
}

/// Reads a bundle, checking its checksum, format version and that this
/// build has its task at the same version and specs.
pub fn read_bundle(path: &Path) -> Result<PolicyBundle, Error> {
    let bytes = read_bytes(path)?;
    let manifest = PolicyBundle::manifest_json(&bytes)
        .map_err(|e| Error::policy(path, "reading the bundle", e))?;
    let task_name = serde_json::from_str::<serde_json::Value>(&manifest)
        .ok()
        .and_then(|v| v.get("task")?.get("name")?.as_str().map(str::to_owned))
        .ok_or_else(|| Error::bad(path, "bundle manifest names no task"))?;
    let task = task_by_name(&task_name).map_err(|source| Error::Task {
        path: path.to_path_buf(),
        source,
    })?;
    PolicyBundle::from_bytes(
        &bytes,
        &lfd_policy::BundleCheck {
            task: task.as_ref(),
            robot_profile: None,
        },
    )
    .map_err(|e| Error::policy(path, "reading the bundle", e))
}

impl std::fmt::Display for ExportReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "bundle {} ({} policy, {} bytes, {} points, bandwidth {:.5})",
            self.out.display(),
            self.policy,
            self.bytes,
            self.points,
            self.bandwidth
        )?;
        if self.sub_policies.len() > 1 {
            for (name, points) in &self.sub_policies {
                writeln!(f, "  sub-policy {name}: {points} points")?;
            }
        }
        writeln!(f, "  sha256 {}", self.sha256)?;
        for p in &self.provenance {
            writeln!(f, "  from {} {}", p.name, p.sha256)?;
        }
        Ok(())
    }
}
