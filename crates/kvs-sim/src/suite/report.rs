//! Sweep summaries: per case and law, how many seeds passed, the median and worst of each
//! measure, and which criteria failed; and the Markdown table of them.

use std::collections::BTreeMap;

use super::{Case, Law, Robot, RunRecord};

/// The runs of one case and law.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// The arm.
    pub robot: Robot,
    /// The case.
    pub case: Case,
    /// The law (a shipped law's name, or a user's controller's).
    pub law: String,
    /// Runs that passed.
    pub ok: usize,
    /// Runs judged (long enough for the criteria and feasible: [`RunRecord::judged`]).
    pub judged: usize,
    /// Drawn runs a rigid arm could not follow ([`RunRecord::infeasible`]).
    pub infeasible: usize,
    /// Runs.
    pub runs: usize,
    /// Wilson score 95 % interval of the pass rate over the judged runs.
    pub pass_interval: [f64; 2],
    /// Time to 5 mm after engagement (s): median, worst (NaN counts as worst).
    pub time_to_5mm: [f64; 2],
    /// Steady RMS position error (mm): median, worst.
    pub rms_mm: [f64; 2],
    /// Steady RMS orientation error (°): median, worst.
    pub rms_deg: [f64; 2],
    /// Largest 1 ms torque step over the limit: median, worst.
    pub max_step: [f64; 2],
    /// Peak requested torque ratio: median, worst.
    pub peak_requested: [f64; 2],
    /// Estimator restarts: median, worst.
    pub restarts: [f64; 2],
    /// Ticks with a joint over its velocity limit: median, worst.
    pub velocity_over: [f64; 2],
    /// Time out of view after engagement (s): median, worst.
    pub out_of_view: [f64; 2],
    /// Failed criteria and on how many seeds each failed.
    pub failed: BTreeMap<&'static str, usize>,
    /// The seeds that failed.
    pub failed_seeds: Vec<u64>,
}

/// The Wilson score interval of a proportion `k / n` at 95 % (z = 1.96): unlike the normal
/// approximation it stays in [0, 1] and is honest at 0/n and n/n (48/48 gives [0.926, 1]).
pub fn wilson_interval(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (k, n, z) = (k as f64, n as f64, 1.959_963_984_540_054);
    let p = k / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Median and worst (largest; NaN is the worst) of `xs`.
fn median_worst(mut xs: Vec<f64>) -> [f64; 2] {
    if xs.is_empty() {
        return [f64::NAN; 2];
    }
    // NaN sorts last: it is the worst.
    xs.sort_by(|a, b| a.total_cmp(b));
    let worst = if xs.iter().any(|x| x.is_nan()) {
        f64::NAN
    } else {
        xs[xs.len() - 1]
    };
    let n = xs.len();
    let med = if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    };
    [med, worst]
}

/// One [`Summary`] per case and law present in `records`, in case then law order.
pub fn summarize(records: &[RunRecord]) -> Vec<Summary> {
    // Shipped laws in their order, then the others by name.
    let rank = |l: &str| {
        Law::ALL
            .iter()
            .position(|x| x.name() == l)
            .unwrap_or(Law::ALL.len())
    };
    let mut groups: BTreeMap<(Robot, Case, usize, String), Vec<&RunRecord>> = BTreeMap::new();
    for r in records {
        groups
            .entry((r.robot, r.case, rank(&r.law), r.law.clone()))
            .or_default()
            .push(r);
    }
    groups
        .into_iter()
        .map(|((robot, case, _, law), rs)| {
            let col = |f: fn(&RunRecord) -> f64| median_worst(rs.iter().map(|r| f(r)).collect());
            let mut failed = BTreeMap::new();
            for r in &rs {
                for f in &r.failed {
                    *failed.entry(*f).or_insert(0) += 1;
                }
            }
            let ok = rs.iter().filter(|r| r.ok).count();
            let judged = rs.iter().filter(|r| r.judged).count();
            let infeasible = rs.iter().filter(|r| r.infeasible).count();
            Summary {
                robot,
                case,
                law,
                ok,
                judged,
                infeasible,
                runs: rs.len(),
                pass_interval: wilson_interval(ok, judged),
                time_to_5mm: col(|r| r.time_to_5mm),
                rms_mm: col(|r| r.rms_mm),
                rms_deg: col(|r| r.rms_deg),
                max_step: col(|r| r.max_step),
                peak_requested: col(|r| r.peak_requested),
                restarts: col(|r| r.restarts as f64),
                velocity_over: col(|r| r.velocity_over_ticks as f64),
                out_of_view: col(|r| r.out_of_view_engaged),
                failed,
                failed_seeds: rs.iter().filter(|r| !r.ok).map(|r| r.seed).collect(),
            }
        })
        .collect()
}

