//! PMD and VMD readers on the vendored Mei files, on truncated and corrupted copies, and VMD round trips.

use csgn_mmd::{BoneType, MmdError, MmdName, PmdModel, VmdBoneKey, VmdIkKey, VmdMorphKey, VmdMotion};
use proptest::prelude::*;

const MEI_PMD: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/mei.pmd");
const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data");

fn mei_bytes() -> Vec<u8> {
    std::fs::read(MEI_PMD).expect("vendored mei.pmd")
}

/// Offset just after the IK section of a PMD file (what the reader consumes).
fn pmd_ik_end(data: &[u8]) -> usize {
    let u32_at = |o: usize| u32::from_le_bytes(data[o..o + 4].try_into().unwrap()) as usize;
    let u16_at = |o: usize| u16::from_le_bytes(data[o..o + 2].try_into().unwrap()) as usize;
    let mut o = 283;
    o += 4 + u32_at(o) * 38;
    o += 4 + u32_at(o) * 2;
    o += 4 + u32_at(o) * 70;
    o += 2 + u16_at(o) * 39;
    let n_chains = u16_at(o);
    o += 2;
    for _ in 0..n_chains {
        let n_links = data[o + 4] as usize;
        o += 11 + 2 * n_links;
    }
    o
}

#[test]
fn mei_has_142_bones_and_the_four_leg_chains() {
    let model = PmdModel::read_file(MEI_PMD).unwrap();
    assert_eq!(model.name.to_text(), "Mei");
    assert_eq!(model.version, 1.0);
    assert_eq!(model.bones.len(), 142);
    assert_eq!(model.n_vertices, 8983);
    assert_eq!(model.ik_chains.len(), 4);
    let name = |idx: usize| model.bones[idx].name.to_text();
    let expected = [
        ("左足ＩＫ", "左足首", vec!["左ひざ", "左足"]),
        ("左つま先ＩＫ", "左つま先", vec!["左足首"]),
        ("右足ＩＫ", "右足首", vec!["右ひざ", "右足"]),
        ("右つま先ＩＫ", "右つま先", vec!["右足首"]),
    ];
    for (chain, (ik, effector, links)) in model.ik_chains.iter().zip(&expected) {
        assert_eq!(name(chain.ik_bone), *ik);
        assert_eq!(name(chain.effector), *effector);
        assert_eq!(chain.links.iter().map(|&l| name(l)).collect::<Vec<_>>(), *links);
        assert_eq!(chain.iterations, 40);
        assert!((chain.limit - 0.1).abs() < 1e-6);
        assert_eq!(model.bones[chain.ik_bone].bone_type, BoneType::IkHandle);
    }
    let centre = model.bone_index("センター").unwrap();
    assert_eq!(centre, 1);
    assert_eq!(model.bones[centre].parent, Some(0));
    assert!((model.bones[centre].position[1] - 8.582).abs() < 1e-3);
    // The twist followers of Mei: 右腕捩1..3 follow 右腕捩 by 25, 50 and 75 percent.
    let twist = model.bone_index("右腕捩").unwrap();
    for (bone, percent) in [("右腕捩1", 25), ("右腕捩2", 50), ("右腕捩3", 75)] {
        let b = &model.bones[model.bone_index(bone).unwrap()];
        assert_eq!(b.bone_type, BoneType::FollowRotate);
        assert_eq!((b.child as usize, b.target), (twist, percent));
    }
    let eye = &model.bones[model.bone_index("左目").unwrap()];
    assert_eq!(eye.bone_type, BoneType::UnderRotate);
    assert_eq!(eye.target as usize, model.bone_index("両目").unwrap());
    // Parents come before children in bone_order.
    let order = model.bone_order();
    let mut seen = vec![false; model.bones.len()];
    for &b in &order {
        if let Some(p) = model.bones[b].parent {
            assert!(seen[p], "bone {b} before its parent {p}");
        }
        seen[b] = true;
    }
}

