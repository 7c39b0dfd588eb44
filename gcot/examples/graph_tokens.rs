//! Graph tokens of each fixture under both encodings, and how long counting takes.
//!
//! For every graph in `gcot/graphs/`: the full graph, SayPlan's collapsed graph, a
//! SayPlan-like search of three calls (collapsed, then one room expanded, then two) and a
//! distilled graph of two objects in different rooms (the first and last objects of the
//! graph, as for a two-step task), each with its RGTR against the full graph. Then the
//! time of the first count of each encoding (building its encoder included) and of later
//! counts.
//!
//! ```text
//! cargo run -p serp-gcot --example graph_tokens
//! ```

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serp_gcot::{
    DEFAULT_TOUCH_TOLERANCE, Encoding, GraphView, Rgtr, SceneGraph, TokenCounter, load_hovsg,
    load_json,
};

const ENCODINGS: [Encoding; 2] = [Encoding::O200kBase, Encoding::Cl100kBase];

/// Repetitions of a count when timing it.
const REPEAT: u32 = 200;

fn main() {
    println!("first count (encoder built from the embedded ranks, then \"hello world\")");
    let counters = ENCODINGS.map(|encoding| {
        let start = Instant::now();
        let counter = TokenCounter::new(encoding);
        let n = counter.count("hello world");
        println!(
            "  {encoding:<11}  {:>8.1} ms  ({n} tokens)",
            ms(start.elapsed())
        );
        counter
    });

    let graphs = [
        load_json(&fixture("home.json")),
        load_json(&fixture("office.json")),
        load_hovsg(&fixture("hovsg-mini/graph"), DEFAULT_TOUCH_TOLERANCE),
    ];
    for graph in graphs {
        let graph = graph.unwrap_or_else(|e| panic!("{e}"));
        report(&graph, &counters);
    }
}

/// Prints the token figures and count times of the views of `graph`.
fn report(graph: &SceneGraph, counters: &[TokenCounter; 2]) {
    let objects: Vec<_> = graph.objects().collect();
    let (first, last) = (objects[0], objects[objects.len() - 1]);
    let rooms = [first, last].map(|o| graph.object_room(&o.id).unwrap().id.clone());
    println!(
        "\n{}: floors {}, rooms {}, objects {}, passages {}; distilled to {} and {} (rooms {} and {})",
        graph.scene(),
        graph.floors().count(),
        graph.rooms().count(),
        objects.len(),
        graph.edges().len(),
        first.id,
        last.id,
        rooms[0],
        rooms[1],
    );

    let collapsed = GraphView::collapsed(graph);
    let mut one_room = collapsed.clone();
    one_room.expand(graph, &rooms[0]).unwrap();
    let mut two_rooms = one_room.clone();
    two_rooms.expand(graph, &rooms[1]).unwrap();
    let distilled = GraphView::subset(graph, [&first.id, &last.id]).unwrap();
    let plans: [(&str, Vec<&GraphView>); 3] = [
        ("collapsed (1 call)", vec![&collapsed]),
        (
            "SayPlan-like search (3 calls)",
            vec![&collapsed, &one_room, &two_rooms],
        ),
        ("distilled, 2 objects (1 call)", vec![&distilled]),
    ];

    println!(
        "  {:<30} {:>8} {:>8} {:>11} {:>12}",
        "graph text sent", "o200k", "cl100k", "RGTR o200k", "RGTR cl100k"
    );
    let full = counters.map(|c| Rgtr::plan_for(&c, graph));
    println!(
        "  {:<30} {:>8} {:>8} {:>11} {:>12}",
        "full graph (reference)",
        full[0].full(),
        full[1].full(),
        "0 %",
        "0 %"
    );
    for (name, calls) in &plans {
        let figures = counters.map(|c| {
            let mut plan = Rgtr::plan_for(&c, graph);
            for view in calls {
                plan.record(c.view_tokens(graph, view));
            }
            plan
        });
        println!(
            "  {name:<30} {:>8} {:>8} {:>9.1} % {:>10.1} %",
            figures[0].sent(),
            figures[1].sent(),
            100.0 * figures[0].ratio().unwrap(),
            100.0 * figures[1].ratio().unwrap(),
        );
    }

    let text = GraphView::full(graph).render(graph);
    let start = Instant::now();
    for _ in 0..REPEAT {
        std::hint::black_box(GraphView::full(graph).render(graph));
    }
    let render = start.elapsed() / REPEAT;
    print!(
        "  full graph ({} bytes): render {:.1} µs",
        text.len(),
        us(render)
    );
    for counter in counters {
        let start = Instant::now();
        for _ in 0..REPEAT {
            std::hint::black_box(counter.count(std::hint::black_box(&text)));
        }
        let per = start.elapsed() / REPEAT;
        print!(", count {:.1} µs ({})", us(per), counter.encoding());
    }
    println!();
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("graphs")
        .join(name)
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}
