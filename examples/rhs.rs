//! Right-hand-side micro-benchmark for kernel work: packs each size once (cached in the
//! system's temporary folder, so that repeated runs skip the packing), then times
//! `Model::eval` (the fastest of many short trials) in rayon pools of the given sizes, and
//! prints a checksum of the results' bits, which must not change between kernel variants.
//! Sizes of a million and more are tiled from the packing of a tenth of them (periodic in
//! x, so the copies side by side are a valid foam).
//!
//! `cargo run --release --example rhs -- --sizes 900,10000 --phis 1,0.85 --threads 1,2`
//! `--evals K` runs K evaluations untimed (for callgrind).

use foam::io::config::Config;
use foam::model::contacts::spatial_order;
use foam::model::packing;
use foam::model::{Foam, Kind};
use foam::simulation::build;
use std::io::{Read, Write};
use std::time::Instant;

fn list<T: std::str::FromStr>(s: &str) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    s.split(',').map(|x| x.parse().unwrap()).collect()
}

fn cache_path(n: usize, phi: f64) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("foam-rhs-{n}-{phi}.bin"))
}

fn save(f: &Foam, path: &std::path::Path) {
    let mut b = Vec::new();
    b.extend_from_slice(&(f.len() as u64).to_le_bytes());
    b.extend_from_slice(&f.bx.lx.to_le_bytes());
    b.extend_from_slice(&f.bx.ly.to_le_bytes());
    for i in 0..f.len() {
        for x in [f.pos[i][0], f.pos[i][1], f.radii[i]] {
            b.extend_from_slice(&x.to_le_bytes());
        }
        b.push(f.kinds[i] as u8);
    }
    std::fs::File::create(path).unwrap().write_all(&b).unwrap();
}

fn load(path: &std::path::Path) -> Option<Foam> {
    let mut b = Vec::new();
    std::fs::File::open(path).ok()?.read_to_end(&mut b).ok()?;
    let f64_at = |o: usize| f64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    let n = u64::from_le_bytes(b[0..8].try_into().unwrap()) as usize;
    let mut foam = Foam {
        bx: foam::model::geometry::SimBox::new(f64_at(8), f64_at(16)),
        pos: Vec::with_capacity(n),
        radii: Vec::with_capacity(n),
        kinds: Vec::with_capacity(n),
    };
    for i in 0..n {
        let o = 24 + 25 * i;
        foam.pos.push([f64_at(o), f64_at(o + 8)]);
        foam.radii.push(f64_at(o + 16));
        foam.kinds.push(match b[o + 24] {
            0 => Kind::Interior,
            1 => Kind::Bottom,
            _ => Kind::Top,
        });
    }
    Some(foam)
}

fn config(n: usize, phi: f64) -> Config {
    let mut cfg = Config::default();
    cfg.system.n_bubbles = n;
    cfg.system.phi = phi;
    cfg.packing.force_tol = 1e-4;
    cfg
}

fn packed(n: usize, phi: f64) -> Foam {
    let path = cache_path(n, phi);
    if let Some(f) = load(&path) {
        return f;
    }
    let foam = if n >= 1_000_000 && n.is_multiple_of(10) {
        let base = packed(n / 10, phi);
        let mut f = Foam {
            bx: foam::model::geometry::SimBox::new(10.0 * base.bx.lx, base.bx.ly),
            pos: Vec::new(),
            radii: Vec::new(),
            kinds: Vec::new(),
        };
        for c in 0..10 {
            for i in 0..base.len() {
                let x = base.bx.wrap_x(base.pos[i][0]) + c as f64 * base.bx.lx;
                f.pos.push([x, base.pos[i][1]]);
                f.radii.push(base.radii[i]);
                f.kinds.push(base.kinds[i]);
            }
        }
        let order = spatial_order(&f.pos, &f.bx, 2.0);
        Foam {
            bx: f.bx,
            pos: order.iter().map(|&o| f.pos[o as usize]).collect(),
            radii: order.iter().map(|&o| f.radii[o as usize]).collect(),
            kinds: order.iter().map(|&o| f.kinds[o as usize]).collect(),
        }
    } else {
        packing::generate(&config(n, phi).packing_spec(), &mut |_, _, _| {})
            .unwrap()
            .0
    };
    save(&foam, &path);
    foam
}