#[test]
fn pmd_truncated_anywhere_before_the_ik_end_is_an_error_naming_the_section() {
    let data = mei_bytes();
    let ik_end = pmd_ik_end(&data);
    // Every offset in the header, the bones and the IK chains; a sparse sample inside the vertex data.
    // The bone count sits before the 142 bone records and the 58 bytes of Mei's IK section.
    let bone_count_at = ik_end - 58 - 142 * 39 - 2;
    let bones_start = bone_count_at;
    let mut offsets: Vec<usize> = (0..300).collect();
    offsets.extend((300..bones_start).step_by(997));
    offsets.extend(bones_start - 4..ik_end);
    for &cut in &offsets {
        match PmdModel::from_bytes(&data[..cut], "cut.pmd") {
            Err(MmdError::Truncated { file, section, offset, needed, len, .. }) => {
                assert_eq!(file, "cut.pmd");
                assert_eq!(len, cut);
                assert!(offset + needed > cut, "cut {cut}: the field at {offset}+{needed} would fit");
                let expected_section = if cut < 283 {
                    "header"
                } else if cut >= bone_count_at && cut < ik_end - 58 {
                    "bones"
                } else if cut >= ik_end - 58 {
                    "IK chains"
                } else {
                    section
                };
                assert_eq!(section, expected_section, "cut at {cut}");
            }
            other => panic!("cut at {cut}: expected a truncation error, got {other:?}"),
        }
    }
    // After the IK section the reader has what it needs.
    for cut in [ik_end, ik_end + 1, ik_end + 1000] {
        let model = PmdModel::from_bytes(&data[..cut], "cut.pmd").unwrap();
        assert_eq!(model.bones.len(), 142);
    }
}

#[test]
fn pmd_errors_name_the_record_and_field() {
    let data = mei_bytes();
    let ik_end = pmd_ik_end(&data);
    let bones_start = ik_end - 58 - 142 * 39;
    // A cut inside bone 5's position.
    let cut = bones_start + 5 * 39 + 30;
    let err = PmdModel::from_bytes(&data[..cut], "mei.pmd").unwrap_err().to_string();
    assert!(err.contains("mei.pmd") && err.contains("bones") && err.contains("record 5"), "{err}");
    assert!(err.contains("position"), "{err}");

    // Bone 7's parent set to 500: out of range.
    let mut bad = data.clone();
    bad[bones_start + 7 * 39 + 20..bones_start + 7 * 39 + 22].copy_from_slice(&500i16.to_le_bytes());
    let err = PmdModel::from_bytes(&bad, "bad.pmd").unwrap_err();
    assert!(
        matches!(&err, MmdError::Invalid { section: "bones", field: "parent", record, .. } if record == "record 7")
    );

    // Bone 1 (centre) made the child of bone 2 (groove), whose parent is bone 1: a cycle.
    let mut cyclic = data.clone();
    cyclic[bones_start + 39 + 20..bones_start + 39 + 22].copy_from_slice(&2i16.to_le_bytes());
    let err = PmdModel::from_bytes(&cyclic, "cyclic.pmd").unwrap_err().to_string();
    assert!(err.contains("cycle"), "{err}");

    // The second link of IK chain 0 pointing past the bones.
    let chains_start = ik_end - 56;
    let mut bad_link = data.clone();
    bad_link[chains_start + 13..chains_start + 15].copy_from_slice(&(-7i16).to_le_bytes());
    let err = PmdModel::from_bytes(&bad_link, "link.pmd").unwrap_err();
    assert!(
        matches!(&err, MmdError::Invalid { section: "IK chains", field: "link", record, .. } if record == "record 0, link 1"),
        "{err}"
    );

    let err = PmdModel::from_bytes(b"Pmx 2.0 not a pmd", "x.pmx").unwrap_err();
    assert!(matches!(err, MmdError::BadMagic { format: "PMD", .. }));
    // A huge vertex count is a truncation error, not an allocation.
    let mut huge = data[..300].to_vec();
    huge[283..287].copy_from_slice(&u32::MAX.to_le_bytes());
    let err = PmdModel::from_bytes(&huge, "huge.pmd").unwrap_err();
    assert!(matches!(err, MmdError::Truncated { section: "vertices", .. }));
    assert!(
        PmdModel::read_file("/nonexistent/x.pmd").unwrap_err().to_string().contains("/nonexistent/x.pmd")
    );
}

/// Offsets at which a VMD file may end: after the header and after each complete section.
fn vmd_boundaries(data: &[u8]) -> Vec<usize> {
    let u32_at = |o: usize| u32::from_le_bytes(data[o..o + 4].try_into().unwrap()) as usize;
    let mut out = vec![50];
    let mut o = 50;
    for size in [111, 23, 61, 28, 9] {
        if o == data.len() {
            return out;
        }
        o += 4 + u32_at(o) * size;
        out.push(o);
    }
    if o < data.len() {
        let n = u32_at(o);
        o += 4;
        for _ in 0..n {
            o += 5;
            o += 4 + u32_at(o) * 21;
        }
        out.push(o);
    }
    out
}

