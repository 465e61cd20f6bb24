//! Placement inference: one learned query end to end (128 proposals, classification, CEM) with
//! tract (and ONNX Runtime with `--features ort` and ORT_DYLIB_PATH set), plus its stages.
//!
//! Models come from `$REGRASP_MODELS`, else the crate's `models/`. Before timing, the bench prints
//! where one query's time goes (median of a few queries): preprocessing, proposal network,
//! classifier input assembly, classifier (and of it the kNN grouping, thread time), CEM
//! bookkeeping, overlap check. A rendered spoon-and-mug query is timed beside the synthetic rod
//! (on the rod no proposal passes CEM's gate, so only the scene query shows CEM's cost), each
//! with the default gate and with CEM for every proposal (the paper's). The rod query is also
//! timed without the overlap check and with the CLI's default oversampling pool (2 × 11). tract runs twice: with the classifier planned for its fixed batch (the default)
//! and, as the baseline, with a symbolic batch. The kNN grouping of one candidate and the classifier graph alone (neighbours
//! given) are benched separately.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use regrasp::geometry::{Frame, PointCloud};
use regrasp::placement::cem::CemSettings;
use regrasp::placement::grouping::{self, Candidate};
use regrasp::placement::learned::{LearnedPlacer, Oversampling, QueryTimings};
use regrasp::placement::models::{
    Backend, CLASSIFIER_ROWS, CandidateNeighbours, ModelSettings, candidate_neighbours, model_dir,
};
use regrasp::placement::preprocess::PreparedCloud;
use regrasp::placement::{PlacementQuery, Placer};
use std::hint::black_box;
use std::time::Duration;

/// A seeded query: a 12 cm rod-like object cloud (3000 points) over a 20 × 15 cm box top with
/// walls (6000 points), both in the world frame.
fn query() -> PlacementQuery {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let object = (0..3000)
        .map(|_| {
            let (a, s): (f32, f32) = (
                rng.random_range(0.0..std::f32::consts::TAU),
                rng.random_range(-0.06..0.06),
            );
            Point3::new(0.3 + s, 0.1 + 0.01 * a.cos(), 0.2 + 0.01 * a.sin())
        })
        .collect();
    let support = (0..6000)
        .map(|i| {
            let (x, y): (f32, f32) = (rng.random_range(-0.1..0.1), rng.random_range(-0.075..0.075));
            if i % 3 == 0 {
                Point3::new(x, -0.075, rng.random_range(0.0..0.06))
            } else {
                Point3::new(x, y, 0.06)
            }
        })
        .collect();
    PlacementQuery {
        object: PointCloud::new(Frame::world(), object),
        support: PointCloud::new(Frame::world(), support),
    }
}

/// A rendered query as the placement benchmark builds them: a train-split spoon and mug, each
/// rendered alone in its resting pose from the three cameras of the shipped `spoon-in-mug`
/// scene (noise on, seeded), the partial clouds fused over the views. Unlike the rod's, many of
/// its proposals score above CEM's gate.
fn scene_query() -> PlacementQuery {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenes/spoon-in-mug.toml");
    let text = std::fs::read_to_string(&path).expect("shipped scene reads");
    let scene = regrasp::sim::scene::Scene::parse(&text.replace("split = \"test\"", "split = \"train\""), &path)
        .expect("shipped scene is valid");
    let shapes = scene.build_shapes().expect("shipped scene's shapes build");
    let cameras: Vec<_> = scene.cameras.iter().map(|c| c.camera_in_world).collect();
    let camera = regrasp::sim::camera::DepthCamera::d435();
    let mut rng = regrasp::seed::rng(0, "bench-placement-scene", 0);
    let mut alone = |id: &str| {
        let i = scene.objects.iter().position(|o| o.id == id).expect("scene object");
        let posed = [(&shapes[i], regrasp::geometry::Pose::identity())];
        let clouds = regrasp::sim::camera::render_object_clouds(&posed, scene.table, &cameras, &camera, &mut rng)
            .expect("shipped shapes render");
        clouds.into_iter().next().expect("one cloud per object")
    };
    let object = alone("spoon");
    let support = alone("mug");
    PlacementQuery { object, support }
}

fn load(label: &str, settings: &ModelSettings) -> Option<LearnedPlacer> {
    let dir = model_dir(None);
    match LearnedPlacer::load(&dir, settings, CemSettings::default()) {
        Ok(p) => Some(p),
        Err(e) => {
            eprintln!("placement bench ({label}): skipped, {e}");
            None
        }
    }
}

