//! Every validation error of `Skeleton` construction and of spec parsing.

use csgn_graph::{GraphError, GraphPyramid, Skeleton};

fn names(n: usize) -> Vec<String> {
    (0..n).map(|v| format!("j{v}")).collect()
}

#[test]
fn valid_path_is_accepted() {
    let skeleton = Skeleton::from_edges("path", names(3), vec![(1, 0), (1, 2)], 1).expect("valid");
    // Edges are normalised to (a < b) and sorted.
    assert_eq!(skeleton.edges(), &[(0, 1), (1, 2)]);
    assert_eq!(skeleton.parents(), None);
    assert_eq!(skeleton.name(), "path");
}

#[test]
fn single_joint_is_valid() {
    let skeleton = Skeleton::from_edges("dot", names(1), vec![], 0).expect("valid");
    assert_eq!(GraphPyramid::build(&skeleton).sizes(), vec![1]);
}

#[test]
fn empty_skeleton() {
    let err = Skeleton::from_edges("none", vec![], vec![], 0).unwrap_err();
    assert_eq!(err, GraphError::Empty { skeleton: "none".into() });
    let err = Skeleton::from_parents("none", vec![], vec![], 0).unwrap_err();
    assert!(matches!(err, GraphError::Empty { .. }));
    assert!(err.to_string().contains("no joints"));
}

#[test]
fn out_of_range_edge_joint() {
    let err = Skeleton::from_edges("s", names(3), vec![(0, 1), (1, 3)], 0).unwrap_err();
    assert_eq!(
        err,
        GraphError::JointOutOfRange { skeleton: "s".into(), context: "edge 1".into(), index: 3, n_joints: 3 }
    );
    assert!(err.to_string().contains("edge 1"), "{err}");
}

#[test]
fn out_of_range_parent() {
    let err = Skeleton::from_parents("s", names(3), vec![None, Some(0), Some(7)], 0).unwrap_err();
    assert_eq!(
        err,
        GraphError::JointOutOfRange {
            skeleton: "s".into(),
            context: "parent of joint 2".into(),
            index: 7,
            n_joints: 3
        }
    );
}

#[test]
fn duplicate_joint_names() {
    let joint_names = vec!["a".to_string(), "b".to_string(), "a".to_string()];
    let err = Skeleton::from_edges("s", joint_names, vec![(0, 1), (1, 2)], 0).unwrap_err();
    assert_eq!(
        err,
        GraphError::DuplicateJoint { skeleton: "s".into(), name: "a".into(), first: 0, second: 2 }
    );
}

#[test]
fn empty_joint_name() {
    let joint_names = vec!["a".to_string(), String::new()];
    let err = Skeleton::from_edges("s", joint_names, vec![(0, 1)], 0).unwrap_err();
    assert_eq!(err, GraphError::EmptyJointName { skeleton: "s".into(), index: 1 });
}

#[test]
fn self_loop() {
    let err = Skeleton::from_edges("s", names(3), vec![(0, 1), (2, 2), (1, 2)], 0).unwrap_err();
    assert_eq!(
        err,
        GraphError::SelfLoop { skeleton: "s".into(), context: "edge 1".into(), joint: 2, name: "j2".into() }
    );
    let err = Skeleton::from_parents("s", names(2), vec![None, Some(1)], 0).unwrap_err();
    assert!(matches!(err, GraphError::SelfLoop { joint: 1, .. }), "{err:?}");
}

#[test]
fn duplicate_edge_in_either_orientation() {
    let err = Skeleton::from_edges("s", names(3), vec![(0, 1), (1, 2), (1, 0)], 0).unwrap_err();
    assert_eq!(
        err,
        GraphError::DuplicateEdge {
            skeleton: "s".into(),
            context: "edge 2".into(),
            first_context: "edge 0".into(),
            a: 0,
            b: 1
        }
    );
    // A two-cycle in a parent list repeats an edge.
    let err = Skeleton::from_parents("s", names(3), vec![None, Some(2), Some(1)], 0).unwrap_err();
    assert!(matches!(err, GraphError::DuplicateEdge { a: 1, b: 2, .. }), "{err:?}");
}

