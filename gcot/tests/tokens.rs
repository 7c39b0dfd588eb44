//! Token counts under both encodings, the model → encoding map, and RGTR.

mod common;

use common::fixture;
use serp_gcot::{Encoding, GraphView, Rgtr, SceneGraph, TokenCounter, load_hovsg, load_json};

const BOTH: [Encoding; 2] = [Encoding::O200kBase, Encoding::Cl100kBase];

fn home() -> SceneGraph {
    load_json(&fixture("home.json")).unwrap()
}

/// Counts published with tiktoken, and counts of OpenAI's Python `tiktoken` 0.14 (whose
/// rank files have the same SHA-256 as those embedded here) for the rest.
#[test]
fn known_token_counts() {
    // (text, o200k_base, cl100k_base)
    let cases = [
        ("", 0, 0),
        ("hello world", 2, 2),
        ("tiktoken is great!", 6, 6),
        ("<|endoftext|>", 7, 7),
        ("Küche → 𝒢̂ (distilled graph)", 13, 14),
        (
            "  kitchen_sink[sink] (0.4,1.0,0.9) affords wash,fill \"steel sink under the window\"\n",
            30,
            31,
        ),
    ];
    let (o200k, cl100k) = (
        TokenCounter::new(Encoding::O200kBase),
        TokenCounter::new(Encoding::Cl100kBase),
    );
    for (text, o, c) in cases {
        assert_eq!(o200k.count(text), o, "o200k_base {text:?}");
        assert_eq!(cl100k.count(text), c, "cl100k_base {text:?}");
    }
}

#[test]
fn models_map_to_their_encoding() {
    let o200k = [
        "gpt-4o",
        "gpt-4o-mini",
        "GPT-4o-2024-08-06",
        "chatgpt-4o-latest",
        "gpt-4.1",
        "gpt-4.1-nano",
        "gpt-5",
        "o1",
        "o1-mini",
        "o3-mini",
        "o4-mini",
        "openai/gpt-4o",
        "ft:gpt-4o-mini:acme::abc123",
    ];
    let cl100k = [
        "gpt-4",
        "gpt-4-32k",
        "gpt-4-turbo",
        "gpt-4-0613",
        "gpt-3.5-turbo",
        "gpt-35-turbo",
        "text-embedding-3-small",
    ];
    for model in o200k {
        assert_eq!(
            Encoding::known_for_model(model),
            Some(Encoding::O200kBase),
            "{model}"
        );
    }
    for model in cl100k {
        assert_eq!(
            Encoding::known_for_model(model),
            Some(Encoding::Cl100kBase),
            "{model}"
        );
    }
    for model in ["qwen3-max", "llama3:8b", "o10", "gpt-4omni", "", "claude"] {
        assert_eq!(Encoding::known_for_model(model), None, "{model}");
        assert_eq!(Encoding::for_model(model), Encoding::FALLBACK);
    }
    assert_eq!(Encoding::FALLBACK, Encoding::Cl100kBase);
    assert_eq!(
        TokenCounter::for_model("gpt-4o").encoding(),
        Encoding::O200kBase
    );
    assert_eq!(Encoding::O200kBase.to_string(), "o200k_base");
    assert_eq!(Encoding::Cl100kBase.name(), "cl100k_base");
}

#[test]
fn rgtr_sums_the_calls_of_a_plan_against_one_full_graph() {
    let mut plan = Rgtr::plan(1000);
    assert_eq!(plan.ratio(), Some(1.0));
    plan.record(30);
    plan.record(0);
    plan.record(20);
    assert_eq!(
        (plan.sent(), plan.full(), plan.calls(), plan.plans()),
        (50, 1000, 3, 1)
    );
    assert!((plan.ratio().unwrap() - 0.95).abs() < 1e-12);

    // More graph text than the whole graph: negative.
    let mut costly = Rgtr::plan(100);
    costly.record(80);
    costly.record(70);
    assert!((costly.ratio().unwrap() + 0.5).abs() < 1e-12);

    // Pooled: weighed by full-graph tokens.
    plan.merge(&costly);
    assert_eq!(
        (plan.sent(), plan.full(), plan.calls(), plan.plans()),
        (200, 1100, 5, 2)
    );
    assert!((plan.ratio().unwrap() - (1.0 - 200.0 / 1100.0)).abs() < 1e-12);

    assert_eq!(Rgtr::default().ratio(), None);
    assert_eq!(Rgtr::plan(0).ratio(), None);
}

#[test]
fn full_home_graph_has_a_stable_token_count() {
    let g = home();
    let text = GraphView::full(&g).render(&g);
    for encoding in BOTH {
        let counter = TokenCounter::new(encoding);
        let n = counter.count(&text);
        println!(
            "home.json full graph: {n} tokens ({encoding}), {} bytes",
            text.len()
        );
        assert!((900..=1800).contains(&n), "{n} tokens ({encoding})");
        assert_eq!(counter.view_tokens(&g, &GraphView::full(&g)), n);
        assert_eq!(Rgtr::plan_for(&counter, &g).full(), n);
        // Far fewer than the graph's JSON file, which carries sizes and layout.
        let json = std::fs::read_to_string(fixture("home.json")).unwrap();
        assert!(
            n * 2 < counter.count(&json),
            "{n} vs JSON {}",
            counter.count(&json)
        );
    }
}

#[test]
fn a_two_object_distilled_graph_saves_over_ninety_percent() {
    let g = home();
    let distilled = GraphView::subset(&g, ["bathroom_sink", "bed_1"]).unwrap();
    for encoding in BOTH {
        let counter = TokenCounter::new(encoding);
        let mut plan = Rgtr::plan_for(&counter, &g);
        plan.record(counter.view_tokens(&g, &distilled));
        let rgtr = plan.ratio().unwrap();
        println!(
            "home.json, 2 objects: {} of {} tokens ({encoding}), RGTR {:.1} %",
            plan.sent(),
            plan.full(),
            100.0 * rgtr
        );
        assert!(rgtr > 0.9, "RGTR {rgtr} ({encoding})");
        // SayPlan's starting point alone already costs more than that.
        let collapsed = counter.view_tokens(&g, &GraphView::collapsed(&g));
        assert!(collapsed > plan.sent() && collapsed < plan.full());
    }
}

#[test]
fn every_fixture_renders_within_bounds() {
    let graphs = [
        home(),
        load_json(&fixture("office.json")).unwrap(),
        load_hovsg(
            &fixture("hovsg-mini/graph"),
            serp_gcot::DEFAULT_TOUCH_TOLERANCE,
        )
        .unwrap(),
    ];
    let counter = TokenCounter::new(Encoding::O200kBase);
    for g in &graphs {
        let full = counter.view_tokens(g, &GraphView::full(g));
        let collapsed = counter.view_tokens(g, &GraphView::collapsed(g));
        assert!(collapsed < full, "{}: {collapsed} vs {full}", g.scene());
        let nodes = 1 + g.floors().count() + g.rooms().count() + g.objects().count();
        // At least a few tokens a node, at most a line's worth.
        assert!(
            full >= 4 * nodes && full <= 40 * (nodes + g.edges().len()),
            "{}: {full}",
            g.scene()
        );
    }
}
