//! Recompute only what changed.
//!
//! A step is a unit of work with named inputs (files), parameters (JSON) and
//! outputs (files). Its key is the SHA-256 of the software version, the
//! step kind, the parameters and every input's SHA-256 ([`crate::STAMP_VERSION`]). After a step runs,
//! a stamp (`<out_dir>/.stamps/<step id>.json`) records the key and every
//! output's SHA-256. A later run skips the step when its stamp has the same
//! key and every output is still there with the recorded hash; otherwise it
//! runs again (a deleted or edited output is remade).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::files::{sha256_bytes, sha256_file, write_atomically};
use crate::{Error, STAMP_VERSION};

/// What a stamp records.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stamp {
    /// Step id.
    pub step: String,
    /// Step kind.
    pub kind: String,
    /// The key (hash of software, kind, parameters, inputs).
    pub key: String,
    /// Software version.
    pub software: String,
    /// Inputs: file name and hash.
    pub inputs: Vec<(String, String)>,
    /// Outputs: path relative to the output directory, and hash.
    pub outputs: Vec<(String, String)>,
}

/// One step to run or skip.
#[derive(Debug, Clone)]
pub struct Step<'a> {
    /// Unique id within the pipeline (`feedback/run-007/apply`).
    pub id: String,
    /// Kind (`apply`).
    pub kind: &'static str,
    /// Parameters.
    pub params: serde_json::Value,
    /// Input files.
    pub inputs: &'a [PathBuf],
}

/// The step cache of one output directory. Shared by threads.
#[derive(Debug)]
pub struct Cache {
    out_dir: PathBuf,
    hashes: Mutex<HashMap<PathBuf, String>>,
    counts: Mutex<(u64, u64)>,
    /// Steps computed, by stage (the step id's first segment).
    ran_by_stage: Mutex<BTreeMap<String, u64>>,
    /// Steps computed and their seconds, by step kind.
    seconds_by_kind: Mutex<BTreeMap<&'static str, (u64, f64)>>,
}

impl Cache {
    /// The cache of `out_dir`.
    pub fn new(out_dir: &Path) -> Self {
        Self {
            out_dir: out_dir.to_path_buf(),
            hashes: Mutex::new(HashMap::new()),
            counts: Mutex::new((0, 0)),
            ran_by_stage: Mutex::new(BTreeMap::new()),
            seconds_by_kind: Mutex::new(BTreeMap::new()),
        }
    }

    /// The output directory.
    pub fn out_dir(&self) -> &Path {
        &self.out_dir
    }

    /// Steps (run, skipped) so far.
    pub fn counts(&self) -> (u64, u64) {
        self.counts.lock().map_or((0, 0), |c| *c)
    }

    /// Steps computed so far, by stage.
    pub fn ran_by_stage(&self) -> BTreeMap<String, u64> {
        self.ran_by_stage
            .lock()
            .map_or_else(|_| BTreeMap::new(), |m| m.clone())
    }

    /// Steps computed so far and the seconds they took, by step kind.
    pub fn seconds_by_kind(&self) -> BTreeMap<&'static str, (u64, f64)> {
        self.seconds_by_kind
            .lock()
            .map_or_else(|_| BTreeMap::new(), |m| m.clone())
    }

    /// SHA-256 of a file, remembered for this run (outputs of steps are
    /// hashed once, when made).
    pub fn hash(&self, path: &Path) -> Result<String, Error> {
        if let Ok(map) = self.hashes.lock()
            && let Some(h) = map.get(path)
        {
            return Ok(h.clone());
        }
        let h = sha256_file(path)?;
        if let Ok(mut map) = self.hashes.lock() {
            map.insert(path.to_path_buf(), h.clone());
        }
        Ok(h)
    }

    fn forget(&self, path: &Path) {
        if let Ok(mut map) = self.hashes.lock() {
            map.remove(path);
        }
    }

    fn stamp_path(&self, id: &str) -> PathBuf {
        self.out_dir
            .join(".stamps")
            .join(format!("{}.json", id.replace('/', "__")))
    }

    fn relative(&self, p: &Path) -> String {
        p.strip_prefix(&self.out_dir)
            .unwrap_or(p)
            .display()
            .to_string()
    }

    /// Runs `compute` unless the step's stamp shows its outputs are up to
    /// date. `compute` returns the output files it wrote. Returns the
    /// outputs (from the stamp when skipped) and whether the step ran.
    pub fn run(
        &self,
        step: &Step<'_>,
        compute: impl FnOnce() -> Result<Vec<PathBuf>, Error>,
    ) -> Result<(Vec<PathBuf>, bool), Error> {
        let mut inputs = Vec::with_capacity(step.inputs.len());
        for p in step.inputs {
            inputs.push((crate::files::file_name(p), self.hash(p)?));
        }
        let key_doc = serde_json::json!({
            "software": STAMP_VERSION,
            "kind": step.kind,
            "params": step.params,
            "inputs": inputs,
        });
        let key = sha256_bytes(key_doc.to_string().as_bytes());
        let stamp_path = self.stamp_path(&step.id);
        if let Some(outputs) = self.fresh(&stamp_path, &key) {
            if let Ok(mut c) = self.counts.lock() {
                c.1 += 1;
            }
            return Ok((outputs, false));
        }
        // Stale: the old stamp goes first, so a crash mid-step cannot leave
        // a stamp vouching for half-updated outputs.
        if stamp_path.exists() {
            std::fs::remove_file(&stamp_path)
                .map_err(|e| Error::io(&stamp_path, "remove stale stamp", e))?;
        }
        let started = std::time::Instant::now();
        let outputs = compute()?;
        let seconds = started.elapsed().as_secs_f64();
        if let Ok(mut m) = self.seconds_by_kind.lock() {
            let e = m.entry(step.kind).or_insert((0, 0.0));
            e.0 += 1;
            e.1 += seconds;
        }
        let mut recorded = Vec::with_capacity(outputs.len());
        for o in &outputs {
            self.forget(o);
            recorded.push((self.relative(o), self.hash(o)?));
        }
        let stamp = Stamp {
            step: step.id.clone(),
            kind: step.kind.to_owned(),
            key,
            software: STAMP_VERSION.to_owned(),
            inputs,
            outputs: recorded,
        };
        let mut text = serde_json::to_string_pretty(&stamp)
            .map_err(|e| Error::bad(&stamp_path, e.to_string()))?;
        text.push('\n');
        write_atomically(&stamp_path, text.as_bytes())?;
        if let Ok(mut c) = self.counts.lock() {
            c.0 += 1;
        }
        if let Ok(mut m) = self.ran_by_stage.lock() {
            let stage = step.id.split('/').next().unwrap_or_default();
            *m.entry(stage.to_owned()).or_insert(0) += 1;
        }
        Ok((outputs, true))
    }

    /// The outputs of a fresh stamp, or `None`.
    fn fresh(&self, stamp_path: &Path, key: &str) -> Option<Vec<PathBuf>> {
        let text = std::fs::read_to_string(stamp_path).ok()?;
        let stamp: Stamp = serde_json::from_str(&text).ok()?;
        if stamp.key != key {
            return None;
        }
        let mut outputs = Vec::with_capacity(stamp.outputs.len());
        for (rel, hash) in &stamp.outputs {
            let p = self.out_dir.join(rel);
            let h = sha256_file(&p).ok()?;
            if &h != hash {
                return None;
            }
            if let Ok(mut map) = self.hashes.lock() {
                map.insert(p.clone(), h);
            }
            outputs.push(p);
        }
        Some(outputs)
    }
}
