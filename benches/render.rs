//! Frames per second of the synthetic-home renderer at 640x480 on one core: a 40-primitive
//! room (the goal: >= 20 fps) and a full generated home, colour + depth + ids and ids
//! only, from the poses of the scan loop. Throughput is reported in frames ("elements") per s.
//! Each case runs twice: wall time, and the thread's CPU time (`/proc/thread-self/schedstat`),
//! which stays meaningful on a machine shared with other jobs.

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dovsg::config::SimConfig;
use dovsg::sim::generate::generate_layout;
use dovsg::sim::trajectory::{camera_link_from_optical, d455_camera, scan_loop};
use dovsg::sim::{RenderBuffers, RenderMode, Renderer, Scene};
use std::hint::black_box;

/// A home of seed 1 cut down to its first objects (in id order, parents kept before their
/// children) until it holds 40 primitives: floor, walls, ceiling, furniture, small objects.
fn room_of_40_primitives() -> Scene {
    let cfg = SimConfig {
        room_min_m: 4.0,
        room_max_m: 4.5,
        ..SimConfig::default()
    };
    let mut scene = generate_layout(1, &cfg).expect("seed 1 lays out");
    let mut kept = Vec::new();
    let mut parts = 0;
    for o in &scene.objects {
        let parent_kept = o.parent.is_none_or(|p| kept.contains(&p));
        if parent_kept && parts + o.parts.len() <= 40 {
            parts += o.parts.len();
            kept.push(o.id);
        }
    }
    scene.objects.retain(|o| kept.contains(&o.id));
    scene
}

/// CPU time of the benchmarking thread, nanoseconds (wall time where schedstat is missing).
struct CpuTime;

fn thread_cpu_ns() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

impl Measurement for CpuTime {
    type Intermediate = (Option<f64>, std::time::Instant);
    type Value = f64;
    fn start(&self) -> Self::Intermediate {
        (thread_cpu_ns(), std::time::Instant::now())
    }
    fn end(&self, (cpu, wall): Self::Intermediate) -> f64 {
        match (cpu, thread_cpu_ns()) {
            (Some(a), Some(b)) => b - a,
            _ => wall.elapsed().as_nanos() as f64,
        }
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, _typical: f64, values: &mut [f64]) -> &'static str {
        values.iter_mut().for_each(|v| *v *= 1e-6);
        "ms cpu"
    }
    fn scale_throughputs(&self, _typical: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let per = match *t {
            Throughput::Elements(n) => n as f64,
            _ => 1.0,
        };
        values.iter_mut().for_each(|v| *v = per * 1e9 / *v);
        "frames/s cpu"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

fn bench_scene<M: Measurement>(c: &mut Criterion<M>, name: &str, scene: &Scene) {
    let renderer = Renderer::new(scene).expect("renderable");
    let cam = d455_camera(640, 480, 385.0, 385.0);
    let optical = camera_link_from_optical();
    let poses: Vec<_> = scan_loop(&scene.room, 30)
        .into_iter()
        .map(|p| p * optical)
        .collect();
    let mut group = c.benchmark_group(format!("render/{name}_{}prims", renderer.primitive_count()));
    group.throughput(Throughput::Elements(1));
    group.sample_size(20);
    for (label, mode) in [
        ("rgb_depth_ids", RenderMode::Full),
        ("depth_ids", RenderMode::IdsOnly),
    ] {
        let mut buf = RenderBuffers::new();
        let mut i = 0;
        group.bench_function(label, |b| {
            b.iter(|| {
                renderer.render(&cam, &poses[i % poses.len()], mode, &mut buf);
                i += 1;
                black_box(buf.ids[640 * 240 + 320])
            })
        });
    }
    group.finish();
}

fn scenes() -> [(&'static str, Scene); 2] {
    [
        ("room", room_of_40_primitives()),
        (
            "home",
            generate_layout(1, &SimConfig::default()).expect("seed 1 lays out"),
        ),
    ]
}

fn render_wall(c: &mut Criterion<WallTime>) {
    for (name, scene) in scenes() {
        bench_scene(c, name, &scene);
    }
}

fn render_cpu(c: &mut Criterion<CpuTime>) {
    for (name, scene) in scenes() {
        bench_scene(c, &format!("{name}_cpu"), &scene);
    }
}

criterion_group!(wall, render_wall);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(CpuTime);
    targets = render_cpu
}
criterion_main!(wall, cpu);