#[test]
fn vendored_motions_read_with_their_key_counts() {
    for (file, n_bone_keys, n_morph_keys, last_frame) in [
        ("mei_greeting.vmd", 376, 21, 60),
        ("mei_idle_boredom.vmd", 172, 78, 120),
        ("mei_bye.vmd", 463, 78, 70),
    ] {
        let motion = VmdMotion::read_file(format!("{DATA}/{file}")).unwrap();
        assert_eq!(motion.model_name.to_text(), "Mei", "{file}");
        assert_eq!(motion.bone_keys.len(), n_bone_keys, "{file}");
        assert_eq!(motion.morph_keys.len(), n_morph_keys, "{file}");
        assert_eq!(motion.last_bone_frame(), last_frame, "{file}");
        assert!(motion.camera_keys.is_empty() && motion.ik_keys.is_empty());
        for key in &motion.bone_keys {
            let n = key.rotation.iter().map(|v| v * v).sum::<f32>().sqrt();
            assert!((n - 1.0).abs() < 1e-3, "{file}: key {:?} has |q| = {n}", key.name.to_text());
        }
    }
}

#[test]
fn vmd_truncated_at_every_offset_is_ok_only_at_section_boundaries() {
    let data = std::fs::read(format!("{DATA}/mei_greeting.vmd")).unwrap();
    // Add an IK section so that its boundary is exercised too.
    let mut motion = VmdMotion::from_bytes(&data, "g.vmd").unwrap();
    motion.ik_keys.push(VmdIkKey {
        frame: 3,
        show: 1,
        switches: vec![(MmdName::encode("左足ＩＫ", 20).unwrap(), false)],
    });
    for data in [data, motion.to_bytes()] {
        let boundaries = vmd_boundaries(&data);
        // Every offset of the header and the first keys, every 7th after that, and the bytes around each
        // section boundary.
        let mut cuts: Vec<usize> = (0..2000).chain((2000..=data.len()).step_by(7)).collect();
        for &boundary in &boundaries {
            cuts.extend(boundary.saturating_sub(5)..=(boundary + 5).min(data.len()));
        }
        for cut in cuts {
            let result = VmdMotion::from_bytes(&data[..cut], "cut.vmd");
            if boundaries.contains(&cut) {
                assert!(result.is_ok(), "cut at section boundary {cut}: {result:?}");
            } else {
                match result {
                    Err(MmdError::Truncated { file, len, .. }) => {
                        assert_eq!((file.as_str(), len), ("cut.vmd", cut))
                    }
                    other => panic!("cut at {cut}: expected a truncation error, got {other:?}"),
                }
            }
        }
    }
}

#[test]
fn vmd_errors_name_section_record_and_field() {
    let data = std::fs::read(format!("{DATA}/mei_greeting.vmd")).unwrap();
    let cut = 54 + 3 * 111 + 20;
    let err = VmdMotion::from_bytes(&data[..cut], "g.vmd").unwrap_err().to_string();
    assert!(err.contains("g.vmd") && err.contains("bone keys") && err.contains("record 3"), "{err}");
    assert!(err.contains("position"), "{err}");
    let cut = 54 + 376 * 111 + 4 + 23 * 2 + 17;
    let err = VmdMotion::from_bytes(&data[..cut], "g.vmd").unwrap_err().to_string();
    assert!(err.contains("morph keys") && err.contains("record 2") && err.contains("frame"), "{err}");
    let mut old = data.clone();
    old[..30].copy_from_slice(b"Vocaloid Motion Data file\0\0\0\0\0");
    assert!(matches!(VmdMotion::from_bytes(&old, "old.vmd"), Err(MmdError::BadMagic { format: "VMD", .. })));
    let mut nan = data.clone();
    nan[54 + 111 + 19..54 + 111 + 23].copy_from_slice(&f32::NAN.to_le_bytes());
    let err = VmdMotion::from_bytes(&nan, "nan.vmd").unwrap_err().to_string();
    assert!(err.contains("record 1") && err.contains("non-finite"), "{err}");
}

#[test]
fn linear_interpolation_bytes_are_those_mmd_writes() {
    use csgn_mmd::{LINEAR_INTERPOLATION, interpolation_bytes};
    let motion = VmdMotion::read_file(format!("{DATA}/mei_greeting.vmd")).unwrap();
    assert_eq!(motion.bone_keys[0].interpolation, LINEAR_INTERPOLATION);
    let bytes = interpolation_bytes([[1, 2, 3, 4], [5, 6, 7, 8], [9, 10, 11, 12], [13, 14, 15, 16]]);
    let key = VmdBoneKey { interpolation: bytes, ..motion.bone_keys[0].clone() };
    for curve in 0..4 {
        let c = 4 * curve as u8;
        assert_eq!(key.curve(curve), [c + 1, c + 2, c + 3, c + 4]);
    }
}

