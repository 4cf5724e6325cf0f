//! Model definitions: Table 1 shapes, the Table 4 variants, presets and parameter counts.

use csgn_graph::{GraphPyramid, Skeleton};
use csgn_nn::Tensor;
use csgn_nn::nn::Module;
use csgn_train::model::{
    BlockPlan, Encoder, EncoderHead, Generator, GeneratorVariant, GraphUp, ModelConfig, PRESET_NAMES,
    plan_blocks, table4_variants,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn ntu() -> GraphPyramid {
    GraphPyramid::build(&Skeleton::ntu25())
}

#[test]
fn the_block_plan_on_ntu_is_table_1() {
    let plans = plan_blocks(&ModelConfig::preset("paper-ntu").unwrap(), &ntu()).unwrap();
    let summary: Vec<(GraphUp, bool, usize)> =
        plans.iter().map(|p: &BlockPlan| (p.graph_up, p.temporal_up, p.n_vertices)).collect();
    assert_eq!(
        summary,
        vec![
            (GraphUp::Pyramid { to: 2 }, false, 5),
            (GraphUp::None, true, 5),
            (GraphUp::Pyramid { to: 1 }, true, 11),
            (GraphUp::None, true, 11),
            (GraphUp::Pyramid { to: 0 }, true, 25),
        ]
    );
}

#[test]
fn every_variant_maps_the_latent_to_skeleton_sequences() {
    let pyramid = ntu();
    let tiny = ModelConfig::preset("tiny").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for variant in GeneratorVariant::ALL {
        let config = tiny.with_variant(variant);
        let generator = Generator::new(&config, &pyramid, &mut rng).unwrap();
        let z = Tensor::<f32>::randn(&[3, 16, 2], &mut rng);
        let x = generator.forward(&z);
        assert_eq!(x.shape(), &[3, 3, 32, 25], "{variant:?}");
        assert!(x.to_vec().iter().all(|v| v.abs() < 1.0), "{variant:?}: tanh output");
        // Different latent channels give different joints: no joint is a copy of another everywhere.
        let values = x.to_array();
        let joint = |j: usize| values.slice(ndarray::s![.., .., .., j]).to_owned();
        assert_ne!(joint(3), joint(19), "{variant:?}: head and right foot differ");
    }
}

#[test]
fn the_critic_and_the_inverse_follow_the_pyramid_down() {
    let pyramid = ntu();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let config = ModelConfig::preset("tiny").unwrap();
    let critic =
        Encoder::new(&config, &pyramid, EncoderHead::Critic { seq_len: 64, minibatch_group: 0 }, &mut rng)
            .unwrap();
    let inverse = Encoder::new(&config, &pyramid, EncoderHead::Inverse, &mut rng).unwrap();
    let x = Tensor::<f32>::randn(&[2, 3, 64, 25], &mut rng);
    assert_eq!(critic.forward(&x).shape(), &[2]);
    assert_eq!(inverse.forward(&x).shape(), &[2, 16, 4]);
    // The inverse mapping is convolutional in time: any multiple of 16 works.
    let long = Tensor::<f32>::randn(&[1, 3, 160, 25], &mut rng);
    assert_eq!(inverse.forward(&long).shape(), &[1, 16, 10]);
    // No batch norm in the critic: each clip's value depends on that clip only.
    let both = critic.forward(&x).to_vec();
    let first = critic.forward(&x.slice(0, 0, 1, 1)).to_vec();
    assert!((both[0] - first[0]).abs() < 1e-5);
    assert!(
        Encoder::new(&config, &pyramid, EncoderHead::Critic { seq_len: 40, minibatch_group: 0 }, &mut rng)
            .is_err()
    );
}

#[test]
fn presets_have_the_documented_sizes() {
    let pyramid = ntu();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for name in PRESET_NAMES {
        let config = ModelConfig::preset(name).unwrap();
        config.validate().unwrap();
        assert_eq!(config.temporal_factor(), 16, "{name}: T0 = T / 16");
    }
    let paper = ModelConfig::preset("paper-ntu").unwrap();
    assert_eq!(
        (paper.latent_channels, paper.channels.clone(), paper.out_channels),
        (1024, vec![512, 256, 128, 64, 32], 3)
    );
    assert_eq!(ModelConfig::preset("paper-miku").unwrap().out_channels, 4);
    let tiny = Generator::new(&ModelConfig::preset("tiny").unwrap(), &pyramid, &mut rng).unwrap();
    assert!((2_000..50_000).contains(&tiny.num_parameters()), "tiny G has {}", tiny.num_parameters());
    let small = Generator::new(&ModelConfig::preset("small").unwrap(), &pyramid, &mut rng).unwrap();
    println!("tiny G {} parameters, small G {} parameters", tiny.num_parameters(), small.num_parameters());
    assert!((50_000..2_000_000).contains(&small.num_parameters()), "small G has {}", small.num_parameters());
    assert!(ModelConfig::preset("nope").unwrap_err().to_string().contains("paper-ntu"));
}

/// Our parameter counts of the six Table 4 variants on the paper-ntu preset (pinned), next to the
/// paper's. See the `model` module documentation for why they differ.
#[test]
fn table_4_parameter_counts_are_pinned() {
    let pyramid = ntu();
    let expected = PINNED;
    let mut counts = Vec::new();
    for (row, (name, count, effective)) in table4_variants().iter().zip(expected) {
        assert_eq!(row.name, name);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let generator = Generator::new(&row.config, &pyramid, &mut rng).unwrap();
        println!(
            "{:<12} ours {:>10} ({:.2}M, {} = {:.2}M effective)  paper {:.1}M",
            row.name,
            generator.num_parameters(),
            generator.num_parameters() as f64 / 1e6,
            generator.num_effective_parameters(),
            generator.num_effective_parameters() as f64 / 1e6,
            row.paper_params / 1e6
        );
        counts.push((
            name,
            (generator.num_parameters(), generator.num_effective_parameters()),
            (count, effective),
        ));
    }
    for (name, ours, pinned) in counts {
        assert_eq!(ours, pinned, "{name}: (stored, effective)");
    }
}

/// `(name, stored parameters, effective parameters)`: the spatially-varying weights are stored padded
/// to the longest neighbourhood; the effective count leaves the padding (always zero) out and is the
/// one to compare with the paper (CSGN 14.41M vs 14.8M, CSGN-Narrow 5.57M vs 5.7M).
const PINNED: [(&str, usize, usize); 6] = [
    ("Temp-Conv", 6_309_963, 6_309_963),
    ("ST-GCN", 5_255_343, 5_255_343),
    ("ST-SGCN", 90_478_591, 54_158_463),
    ("CSGN-GC", 5_248_719, 5_248_719),
    ("CSGN", 22_057_343, 14_409_215),
    ("CSGN-Narrow", 8_796_687, 5_572_687),
];