#[test]
fn disconnected_graph() {
    let err = Skeleton::from_edges("s", names(5), vec![(0, 1), (2, 3), (3, 4)], 0).unwrap_err();
    assert_eq!(
        err,
        GraphError::Disconnected {
            skeleton: "s".into(),
            joint: 2,
            name: "j2".into(),
            n_reached: 2,
            n_joints: 5
        }
    );
    // A longer cycle in a parent list, away from the root, disconnects the root.
    let err = Skeleton::from_parents("s", names(4), vec![None, Some(2), Some(3), Some(1)], 0).unwrap_err();
    assert!(matches!(err, GraphError::Disconnected { joint: 1, n_reached: 1, .. }), "{err:?}");
    // Two joints and no edge.
    let err = Skeleton::from_edges("s", names(2), vec![], 0).unwrap_err();
    assert!(matches!(err, GraphError::Disconnected { joint: 1, .. }), "{err:?}");
}

#[test]
fn centre_not_a_joint() {
    let err = Skeleton::from_edges("s", names(2), vec![(0, 1)], 2).unwrap_err();
    assert_eq!(err, GraphError::CentreNotAJoint { skeleton: "s".into(), centre: "2".into(), n_joints: 2 });
    let err = Skeleton::from_parents("s", names(2), vec![None, Some(0)], 5).unwrap_err();
    assert!(matches!(err, GraphError::CentreNotAJoint { .. }));
}

#[test]
fn parent_list_of_wrong_length() {
    let err = Skeleton::from_parents("s", names(3), vec![None, Some(0)], 0).unwrap_err();
    assert_eq!(
        err,
        GraphError::LengthMismatch { skeleton: "s".into(), what: "parents", expected: 3, found: 2 }
    );
}

#[test]
fn parent_list_needs_exactly_one_root() {
    let err = Skeleton::from_parents("s", names(3), vec![None, Some(0), None], 0).unwrap_err();
    assert_eq!(err, GraphError::RootCount { skeleton: "s".into(), n_roots: 2 });
    let err = Skeleton::from_parents("s", names(2), vec![Some(1), Some(0)], 0).unwrap_err();
    assert_eq!(err, GraphError::RootCount { skeleton: "s".into(), n_roots: 0 });
}

#[test]
fn spec_errors_name_the_field() {
    let unknown = r#"{"name": "s", "joints": ["a", "b"], "edges": [["a", "c"]], "centre": "a"}"#;
    assert_eq!(
        Skeleton::from_json_str(unknown).unwrap_err(),
        GraphError::UnknownJoint { skeleton: "s".into(), context: "edge 0".into(), name: "c".into() }
    );
    let unknown_parent = r#"{"name": "s", "joints": ["a", "b"], "parents": [null, "x"], "centre": "a"}"#;
    assert_eq!(
        Skeleton::from_json_str(unknown_parent).unwrap_err(),
        GraphError::UnknownJoint {
            skeleton: "s".into(),
            context: "parent of joint 1".into(),
            name: "x".into()
        }
    );
    let bad_centre = r#"{"name": "s", "joints": ["a", "b"], "edges": [["a", "b"]], "centre": "z"}"#;
    assert_eq!(
        Skeleton::from_json_str(bad_centre).unwrap_err(),
        GraphError::CentreNotAJoint { skeleton: "s".into(), centre: "z".into(), n_joints: 2 }
    );
    let both = "name = \"s\"\njoints = [\"a\", \"b\"]\nedges = [[0, 1]]\nparents = [-1, 0]\ncentre = 0\n";
    assert_eq!(
        Skeleton::from_toml_str(both).unwrap_err(),
        GraphError::EdgesAndParents { skeleton: "s".into() }
    );
    let bad_parent = "name = \"s\"\njoints = [\"a\", \"b\"]\nparents = [-1, -2]\ncentre = 0\n";
    assert_eq!(
        Skeleton::from_toml_str(bad_parent).unwrap_err(),
        GraphError::BadParent { skeleton: "s".into(), joint: 1, value: -2 }
    );
    // A spec with neither edges nor parents is an edgeless graph: fine for one joint, disconnected else.
    let lonely = r#"{"name": "s", "joints": ["a"], "centre": 0}"#;
    assert_eq!(Skeleton::from_json_str(lonely).expect("valid").n_joints(), 1);
    let two = r#"{"name": "s", "joints": ["a", "b"], "centre": 0}"#;
    assert!(matches!(Skeleton::from_json_str(two).unwrap_err(), GraphError::Disconnected { .. }));
    // Duplicate names are reported before name lookups.
    let dup = r#"{"name": "s", "joints": ["a", "a"], "edges": [["a", "a"]], "centre": 0}"#;
    assert!(matches!(Skeleton::from_json_str(dup).unwrap_err(), GraphError::DuplicateJoint { .. }));
}