/// Median stage times of `runs` queries.
fn breakdown(placer: &LearnedPlacer, query: &PlacementQuery, runs: usize) -> QueryTimings {
    let mut all: Vec<QueryTimings> = (0..runs)
        .map(|i| {
            let mut rng = regrasp::seed::rng(1, "bench", i as u64);
            placer.place_timed(query, 128, &mut rng).expect("bench query runs").1
        })
        .collect();
    let median = |f: fn(&QueryTimings) -> Duration, all: &mut Vec<QueryTimings>| {
        all.sort_by_key(f);
        f(&all[all.len() / 2])
    };
    QueryTimings {
        preprocess: median(|t| t.preprocess, &mut all),
        proposal: median(|t| t.proposal, &mut all),
        classifier_inputs: median(|t| t.classifier_inputs, &mut all),
        classifier: median(|t| t.classifier, &mut all),
        grouping: median(|t| t.grouping, &mut all),
        overlap: median(|t| t.overlap, &mut all),
        bookkeeping: median(|t| t.bookkeeping, &mut all),
        evaluations: all[0].evaluations,
        overlap_rejected: all[0].overlap_rejected,
    }
}

/// Benches one engine configuration under `label` (the group name after `placement/`).
fn bench_backend(c: &mut Criterion, label: &str, settings: ModelSettings) {
    let Some(placer) = load(label, &settings) else { return };
    let q = query();
    let t = breakdown(&placer, &q, 5);
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    eprintln!(
        "placement/{label}: median stages of one query (128 proposals, {} classifier evaluations, {} candidates \
         rejected by the overlap check first, batch {}): \
         preprocess {:.1} ms, proposal {:.1} ms, classifier inputs {:.1} ms, classifier {:.1} ms \
         (of it kNN grouping {:.1} ms thread time), overlap check {:.1} ms, CEM bookkeeping {:.1} ms",
        t.evaluations,
        t.overlap_rejected,
        placer.models().classifier.batch(),
        ms(t.preprocess),
        ms(t.proposal),
        ms(t.classifier_inputs),
        ms(t.classifier),
        ms(t.grouping),
        ms(t.overlap),
        ms(t.bookkeeping)
    );
    let mut group = c.benchmark_group(format!("placement/{label}"));
    group.sample_size(10).measurement_time(Duration::from_secs(20));
    group.bench_function("query/128", |b| {
        let mut i = 0u64;
        b.iter(|| {
            i += 1;
            placer
                .place(black_box(&q), 128, &mut regrasp::seed::rng(2, "bench", i))
                .expect("bench query runs")
        })
    });
    // The rendered spoon and mug, with the default CEM gate and with every proposal refined.
    let scene = scene_query();
    for (name, refine_above) in [
        ("query/128-spoon-in-mug", CemSettings::default().refine_above),
        ("query/128-spoon-in-mug-cem-every-proposal", 0.0),
    ] {
        let Some(placer) = load(label, &settings) else { continue };
        let cem = CemSettings {
            refine_above,
            ..*placer.cem()
        };
        let placer = placer.with_cem(cem).expect("valid CEM settings");
        let t = breakdown(&placer, &scene, 5);
        eprintln!(
            "placement/{label}/{name}: {} classifier evaluations, {} rejected by the overlap check; classifier {:.1} ms, overlap check {:.1} ms",
            t.evaluations,
            t.overlap_rejected,
            ms(t.classifier),
            ms(t.overlap)
        );
        group.bench_function(name, |b| {
            let mut i = 0u64;
            b.iter(|| {
                i += 1;
                placer
                    .place(black_box(&scene), 128, &mut regrasp::seed::rng(2, "bench", i))
                    .expect("bench query runs")
            })
        });
    }
    // The same query without the overlap check (the paper's method), and with the pool the
    // CLI uses: ratios against `query/128` in one process.
    if let Some(plain) = load(label, &settings) {
        let plain = plain.with_overlap(None);
        group.bench_function("query/128-no-overlap-check", |b| {
            let mut i = 0u64;
            b.iter(|| {
                i += 1;
                plain
                    .place(black_box(&q), 128, &mut regrasp::seed::rng(2, "bench", i))
                    .expect("bench query runs")
            })
        });
    }
    // CEM for every proposal, as the paper (the default skips those scored below 0.5 unrefined,
    // `CemSettings::refine_above`).
    if let Some(every) = load(label, &settings) {
        let cem = CemSettings {
            refine_above: 0.0,
            ..*every.cem()
        };
        let every = every.with_cem(cem).expect("valid CEM settings");
        let t = breakdown(&every, &q, 5);
        eprintln!(
            "placement/{label}: CEM for every proposal: {} classifier evaluations, {} rejected by the overlap check",
            t.evaluations, t.overlap_rejected
        );
        group.bench_function("query/128-cem-every-proposal", |b| {
            let mut i = 0u64;
            b.iter(|| {
                i += 1;
                every
                    .place(black_box(&q), 128, &mut regrasp::seed::rng(2, "bench", i))
                    .expect("bench query runs")
            })
        });
    }
    if let Some(pooled) = load(label, &settings) {
        let pooled = pooled.with_oversampling(Oversampling::DIVERSE).expect("valid pool");
        group.bench_function("query/128-pool", |b| {
            let mut i = 0u64;
            b.iter(|| {
                i += 1;
                pooled
                    .place(black_box(&q), 128, &mut regrasp::seed::rng(2, "bench", i))
                    .expect("bench query runs")
            })
        });
    }
    let object = PreparedCloud::new(&q.object.points).expect("object cloud");
    let support = PreparedCloud::new(&q.support.points).expect("support cloud");
    let noise = vec![[0.1f32, -0.2, 0.3]; 128];
    group.bench_function("proposal/128", |b| {
        b.iter(|| {
            placer
                .models()
                .proposal
                .propose(&object, &support, black_box(&noise))
                .expect("runs")
        })
    });
    let candidates = candidates(&object, &support, 64);
    group.bench_function("classifier/64", |b| {
        b.iter(|| {
            placer
                .models()
                .classifier
                .stable_logits(black_box(&candidates))
                .expect("runs")
        })
    });
    let (cands, _) = candidates.as_chunks::<CLASSIFIER_ROWS>();
    let mut nb = vec![CandidateNeighbours::zeroed(); cands.len()];
    candidate_neighbours(cands, &mut nb, 1);
    group.bench_function("classifier-graph/64", |b| {
        b.iter(|| {
            placer
                .models()
                .classifier
                .stable_logits_with(black_box(&candidates), &nb)
                .expect("runs")
        })
    });
    group.finish();
}

