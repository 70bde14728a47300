//! The randomized family (`Case::Random`) in CI: 24 draws (seeds 9001–9024; never used while
//! building the estimator until stop 42's orientation choice, whose dev draws were 9001–9100),
//! both laws, and the optimal preset's plan feedback against the default's.
//! Not the family's figure — that is `kvs-sim sweep --cases random --laws tailored,optimal
//! --seeds 7001..7200` (`docs/estimator.md`) — but a guard that the pass rates do not fall
//! back, and that the optimal preset's plan feedback at 10 rad/s (`paper::FIG12_FEEDBACK`)
//! gains on the default's 5 rad/s.

use kvs_sim::suite::{grid, sweep, with_settings, Case, Law, RunRecord, Vision};

const SEEDS: std::ops::RangeInclusive<u64> = 9001..=9024;

/// Passed and judged runs of `law` with `settings` over [`SEEDS`] (infeasible draws are not
/// judged).
fn passes(law: Law, settings: &[&str]) -> (usize, usize) {
    let seeds: Vec<u64> = SEEDS.collect();
    let jobs = grid(&[Case::Random], &[law], &seeds);
    let settings: Vec<String> = settings.iter().map(|s| s.to_string()).collect();
    let records: Vec<RunRecord> = sweep(&jobs, &settings, None, Vision::Simulated, &|_| {})
        .unwrap()
        .into_iter()
        .map(|r| r.unwrap())
        .collect();
    let judged: Vec<_> = records.iter().filter(|r| r.judged).collect();
    (judged.iter().filter(|r| r.ok).count(), judged.len())
}

#[test]
fn the_family_passes_at_least_what_it_passed_and_each_change_gains() {
    // The setting must exist (a renamed key would make the comparison below vacuous).
    let base = Law::Optimal.config().unwrap();
    assert!(with_settings(&base, &["law.optimal.feedback=[25.0,10.0]".into()]).is_ok());

    let tailored = passes(Law::Tailored, &[]);
    let optimal = passes(Law::Optimal, &[]);
    let slow = passes(Law::Optimal, &["law.optimal.feedback=[25.0,10.0]"]);
    println!(
        "seeds 9001–9024: tailored {}/{}, optimal {}/{} ({} with the default's 5 rad/s plan \
         feedback)",
        tailored.0, tailored.1, optimal.0, optimal.1, slow.0
    );
    // Measured: tailored 11/23, optimal 13/23 (6 at 5 rad/s); before the presets' look-at task
    // 10 and 12, before the hold's let-go tailored 11. Those gains (6–8 of 198 draws on
    // 7001–7200) are within the noise of 23 draws, so only the floors are checked for them; the
    // plan feedback's (34 of 198) is not.
    assert!(tailored.0 >= 8, "tailored {tailored:?}");
    assert!(optimal.0 >= 10, "optimal {optimal:?}");
    assert!(
        optimal.0 > slow.0 + 2,
        "{optimal:?} against {slow:?} at 5 rad/s"
    );
}