/// FNV-1a over the bits of the results.
fn hash(h: &mut u64, xs: impl IntoIterator<Item = f64>) {
    for x in xs {
        for byte in x.to_bits().to_le_bytes() {
            *h ^= byte as u64;
            *h = h.wrapping_mul(0x100_0000_01b3);
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, default: &str| {
        args.iter()
            .position(|a| a == name)
            .map(|k| args[k + 1].clone())
            .unwrap_or_else(|| default.to_string())
    };
    let sizes: Vec<usize> = list(&arg("--sizes", "900,10000"));
    let phis: Vec<f64> = list(&arg("--phis", "1"));
    let threads: Vec<usize> = list(&arg("--threads", "1"));
    let seconds: f64 = arg("--seconds", "2").parse().unwrap();
    let trials: usize = arg("--trials", "25").parse().unwrap();
    let evals: usize = arg("--evals", "0").parse().unwrap();
    println!("| N | phi | threads | ns / bubble / RHS | checksum |");
    println!("|---|---|---|---|---|");
    for &n in &sizes {
        for &phi in &phis {
            let foam = packed(n, phi);
            for &t in &threads {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .unwrap();
                pool.install(|| {
                    let cfg = config(n, phi);
                    let mut model = build::model(&foam, &cfg);
                    let mut vel = vec![[0.0; 2]; foam.len()];
                    let mut pos = foam.pos.clone();
                    // checksum: an observed and a stage evaluation, a shear rate
                    model.set_drive(foam::dynamics::Drive::rate(1e-3));
                    let mut h = 0xcbf2_9ce4_8422_2325u64;
                    model.eval_observed(&pos, &mut vel).unwrap();
                    let it = &model.inter;
                    hash(&mut h, vel.iter().flatten().copied());
                    hash(&mut h, it.force.iter().flatten().copied());
                    hash(&mut h, it.drag.iter().copied());
                    hash(
                        &mut h,
                        [
                            it.energy,
                            it.wall_energy,
                            it.virial_xy,
                            it.max_overlap_ratio,
                            it.max_interior_force,
                            it.overlaps.len() as f64,
                            it.walls.len() as f64,
                        ],
                    );
                    for w in &it.walls {
                        hash(&mut h, [w.i as f64, w.top as u8 as f64, w.weight]);
                    }
                    for &(i, j) in &it.overlaps {
                        hash(&mut h, [i as f64, j as f64]);
                    }
                    model.eval(&pos, &mut vel).unwrap();
                    hash(&mut h, vel.iter().flatten().copied());
                    model.set_drive(foam::dynamics::Drive::rate(0.0));
                    if evals > 0 {
                        for _ in 0..evals {
                            pos[0][0] += 1e-9;
                            model.eval(&pos, &mut vel).unwrap();
                        }
                        println!("| {n} | {phi} | {t} | - | {h:016x} |");
                        return;
                    }
                    let mut best = f64::INFINITY;
                    for _ in 0..trials {
                        let mut count = 0u64;
                        let clock = Instant::now();
                        while clock.elapsed().as_secs_f64() < seconds / trials as f64 {
                            for _ in 0..10 {
                                pos[0][0] += 1e-9;
                                model.eval(&pos, &mut vel).unwrap();
                            }
                            count += 10;
                        }
                        best = best.min(clock.elapsed().as_secs_f64() / count as f64);
                    }
                    println!(
                        "| {n} | {phi} | {t} | {:.2} | {h:016x} |",
                        best * 1e9 / n as f64
                    );
                });
            }
        }
    }
}