#[test]
fn malformed_specs_report_the_parser_message() {
    let err = Skeleton::from_json_str("{\"name\": \"s\",\n \"joints\": [1, }").unwrap_err();
    let GraphError::Parse { format, message } = &err else { panic!("expected a parse error, got {err:?}") };
    assert_eq!(*format, "JSON");
    assert!(message.contains("line 2"), "{message}");

    let err = Skeleton::from_toml_str("name = \"s\"\njoints = [\"a\"]\ncentre = 0\ncolour = \"red\"\n")
        .unwrap_err();
    let GraphError::Parse { format, message } = &err else { panic!("expected a parse error, got {err:?}") };
    assert_eq!(*format, "TOML");
    assert!(message.contains("colour"), "unknown fields are rejected: {message}");

    let err = Skeleton::from_toml_str("name = \"s\"\njoints = [\"a\"]\n").unwrap_err();
    assert!(err.to_string().contains("centre"), "{err}");
}

#[test]
fn deserialising_an_invalid_skeleton_fails() {
    let json = r#"{"name": "s", "joints": ["a", "b", "c"], "edges": [["a", "b"]], "centre": "a"}"#;
    let err = serde_json::from_str::<Skeleton>(json).unwrap_err();
    assert!(err.to_string().contains("disconnected"), "{err}");
}

#[test]
fn deserialising_an_inconsistent_pyramid_fails() {
    let pyramid = GraphPyramid::build(&Skeleton::ntu25());
    let mut value = serde_json::to_value(&pyramid).expect("serialises");
    // Drop the top level: the pyramid then ends at 5 vertices.
    value["levels"].as_array_mut().expect("levels").pop();
    let err = serde_json::from_value::<GraphPyramid>(value.clone()).unwrap_err();
    assert!(err.to_string().contains("one vertex"), "{err}");
    // A level that keeps a joint its finer level lacks.
    value["levels"][2]["kept"] = serde_json::json!([5, 9, 13, 17, 21]);
    let err = serde_json::from_value::<GraphPyramid>(value).unwrap_err();
    assert!(err.to_string().contains("invalid pyramid level"), "{err}");
}

#[test]
fn deserialising_an_invalid_level_fails() {
    let disconnected = r#"{"kept": [0, 3, 5], "edges": [[0, 1]], "centre": 0}"#;
    let err = serde_json::from_str::<csgn_graph::PyramidLevel>(disconnected).unwrap_err();
    assert!(err.to_string().contains("vertex 2 cannot be reached"), "{err}");
    let unsorted = r#"{"kept": [3, 0], "edges": [[0, 1]], "centre": 0}"#;
    let err = serde_json::from_str::<csgn_graph::PyramidLevel>(unsorted).unwrap_err();
    assert!(err.to_string().contains("ascending"), "{err}");
    let bad_centre = r#"{"kept": [0, 3], "edges": [[0, 1]], "centre": 2}"#;
    assert!(serde_json::from_str::<csgn_graph::PyramidLevel>(bad_centre).is_err());
    // Inside a pyramid, the error names the level.
    let mut value = serde_json::to_value(GraphPyramid::build(&Skeleton::ntu25())).expect("serialises");
    value["levels"][1]["edges"] = serde_json::json!([[0, 0]]);
    let err = serde_json::from_value::<GraphPyramid>(value).unwrap_err();
    assert!(err.to_string().contains("invalid pyramid level 1: edge (0, 0)"), "{err}");
}

