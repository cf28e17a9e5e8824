//! Deterministic synthetic datasets for tests, benchmarks and fixtures.
//!
//! Pure functions of their arguments (a seeded SplitMix64 stream, no clock),
//! so a benchmark, a fixture generator and a freshness test that call them
//! with the same arguments get the same points bit for bit.

use lfd_task::{Positioning, RobotState, Task, TaskContext, wrap_angle};

use crate::{Dataset, Error, PointMeta, SourceKind};

/// A small deterministic random stream (SplitMix64).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A stream from this seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

/// `points` points along smooth random trajectories in an `obs_dim`-D
/// observation space (values roughly in [-3, 3]), with 2-D actions that are
/// a smooth function of the observation plus 1 % noise. Every 50th step
/// repeats the previous observation (a paused robot), so the data hold
/// exact duplicates. Trajectories are 300 steps long; ids are 0..points.
pub fn trajectory_dataset(points: usize, obs_dim: usize, seed: u64) -> Result<Dataset, Error> {
    let mut rng = SplitMix64::new(seed);
    let mut d = Dataset::new(obs_dim, 2)?;
    let mut z = vec![0.0; obs_dim];
    let mut phase = vec![0.0; obs_dim];
    let mut freq = vec![0.0; obs_dim];
    let mut offset = vec![0.0; obs_dim];
    let mut id = 0u64;
    while d.len() < points {
        for j in 0..obs_dim {
            phase[j] = rng.range(0.0, std::f64::consts::TAU);
            freq[j] = rng.range(0.3, 1.5);
            offset[j] = rng.range(-1.5, 1.5);
        }
        for step in 0..300 {
            if d.len() >= points {
                break;
            }
            if step % 50 != 49 {
                let t = step as f64 / 30.0;
                for j in 0..obs_dim {
                    z[j] = offset[j] + 1.5 * (freq[j] * t + phase[j]).sin();
                }
            }
            let a0 = (1.3 * z[0]).sin() + 0.4 * z[1 % obs_dim] + 0.01 * rng.range(-1.0, 1.0);
            let a1 = (0.7 * z[obs_dim - 1]).cos() - 0.3 * z[0] * z[(obs_dim / 2) % obs_dim]
                + 0.01 * rng.range(-1.0, 1.0);
            let meta = PointMeta::new(id, SourceKind::Demonstration, "synthetic");
            d.push(meta, &z, &[a0, a1])?;
            id += 1;
        }
    }
    Ok(d)
}

/// Queries near the data of `dataset`: each is a data point moved by up to
/// `spread` of every dimension's range (uniformly), so most are supported
/// and some fall between trajectories.
pub fn queries_near(dataset: &Dataset, count: usize, spread: f64, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(seed);
    let dim = dataset.obs_dim();
    let mut lo = vec![f64::INFINITY; dim];
    let mut hi = vec![f64::NEG_INFINITY; dim];
    for row in dataset.observations().chunks_exact(dim) {
        for j in 0..dim {
            lo[j] = lo[j].min(row[j]);
            hi[j] = hi[j].max(row[j]);
        }
    }
    (0..count)
        .map(|_| {
            let i = (rng.next_u64() % dataset.len().max(1) as u64) as usize;
            let base = dataset.observation(i.min(dataset.len().saturating_sub(1)));
            (0..dim)
                .map(|j| base[j] + spread * (hi[j] - lo[j]) * rng.range(-1.0, 1.0))
                .collect()
        })
        .collect()
}

/// Demonstrations of the positioning task by a simple, slightly noisy
/// go-to-goal controller (unicycle kinematics at 30 Hz, `steps` steps per
/// goal), observed through `task`'s own observation function. The goal
/// poses are `(x_m, y_m, theta_rad)`; every demonstration starts at the
/// origin facing +x. The teacher is named `synthetic-teacher`.
pub fn positioning_demonstrations(
    task: &Positioning,
    goals: &[(f64, f64, f64)],
    steps: usize,
    seed: u64,
) -> Result<Dataset, Error> {
    let mut rng = SplitMix64::new(seed);
    let spec = task.action_spec();
    let dt = spec.control_period_s;
    let mut d = Dataset::new(task.obs_dim(), spec.len())?;
    let mut id = 0u64;
    for (g, &(gx, gy, gth)) in goals.iter().enumerate() {
        let context = TaskContext::goal_pose(gx, gy, gth);
        let (mut x, mut y, mut th, mut v, mut w) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for _ in 0..steps {
            let state = RobotState::from_pose(x, y, th, v, w);
            let z = task
                .observation(&state, &context)
                .map_err(|e| Error::Manifest {
                    reason: e.to_string(),
                })?;
            let dist = z[0].sqrt();
            let bearing = z[1];
            // Drive toward the goal, then turn to its heading near it.
            let blend = (dist / 0.5).min(1.0);
            let target_v = (0.8 * dist).min(1.0) * bearing.cos().max(0.0);
            let target_w = blend * 1.5 * bearing + (1.0 - blend) * 1.2 * wrap_angle(gth - th);
            let mut a = [
                target_v + 0.02 * rng.range(-1.0, 1.0),
                target_w + 0.02 * rng.range(-1.0, 1.0),
            ];
            spec.clamp(&mut a);
            d.push(
                PointMeta::new(id, SourceKind::Demonstration, "synthetic-teacher")
                    .with_primitive(&format!("goal-{g}")),
                &z,
                &a,
            )?;
            id += 1;
            v = a[0];
            w = a[1];
            x += v * th.cos() * dt;
            y += v * th.sin() * dt;
            th = wrap_angle(th + w * dt);
        }
    }
    Ok(d)
}