#[test]
fn real_motions_survive_a_write_read_round_trip() {
    for file in ["mei_greeting.vmd", "mei_idle_boredom.vmd", "mei_bye.vmd"] {
        let motion = VmdMotion::read_file(format!("{DATA}/{file}")).unwrap();
        let again = VmdMotion::from_bytes(&motion.to_bytes(), "again.vmd").unwrap();
        assert_eq!(again, motion, "{file}");
    }
}

#[test]
fn names_match_on_their_fifteen_stored_bytes() {
    let short = MmdName::encode("左足", 15).unwrap();
    assert_eq!(short.as_bytes(), &[0x8d, 0xb6, 0x91, 0xab]);
    // 8 full-width characters are 16 bytes: too long for a VMD key.
    assert!(MmdName::encode("左人差し指先端部", 15).is_err());
    let long_model_name = MmdName::encode("左人差し指先端部", 20).unwrap();
    let cut_field: [u8; 15] = long_model_name.to_field();
    let stored = MmdName::from_field(&cut_field);
    assert!(!stored.matches_in_field(&long_model_name, 15));
    assert!(short.matches_in_field(&MmdName::encode("左足", 20).unwrap(), 15));
    // Filler after the NUL is ignored.
    let mut field = [0xfdu8; 15];
    field[..4].copy_from_slice(short.as_bytes());
    field[4] = 0;
    assert_eq!(MmdName::from_field(&field), short);
    assert!(MmdName::encode("emoji 🙂", 20).is_err());
}

fn arb_name() -> impl Strategy<Value = MmdName> {
    prop::sample::select(vec!["センター", "左足ＩＫ", "上半身2", "head", "", "右人指３"])
        .prop_map(|s| MmdName::encode(s, 15).unwrap())
}

fn arb_bone_key() -> impl Strategy<Value = VmdBoneKey> {
    (
        arb_name(),
        any::<u32>(),
        prop::array::uniform3(-100f32..100.0),
        prop::array::uniform4(-1f32..1.0),
        any::<[u8; 32]>(),
    )
        .prop_map(|(name, frame, position, rotation, half)| {
            let mut interpolation = [0u8; 64];
            interpolation[..32].copy_from_slice(&half);
            interpolation[32..].copy_from_slice(&half);
            VmdBoneKey { name, frame, position, rotation, interpolation }
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn vmd_write_read_round_trip(
        bone_keys in prop::collection::vec(arb_bone_key(), 0..20),
        morphs in prop::collection::vec((arb_name(), any::<u32>(), -1f32..2.0), 0..5),
        ik in prop::collection::vec((any::<u32>(), any::<u8>(), prop::collection::vec((arb_name(), any::<bool>()), 0..4)), 0..3),
    ) {
        let motion = VmdMotion {
            model_name: MmdName::encode("初音ミク", 20).unwrap(),
            bone_keys,
            morph_keys: morphs.into_iter().map(|(name, frame, weight)| VmdMorphKey { name, frame, weight }).collect(),
            ik_keys: ik.into_iter().map(|(frame, show, switches)| VmdIkKey { frame, show, switches }).collect(),
            ..VmdMotion::default()
        };
        let bytes = motion.to_bytes();
        prop_assert_eq!(VmdMotion::from_bytes(&bytes, "p.vmd").unwrap(), motion);
    }

    #[test]
    fn vmd_reader_never_panics_on_corrupted_bytes(flips in prop::collection::vec((0usize..4000, any::<u8>()), 1..8), cut in 0usize..5000) {
        let mut data = std::fs::read(format!("{DATA}/mei_idle_boredom.vmd")).unwrap();
        for (pos, byte) in flips {
            let pos = pos % data.len();
            data[pos] = byte;
        }
        let cut = cut.min(data.len());
        let _ = VmdMotion::from_bytes(&data[..cut], "corrupt.vmd");
    }

    #[test]
    fn pmd_reader_never_panics_on_corrupted_bone_bytes(flips in prop::collection::vec((0usize..6000, any::<u8>()), 1..8)) {
        let mut data = mei_bytes();
        let ik_end = pmd_ik_end(&data);
        for (pos, byte) in flips {
            data[ik_end - 1 - pos] = byte;
        }
        let _ = PmdModel::from_bytes(&data, "corrupt.pmd");
    }
}
