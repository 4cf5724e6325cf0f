//! Prints the graph pyramid of a skeleton and writes one Graphviz DOT file per level.
//!
//! ```text
//! cargo run -p csgn-graph --example pyramid -- ntu
//! cargo run -p csgn-graph --example pyramid -- ntu-stgcn
//! cargo run -p csgn-graph --example pyramid -- my_skeleton.toml --out pyramid-dot
//! ```
//!
//! The first argument is `ntu` (official Kinect wiring), `ntu-stgcn` (the ST-GCN hand wiring) or the
//! path of a JSON (`.json`) or TOML (any other extension) skeleton spec. DOT files go to
//! `target/pyramid/<skeleton name>/` unless `--out DIR` says otherwise; draw them with
//! `dot -Tpng level_1.dot -o level_1.png`.

use std::path::PathBuf;

use anyhow::{Context, bail};
use csgn_graph::{GraphPyramid, HopCompat, PartitionStrategy, Skeleton};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let mut which = None;
    let mut out_dir = None;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--out" => out_dir = Some(PathBuf::from(args.next().context("--out needs a directory")?)),
            "-h" | "--help" => {
                println!("usage: pyramid <ntu | ntu-stgcn | SPEC.json | SPEC.toml> [--out DIR]");
                return Ok(());
            }
            _ if which.is_none() => which = Some(arg),
            _ => bail!("unexpected argument `{arg}` (usage: pyramid <ntu | ntu-stgcn | SPEC> [--out DIR])"),
        }
    }
    let which = which.unwrap_or_else(|| "ntu".to_string());
    let skeleton = match which.as_str() {
        "ntu" => Skeleton::ntu25(),
        "ntu-stgcn" => Skeleton::ntu25_stgcn_hands(),
        path => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("reading skeleton spec {path}"))?;
            let parsed = if path.ends_with(".json") {
                Skeleton::from_json_str(&text)
            } else {
                Skeleton::from_toml_str(&text)
            };
            parsed.with_context(|| format!("skeleton spec {path}"))?
        }
    };
    let out_dir = out_dir.unwrap_or_else(|| PathBuf::from("target").join("pyramid").join(skeleton.name()));

    let pyramid = GraphPyramid::build(&skeleton);
    let sizes: Vec<String> = pyramid.sizes().iter().map(usize::to_string).collect();
    println!(
        "skeleton `{}`: {} joints, {} edges",
        skeleton.name(),
        skeleton.n_joints(),
        skeleton.edges().len()
    );
    println!("pyramid {}", sizes.join(" -> "));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    for (level_idx, level) in pyramid.levels().iter().enumerate() {
        let names: Vec<String> =
            level.kept().iter().map(|&j| format!("{} {}", j + 1, skeleton.joint_names()[j])).collect();
        let centre = &skeleton.joint_names()[level.kept()[level.centre()]];
        let counts: Vec<usize> = level
            .partition(PartitionStrategy::Spatial, HopCompat::TrueDistance)
            .outer_iter()
            .map(|subset| subset.iter().filter(|&&x| x != 0.0).count())
            .collect();
        println!(
            "level {level_idx}: {} vertices, {} edges, centre {centre}, spatial subsets {counts:?}",
            level.n_vertices(),
            level.edges().len()
        );
        println!("  kept (1-based): {}", names.join(", "));
        let path = out_dir.join(format!("level_{level_idx}.dot"));
        std::fs::write(&path, pyramid.level_to_dot(level_idx, &skeleton))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let path = out_dir.join("skeleton.dot");
    std::fs::write(&path, skeleton.to_dot()).with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {} DOT files to {}", pyramid.n_levels() + 1, out_dir.display());
    Ok(())
}