#[test]
fn parse_errors_are_one_line_and_quote_tokens_short() {
    // Found by `cargo xtask fuzz --target skeleton`: TOML's message spanned several lines and
    // quoted the whole source line (a megabyte of joint names).
    let joints: Vec<String> = (0..20_000).map(|v| format!("\"j{v}\"")).collect();
    let toml = format!("name = \"s\"\njoints = [{}, \ncentre = 0\n", joints.join(", "));
    let message = Skeleton::from_toml_str(&toml).unwrap_err().to_string();
    assert!(!message.contains('\n') && message.len() < 300, "{message}");
    assert!(message.starts_with("cannot parse skeleton spec as TOML: line "), "{message}");
    let long_key = format!("name = \"s\"\njoints = [\"a\"]\ncentre = 0\n{} = 1\n", "k".repeat(5000));
    let message = Skeleton::from_toml_str(&long_key).unwrap_err().to_string();
    assert!(!message.contains('\n') && message.len() < 400 && message.contains("line 4"), "{message}");
    let json = format!(r#"{{"name": "s", "joints": ["a"], "centre": 0, "{}": 1}}"#, "k".repeat(5000));
    let message = Skeleton::from_json_str(&json).unwrap_err().to_string();
    assert!(!message.contains('\n') && message.len() < 400 && message.contains("line 1"), "{message}");
}

#[test]
fn names_in_messages_are_cut() {
    let long = "n".repeat(10_000);
    let err = Skeleton::from_edges(&long, vec!["a".into(), "a".into()], vec![(0, 1)], 0).unwrap_err();
    let message = err.to_string();
    assert!(message.len() < 200 && message.contains("... (10000 bytes)"), "{message}");
    let joint = "j".repeat(10_000);
    let err = Skeleton::from_edges("s", vec![joint.clone(), joint], vec![(0, 1)], 0).unwrap_err();
    assert!(err.to_string().len() < 200, "{err}");
}

#[test]
fn joint_and_edge_counts_are_bounded() {
    // A 60,000-joint spec made the dense partition matrices abort the process, and a complete graph
    // of 300 joints took minutes to coarsen.
    let n = csgn_graph::MAX_JOINTS + 1;
    let chain: Vec<(usize, usize)> = (1..n).map(|j| (j - 1, j)).collect();
    let err = Skeleton::from_edges("big", names(n), chain.clone(), 0).unwrap_err();
    assert_eq!(
        err,
        GraphError::TooManyJoints { skeleton: "big".into(), n_joints: n, max: csgn_graph::MAX_JOINTS }
    );
    assert!(err.to_string().contains(&format!("{n} joints")), "{err}");
    let parents = (0..n).map(|j| j.checked_sub(1)).collect();
    assert!(matches!(
        Skeleton::from_parents("big", names(n), parents, 0).unwrap_err(),
        GraphError::TooManyJoints { .. }
    ));
    // The largest chain accepted builds its pyramid.
    let n = csgn_graph::MAX_JOINTS;
    let skeleton = Skeleton::from_edges("chain", names(n), chain[..n - 1].to_vec(), 0).expect("valid");
    assert_eq!(GraphPyramid::build(&skeleton).sizes()[0], n);
    // A complete graph of 65 joints has 2080 bones, more than MAX_EDGES.
    let complete: Vec<(usize, usize)> = (0..65).flat_map(|a| (a + 1..65).map(move |b| (a, b))).collect();
    assert!(complete.len() > csgn_graph::MAX_EDGES);
    let err = Skeleton::from_edges("dense", names(65), complete, 0).unwrap_err();
    assert!(matches!(err, GraphError::TooManyEdges { n_edges: 2080, .. }), "{err}");
}