/// `n` classifier candidates: the prepared object turned about z (0.7 rad apart) and lifted over
/// the prepared support.
fn candidates(object: &PreparedCloud, support: &PreparedCloud, n: usize) -> Vec<[f32; 4]> {
    let mut rows = Vec::with_capacity(n * CLASSIFIER_ROWS);
    for i in 0..n {
        let (s, c) = (0.7 * i as f32).sin_cos();
        let dz = 0.05 + 0.002 * i as f32;
        rows.extend(
            object
                .centred
                .iter()
                .map(|p| [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2] + dz, 1.0]),
        );
        rows.extend(support.centred.iter().map(|p| [p[0], p[1], p[2], 0.0]));
    }
    rows
}

/// The kNN grouping of classifier candidates (128 × 2048 and 32 × 128 distances each): 8
/// different candidates in turn with one scratch (as a mini-batch worker does), and one candidate
/// with fresh scratch space (no hint).
fn bench_grouping(c: &mut Criterion) {
    let q = query();
    let object = PreparedCloud::new(&q.object.points).expect("object cloud");
    let support = PreparedCloud::new(&q.support.points).expect("support cloud");
    let rows = candidates(&object, &support, 8);
    let (cands, _) = rows.as_chunks::<CLASSIFIER_ROWS>();
    let mut scratch = grouping::Scratch::new();
    let mut nb = CandidateNeighbours::zeroed();
    c.bench_function("placement/grouping/8-candidates", |b| {
        b.iter(|| {
            for candidate in cands {
                grouping::classifier_neighbours_with(&mut scratch, black_box(candidate), &mut nb.sa1, &mut nb.sa2);
            }
        })
    });
    let candidate: &Candidate = &cands[0];
    c.bench_function("placement/grouping/candidate-cold", |b| {
        b.iter(|| grouping::classifier_neighbours(black_box(candidate), &mut nb.sa1, &mut nb.sa2))
    });
}

fn placement(c: &mut Criterion) {
    bench_grouping(c);
    bench_backend(c, "tract", ModelSettings::default());
    // The baseline of the fixed-batch plan, in the same process.
    let symbolic = ModelSettings {
        tract_fixed_batch: false,
        ..ModelSettings::default()
    };
    bench_backend(c, "tract-symbolic-batch", symbolic);
    if cfg!(feature = "ort") && std::env::var_os("ORT_DYLIB_PATH").is_some() {
        let ort = ModelSettings {
            backend: Backend::Ort,
            ..ModelSettings::default()
        };
        bench_backend(c, "ort", ort);
    } else {
        eprintln!("placement/ort: skipped (needs --features ort and ORT_DYLIB_PATH)");
    }
}

criterion_group!(benches, placement);
criterion_main!(benches);