impl Summary {
    /// The row's name: the case, prefixed by the arm when it is not the M-16iB (`ur10/nominal`).
    pub fn name(&self) -> String {
        match self.robot {
            Robot::M16ib => self.case.name().to_string(),
            r => format!("{}/{}", r.name(), self.case.name()),
        }
    }
}

fn pair(x: [f64; 2], digits: usize) -> String {
    let f = |v: f64| {
        if v.is_nan() {
            "–".to_string()
        } else {
            format!("{v:.digits$}")
        }
    };
    format!("{} / {}", f(x[0]), f(x[1]))
}

/// The Markdown table of `summaries`: one row per case and law, median / worst of each measure.
pub fn markdown_table(summaries: &[Summary]) -> String {
    let mut s = String::from(
        "| case | law | ok | t→5 mm (s) | RMS (mm) | RMS (°) | 1 ms step / τ̄ | peak τ_req / τ̄ | ticks over v̄ | restarts | out of view (s) | failed (seeds) |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for m in summaries {
        let failed = if m.failed.is_empty() {
            String::new()
        } else {
            let crit: Vec<String> = m.failed.iter().map(|(k, n)| format!("{k} ×{n}")).collect();
            let seeds: Vec<String> = m.failed_seeds.iter().map(u64::to_string).collect();
            format!("{} (seeds {})", crit.join(", "), seeds.join(" "))
        };
        let not_judged = match (m.runs - m.judged - m.infeasible, m.infeasible) {
            (0, 0) => String::new(),
            (0, i) => format!(", {i} infeasible"),
            (k, 0) => format!(", {k} not judged"),
            (k, i) => format!(", {k} not judged, {i} infeasible"),
        };
        s.push_str(&format!(
            "| {} | {} | {}/{} [{:.2}, {:.2}]{} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            m.name(),
            m.law,
            m.ok,
            m.judged,
            m.pass_interval[0],
            m.pass_interval[1],
            not_judged,
            pair(m.time_to_5mm, 2),
            pair(m.rms_mm, 2),
            pair(m.rms_deg, 2),
            pair(m.max_step, 2),
            pair(m.peak_requested, 2),
            pair(m.velocity_over, 0),
            pair(m.restarts, 0),
            pair(m.out_of_view, 2),
            failed
        ));
    }
    s.push_str(
        "\nEach cell: median / worst over the seeds; ok: passed / judged runs [Wilson 95 % \
         interval of the pass rate]; out of view: after engagement.\n",
    );
    s
}

#[cfg(test)]
mod tests {
    use super::{median_worst, wilson_interval};

    /// Against the closed form's textbook values (Wilson 1927; Newcombe 1998, table I).
    #[test]
    fn wilson_interval_matches_the_tables() {
        let close =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 5e-4 && (a[1] - b[1]).abs() < 5e-4;
        // Newcombe's examples: 81/263 → [0.2553, 0.3662], 15/148 → [0.0624, 0.1605],
        // 0/20 → [0, 0.1611], 1/29 → [0.0061, 0.1718].
        assert!(
            close(wilson_interval(81, 263), [0.2553, 0.3662]),
            "{:?}",
            wilson_interval(81, 263)
        );
        assert!(close(wilson_interval(15, 148), [0.0624, 0.1605]));
        assert!(close(wilson_interval(0, 20), [0.0, 0.1611]));
        assert!(close(wilson_interval(1, 29), [0.0061, 0.1718]));
        assert_eq!(wilson_interval(3, 0), [0.0, 1.0]);
        let all = wilson_interval(48, 48);
        assert!(close(all, [0.9259, 1.0]), "{all:?}");
    }

    #[test]
    fn median_and_worst() {
        assert_eq!(median_worst(vec![3.0, 1.0, 2.0]), [2.0, 3.0]);
        assert_eq!(median_worst(vec![4.0, 1.0, 2.0, 3.0]), [2.5, 4.0]);
        let m = median_worst(vec![1.0, f64::NAN, 2.0]);
        assert_eq!(m[0], 2.0);
        assert!(m[1].is_nan());
    }
}
