//! The ball-interception study's summary figures over many executions, as
//! the thesis reports them: percent success (Tables 3.1 and 3.2, lines
//! 683-698) and the mean execution time over only those test starts that
//! every compared policy solved (Table 3.2; line 694: "only those runs in
//! which *all* policies were successful are compared").

use crate::state::TaskMetrics;

/// Percent of executions that intercepted the ball; `None` for no
/// executions.
pub fn success_percent(runs: &[TaskMetrics]) -> Option<f64> {
    if runs.is_empty() {
        return None;
    }
    let solved = runs.iter().filter(|m| m.success).count();
    // Counts of a study are far below 2^52: exact as f64.
    Some(100.0 * solved as f64 / runs.len() as f64)
}

/// Table 3.2's execution times for policies run from the same starts.
#[derive(Debug, Clone, PartialEq)]
pub struct CommonSuccessTimes {
    /// Starts every policy solved, each with a finite `execution_time_s`.
    pub starts_solved_by_all: usize,
    /// Starts every policy solved but where some execution carried no finite
    /// `execution_time_s` (metrics of another task): left out, and counted.
    pub starts_without_time: usize,
    /// Per policy, in the order given, the mean `execution_time_s` over the
    /// starts every policy solved; `None` when there is none.
    pub mean_execution_time_s: Option<Vec<f64>>,
}

/// Mean execution time per policy over the starts that all policies
/// solved; `per_start[i][p]` is policy `p`'s execution from start `i`, and
/// every start has the first start's number of policies (a start with
/// another number is not compared).
pub fn mean_time_where_all_succeeded<R: AsRef<[T]>, T: std::borrow::Borrow<TaskMetrics>>(
    per_start: &[R],
) -> CommonSuccessTimes {
    let policies = per_start.first().map_or(0, |s| s.as_ref().len());
    let mut sums = vec![0.0; policies];
    let mut solved = 0usize;
    let mut without_time = 0usize;
    for start in per_start {
        let start = start.as_ref();
        if start.len() != policies || !start.iter().all(|m| m.borrow().success) {
            continue;
        }
        let times: Option<Vec<f64>> = start
            .iter()
            .map(|m| m.borrow().get("execution_time_s").filter(|t| t.is_finite()))
            .collect();
        let Some(times) = times else {
            without_time += 1;
            continue;
        };
        for (sum, time) in sums.iter_mut().zip(times) {
            *sum += time;
        }
        solved += 1;
    }
    CommonSuccessTimes {
        starts_solved_by_all: solved,
        starts_without_time: without_time,
        mean_execution_time_s: (solved > 0)
            .then(|| sums.into_iter().map(|s| s / solved as f64).collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::Metric;

    fn run(success: bool, time_s: Option<f64>) -> TaskMetrics {
        TaskMetrics {
            success,
            metrics: time_s
                .map(|value| Metric {
                    name: "execution_time_s".into(),
                    value,
                })
                .into_iter()
                .collect(),
        }
    }

    #[test]
    fn success_percent_counts_interceptions() {
        assert_eq!(success_percent(&[]), None);
        let runs = [
            run(true, Some(1.0)),
            run(false, Some(3.0)),
            run(true, Some(2.0)),
            run(false, None),
        ];
        assert_eq!(success_percent(&runs), Some(50.0));
    }

    #[test]
    fn times_are_compared_only_where_every_policy_succeeded() {
        let a = [
            run(true, Some(2.0)),
            run(true, Some(1.0)),
            run(false, Some(9.0)),
        ];
        let b = [
            run(true, Some(4.0)),
            run(false, Some(9.0)),
            run(true, Some(1.0)),
        ];
        let c = [
            run(true, Some(3.0)),
            run(true, Some(5.0)),
            run(true, Some(1.0)),
        ];
        let per_start: Vec<[&TaskMetrics; 3]> = (0..3).map(|i| [&a[i], &b[i], &c[i]]).collect();
        let got = mean_time_where_all_succeeded(&per_start);
        assert_eq!(got.starts_solved_by_all, 1);
        assert_eq!(got.starts_without_time, 0);
        assert_eq!(got.mean_execution_time_s, Some(vec![2.0, 4.0, 3.0]));
        // No common success: no mean.
        let none = mean_time_where_all_succeeded(&per_start[1..]);
        assert_eq!(none.mean_execution_time_s, None);
        // A solved start without a time is counted, not averaged.
        let no_time = run(true, None);
        let nan_time = run(true, Some(f64::NAN));
        let got =
            mean_time_where_all_succeeded(&[[&a[0], &no_time], [&nan_time, &a[1]], [&a[0], &a[1]]]);
        assert_eq!(got.starts_solved_by_all, 1);
        assert_eq!(got.starts_without_time, 2);
        assert_eq!(got.mean_execution_time_s, Some(vec![2.0, 1.0]));
    }
}
