//! A tiny run end to end: the door with P* from a 2³ grid, frozen and SERP at 0 % deviation
//! (P⁽⁰⁾ = P*), Table III skipped; the outputs are written and parse.

use serp_experiments::scenarios;
use serp_experiments::trials::{Bin, Method};
use serp_experiments::{Config, report, run};

#[test]
fn frozen_at_zero_deviation_of_pstar_passes_and_outputs_parse() {
    let config = Config {
        trials: 1,
        seed: 3,
        jobs: 2,
        grid_points: 2,
        scenarios: vec![scenarios::door()],
        bins: vec![Bin { lo: 0.0, hi: 0.0 }],
        methods: vec![Method::Frozen, Method::Serp],
        table3_extras: Vec::new(),
        cache: Vec::new(),
    };
    let results = run(&config);
    let pstar = results.pstar[0]
        .best
        .expect("a 2³ grid cell passes the door");
    assert_eq!(results.trials.len(), 2);
    for t in &results.trials {
        assert_eq!(t.p0, pstar.p, "0 % deviation is P* itself");
        assert!(t.verified, "{t:?}");
        assert_eq!(t.epochs, 0);
    }
    assert!(results.table2.iter().all(|r| r.rates.sr == 1.0));
    assert!(results.table3.is_empty());

    let dir = tempfile::tempdir().unwrap();
    let md = report::write(&results, dir.path()).unwrap();
    assert!(
        md.contains("| door | 0–0 % | 100 % | 100 % / 0.00 / 0.00 |"),
        "{md}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report::json_path(dir.path())).unwrap())
            .unwrap();
    assert_eq!(json["trials"].as_array().unwrap().len(), 2);
    assert_eq!(json["pstar"][0]["scenario"], "door");
    assert_eq!(json["settings"]["ase"]["epochs"], 20);
    // No episode needed an epoch, so there is no heatmap.
    assert!(!dir.path().join(report::HEATMAP).exists());
}
