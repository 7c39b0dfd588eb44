//! `serp-experiments barn` through the library: the output files' formats, an easy world
//! driven to the goal without a collision, results that do not depend on the job count, and
//! the motion guard keeping a Jackal off a post it used to spin into.

use indicatif::ProgressBar;
use serp_experiments::barn::data::parse_runs;
use serp_experiments::barn::jackal::JackalProfile;
use serp_experiments::barn::runs::{self, Config, Results};
use serp_experiments::barn::{Benchmark, Files, output};

fn run(worlds: &[usize], runs: usize, jobs: usize) -> (Benchmark, Results) {
    run_seeded(worlds, runs, jobs, 7)
}

fn run_seeded(worlds: &[usize], runs: usize, jobs: usize, seed: u64) -> (Benchmark, Results) {
    let bench = Benchmark::load(&Files::default()).unwrap();
    let config = Config {
        worlds: worlds.to_vec(),
        runs,
        seed,
        jobs,
        profile: JackalProfile::default(),
    };
    let results = runs::run(&config, &bench, &ProgressBar::hidden());
    (bench, results)
}

#[test]
fn the_outputs_follow_their_formats_and_an_easy_world_is_reached() {
    let (bench, results) = run(&[1, 2], 1, 1);
    let dir = tempfile::tempdir().unwrap();
    output::write(&results, &bench, dir.path()).unwrap();

    let text = std::fs::read_to_string(dir.path().join(output::RESULTS)).unwrap();
    let data: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(data.len(), 2);
    assert!(
        data.iter().all(|l| l.split_whitespace().count() == 6),
        "{text}"
    );
    let lines = parse_runs("results.txt", &text).unwrap();
    let easy = lines.iter().find(|r| r.world == 1).unwrap();
    assert!(easy.success && !easy.collided && !easy.timeout, "{easy:?}");
    assert!(easy.time_s > 0.0 && (0.125..=0.5).contains(&easy.metric));

    for world in [1, 2] {
        let path = dir.path().join(format!("traj/world_{world}_0.txt"));
        let rows: Vec<Vec<f64>> = std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| l.split_whitespace().map(|f| f.parse().unwrap()).collect())
            .collect();
        assert!(rows.len() > 20 && rows.iter().all(|r| r.len() == 4));
        assert_eq!(rows[0][0], 0.0);
        assert!(
            rows.windows(2)
                .all(|w| w[1][0] > w[0][0] && w[1][0] - w[0][0] <= 0.1 + 1e-9)
        );
    }

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join(output::JSON)).unwrap())
            .unwrap();
    for key in [
        "worlds", "runs", "seed", "jobs", "profile", "all", "test", "outcomes", "wall_s",
    ] {
        assert!(json.get(key).is_some(), "summary.json has no {key}");
    }
    for key in ["runs", "score", "success", "collision", "timeout"] {
        assert!(json["all"]["serp"].get(key).is_some(), "no all.serp.{key}");
    }
    assert!(json["test"]["serp"].is_null(), "no test world was run");
    assert!(
        std::fs::read_to_string(dir.path().join(output::MARKDOWN))
            .unwrap()
            .contains("DWA")
    );
    let png = std::fs::read(dir.path().join(output::PLOT)).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn results_do_not_depend_on_the_job_count() {
    let (_, one) = run(&[2, 3], 2, 1);
    let (_, two) = run(&[2, 3], 2, 2);
    let lines = |r: &Results| r.lines().map(ToString::to_string).collect::<Vec<_>>();
    assert_eq!(lines(&one), lines(&two));
    for (a, b) in one.outcomes.iter().zip(&two.outcomes) {
        assert_eq!(a.trajectory, b.trajectory);
    }
    let trajectories = |r: &Results| {
        r.outcomes
            .iter()
            .map(|o| o.trajectory.clone())
            .collect::<Vec<_>>()
    };
    let runs_differ = trajectories(&one).chunks(2).all(|w| w[0] != w[1]);
    assert!(
        runs_differ,
        "runs of a world draw their own start and noise"
    );
}

#[test]
fn the_guard_keeps_the_jackal_off_the_post_it_spun_into() {
    // World 280, seed 1: before the motion guard the MPC spun the Jackal on the spot beside
    // a post, each plan claiming 5 cm to spare, and its corner touched the post at 6.6 s.
    let (_, results) = run_seeded(&[280], 1, 1, 1);
    let outcome = &results.outcomes[0];
    assert!(!outcome.run.collided, "{outcome:?}");
    assert!(
        outcome.guard_stops > 0,
        "the guard never braked: {outcome:?}"
    );
    assert!(outcome.min_clearance > 0.0, "{outcome:?}");
}
