//! JSON/TOML spec parsing and round trips, serde of skeletons and pyramids, and DOT export.

use csgn_graph::{GraphPyramid, JointRef, Skeleton, SkeletonSpec};

const TOML_SPEC: &str = r#"
name = "stick-figure"
joints = ["pelvis", "chest", "head", "left_hand", "right_hand", "left_foot", "right_foot"]
edges = [
    ["pelvis", "chest"],
    ["chest", "head"],
    ["chest", "left_hand"],
    [1, 4],
    ["left_foot", "pelvis"],
    [0, "right_foot"],
]
centre = "chest"
"#;

const JSON_SPEC: &str = r#"{
  "name": "stick-figure",
  "joints": ["pelvis", "chest", "head", "left_hand", "right_hand", "left_foot", "right_foot"],
  "edges": [["pelvis", "chest"], ["chest", "head"], ["chest", "left_hand"], [1, 4],
            ["left_foot", "pelvis"], [0, "right_foot"]],
  "centre": 1
}"#;

#[test]
fn json_and_toml_specs_give_the_same_skeleton() {
    let from_toml = Skeleton::from_toml_str(TOML_SPEC).expect("valid TOML spec");
    let from_json = Skeleton::from_json_str(JSON_SPEC).expect("valid JSON spec");
    assert_eq!(from_toml, from_json);
    assert_eq!(from_toml.edges(), &[(0, 1), (0, 5), (0, 6), (1, 2), (1, 3), (1, 4)]);
    assert_eq!(from_toml.centre(), 1);
    assert_eq!(from_toml.joint_index("right_foot"), Some(6));
    assert_eq!(from_toml.neighbours(0), &[1, 5, 6]);
}

#[test]
fn skeletons_round_trip_through_json_and_toml() {
    let edge_graph = Skeleton::from_toml_str(TOML_SPEC).expect("valid");
    for skeleton in [Skeleton::ntu25(), Skeleton::ntu25_stgcn_hands(), edge_graph] {
        let json = skeleton.to_json_string().expect("writes JSON");
        assert_eq!(Skeleton::from_json_str(&json).expect("reads JSON back"), skeleton, "{json}");
        let toml = skeleton.to_toml_string().expect("writes TOML");
        assert_eq!(Skeleton::from_toml_str(&toml).expect("reads TOML back"), skeleton, "{toml}");
        // serde on the type itself goes through the same spec.
        let value = serde_json::to_string(&skeleton).expect("serialises");
        assert_eq!(serde_json::from_str::<Skeleton>(&value).expect("deserialises"), skeleton);
    }
}

#[test]
fn written_specs_use_joint_names() {
    let spec = Skeleton::ntu25().to_spec();
    assert_eq!(spec.centre, JointRef::Name("SpineShoulder".into()));
    assert!(spec.edges.is_none());
    let parents = spec.parents.as_ref().expect("a tree keeps its parents");
    assert_eq!(parents.len(), 25);
    let toml = Skeleton::ntu25().to_toml_string().expect("writes");
    assert!(toml.contains("parents = [-1, \"SpineBase\""), "{toml}");
    let graph = Skeleton::from_json_str(JSON_SPEC).expect("valid").to_spec();
    assert_eq!(graph.edges.as_ref().map(Vec::len), Some(6));
    assert_eq!(
        SkeletonSpec::from_json_str(&serde_json::to_string(&graph).expect("writes")).expect("reads"),
        graph
    );
}

#[test]
fn parent_specs_accept_names_indices_minus_one_and_null() {
    let json = r#"{"name": "t", "joints": ["r", "a", "b"], "parents": [null, "r", 1], "centre": "a"}"#;
    let toml = "name = \"t\"\njoints = [\"r\", \"a\", \"b\"]\nparents = [-1, \"r\", 1]\ncentre = \"a\"\n";
    let a = Skeleton::from_json_str(json).expect("valid");
    let b = Skeleton::from_toml_str(toml).expect("valid");
    assert_eq!(a, b);
    assert_eq!(a.parents(), Some(&[None, Some(0), Some(1)][..]));
    assert_eq!(a.edges(), &[(0, 1), (1, 2)]);
}

#[test]
fn pyramids_round_trip_through_serde() {
    let pyramid = GraphPyramid::build(&Skeleton::ntu25_stgcn_hands());
    let json = serde_json::to_string(&pyramid).expect("serialises");
    assert_eq!(serde_json::from_str::<GraphPyramid>(&json).expect("deserialises"), pyramid);
    let level = pyramid.level(2).clone();
    let json = serde_json::to_string(&level).expect("serialises");
    assert_eq!(serde_json::from_str::<csgn_graph::PyramidLevel>(&json).expect("deserialises"), level);
}

#[test]
fn skeleton_dot_mentions_every_joint_and_edge() {
    let skeleton = Skeleton::ntu25();
    let dot = skeleton.to_dot();
    assert!(dot.starts_with("graph \"ntu25\" {"), "{dot}");
    assert!(dot.trim_end().ends_with('}'));
    for (joint_idx, name) in skeleton.joint_names().iter().enumerate() {
        assert!(dot.contains(&format!("  v{joint_idx} [label=\"{joint_idx}: {name}\"")), "joint {name}");
    }
    for &(a, b) in skeleton.edges() {
        assert!(dot.contains(&format!("  v{a} -- v{b};")), "edge {a}-{b}");
    }
    assert_eq!(dot.matches(" -- ").count(), skeleton.edges().len());
    assert!(dot.contains("v20 [label=\"20: SpineShoulder\", shape=doublecircle]"));
}

#[test]
fn level_dot_mentions_every_kept_joint_and_level_edge() {
    let skeleton = Skeleton::ntu25();
    let pyramid = GraphPyramid::build(&skeleton);
    for level_idx in 0..pyramid.n_levels() {
        let level = pyramid.level(level_idx);
        let dot = pyramid.level_to_dot(level_idx, &skeleton);
        assert!(dot.starts_with(&format!("graph \"ntu25 level {level_idx}\" {{")), "{dot}");
        for (local, &joint) in level.kept().iter().enumerate() {
            let name = &skeleton.joint_names()[joint];
            assert!(dot.contains(&format!("  v{local} [label=\"{joint}: {name}\"")), "{dot}");
        }
        for &(a, b) in level.edges() {
            assert!(dot.contains(&format!("  v{a} -- v{b};")), "{dot}");
        }
        assert_eq!(dot.matches(" -- ").count(), level.edges().len());
    }
}

#[test]
fn dot_escapes_quotes_in_names() {
    let names = vec!["say \"hi\"".to_string(), "back\\slash".to_string()];
    let skeleton = Skeleton::from_edges("q\"uote", names, vec![(0, 1)], 0).expect("valid");
    let dot = skeleton.to_dot();
    assert!(dot.contains("graph \"q\\\"uote\""), "{dot}");
    assert!(dot.contains("label=\"0: say \\\"hi\\\"\""), "{dot}");
    assert!(dot.contains("label=\"1: back\\\\slash\""), "{dot}");
}
