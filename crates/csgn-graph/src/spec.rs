//! User-given skeletons: the serde [`SkeletonSpec`] format, read from JSON or TOML strings.
//!
//! A spec names the skeleton, lists the joint names (their order fixes the joint indices, 0-based),
//! gives the bones either as `edges` (pairs of joints) or as `parents` (one entry per joint), and names
//! the centre joint. Wherever a joint is referred to, either its name (a string) or its 0-based index
//! (a non-negative integer) may be used. In `parents`, the root is written `-1` (or `null` in JSON).
//! Unknown fields are rejected.
//!
//! TOML, with edges:
//! ```
//! let spec = r#"
//! name = "stick-figure"
//! joints = ["pelvis", "chest", "head", "left_hand", "right_hand"]
//! edges = [["pelvis", "chest"], ["chest", "head"], ["chest", "left_hand"], [1, 4]]
//! centre = "chest"
//! "#;
//! let skeleton = csgn_graph::Skeleton::from_toml_str(spec)?;
//! assert_eq!(skeleton.n_joints(), 5);
//! assert_eq!(skeleton.edges(), &[(0, 1), (1, 2), (1, 3), (1, 4)]);
//! assert_eq!(skeleton.centre(), 1);
//! # Ok::<(), csgn_graph::GraphError>(())
//! ```
//!
//! JSON, with a parent list (a tree, as from a BVH hierarchy):
//! ```
//! let spec = r#"{
//!   "name": "stick-figure",
//!   "joints": ["pelvis", "chest", "head"],
//!   "parents": [null, "pelvis", 1],
//!   "centre": 1
//! }"#;
//! let skeleton = csgn_graph::Skeleton::from_json_str(spec)?;
//! assert_eq!(skeleton.parents(), Some(&[None, Some(0), Some(1)][..]));
//! # Ok::<(), csgn_graph::GraphError>(())
//! ```

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::{GraphError, Skeleton};

/// A reference to a joint in a spec: its 0-based index or its name.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum JointRef {
    /// A 0-based joint index.
    Index(usize),
    /// A joint name.
    Name(String),
}

/// A parent entry in a spec: `-1` for the root, a 0-based joint index, or a joint name. In JSON the
/// root may also be written `null` (the entry is then `None`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParentRef {
    /// `-1` for the root, otherwise a 0-based joint index.
    Index(i64),
    /// A joint name.
    Name(String),
}

/// A user-given skeleton as written in JSON or TOML; see the [module documentation](self) for the
/// format. [`SkeletonSpec::to_skeleton`] validates it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkeletonSpec {
    /// Name of the skeleton.
    pub name: String,
    /// Joint names; their order gives the joint indices.
    pub joints: Vec<String>,
    /// Undirected bones as pairs of joints (either order). Give this or `parents`, not both; a
    /// single-joint skeleton may give neither.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges: Option<Vec<[JointRef; 2]>>,
    /// Parent of each joint (`-1`, or `null` in JSON, for the root). Give this or `edges`, not both.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parents: Option<Vec<Option<ParentRef>>>,
    /// The centre joint of the spatial partition.
    pub centre: JointRef,
}

impl SkeletonSpec {
    /// Parses a spec from a JSON string (no validation beyond the format; see [`Self::to_skeleton`]).
    pub fn from_json_str(s: &str) -> Result<SkeletonSpec, GraphError> {
        serde_json::from_str(s).map_err(|e| GraphError::Parse {
            format: "JSON",
            message: csgn_fs::shorten_tokens(&e.to_string()),
        })
    }

    /// Parses a spec from a TOML string (no validation beyond the format; see [`Self::to_skeleton`]).
    pub fn from_toml_str(s: &str) -> Result<SkeletonSpec, GraphError> {
        toml::from_str(s).map_err(|e| GraphError::Parse {
            format: "TOML",
            message: csgn_fs::located_message(s, e.span().map(|r| r.start), e.message()),
        })
    }

    /// The spec as pretty-printed JSON.
    pub fn to_json_string(&self) -> Result<String, GraphError> {
        serde_json::to_string_pretty(self).map_err(|e| GraphError::Write {
            skeleton: self.name.clone(),
            format: "JSON",
            message: e.to_string(),
        })
    }

    /// The spec as TOML.
    pub fn to_toml_string(&self) -> Result<String, GraphError> {
        toml::to_string(self).map_err(|e| GraphError::Write {
            skeleton: self.name.clone(),
            format: "TOML",
            message: e.to_string(),
        })
    }

    /// Resolves joint references and validates the result as a [`Skeleton`].
    pub fn to_skeleton(&self) -> Result<Skeleton, GraphError> {
        let name = self.name.as_str();
        crate::skeleton::check_names(name, &self.joints)?;
        let by_name: HashMap<&str, usize> =
            self.joints.iter().enumerate().map(|(joint_idx, n)| (n.as_str(), joint_idx)).collect();
        let resolve = |joint: &JointRef, context: &dyn Fn() -> String| -> Result<usize, GraphError> {
            match joint {
                JointRef::Index(index) => Ok(*index),
                JointRef::Name(joint_name) => {
                    by_name.get(joint_name.as_str()).copied().ok_or_else(|| GraphError::UnknownJoint {
                        skeleton: name.to_string(),
                        context: context(),
                        name: joint_name.clone(),
                    })
                }
            }
        };
        let centre = match &self.centre {
            JointRef::Index(index) => *index,
            JointRef::Name(joint_name) => {
                *by_name.get(joint_name.as_str()).ok_or_else(|| GraphError::CentreNotAJoint {
                    skeleton: name.to_string(),
                    centre: joint_name.clone(),
                    n_joints: self.joints.len(),
                })?
            }
        };
        match (&self.edges, &self.parents) {
            (Some(_), Some(_)) => Err(GraphError::EdgesAndParents { skeleton: name.to_string() }),
            (None, Some(parents)) => {
                let mut resolved = Vec::with_capacity(parents.len());
                for (joint_idx, parent) in parents.iter().enumerate() {
                    let context = || format!("parent of joint {joint_idx}");
                    resolved.push(match parent {
                        None | Some(ParentRef::Index(-1)) => None,
                        Some(ParentRef::Index(value)) if *value < 0 => {
                            return Err(GraphError::BadParent {
                                skeleton: name.to_string(),
                                joint: joint_idx,
                                value: *value,
                            });
                        }
                        Some(ParentRef::Index(value)) => {
                            Some(usize::try_from(*value).map_err(|_| GraphError::BadParent {
                                skeleton: name.to_string(),
                                joint: joint_idx,
                                value: *value,
                            })?)
                        }
                        Some(ParentRef::Name(joint_name)) => {
                            Some(resolve(&JointRef::Name(joint_name.clone()), &context)?)
                        }
                    });
                }
                Skeleton::from_parents(name, self.joints.clone(), resolved, centre)
            }
            (edges, None) => {
                let mut resolved = Vec::new();
                for (edge_idx, [a, b]) in edges.iter().flatten().enumerate() {
                    let context = || format!("edge {edge_idx}");
                    resolved.push((resolve(a, &context)?, resolve(b, &context)?));
                }
                Skeleton::from_edges(name, self.joints.clone(), resolved, centre)
            }
        }
    }
}

impl From<Skeleton> for SkeletonSpec {
    /// Writes every joint reference by name; a tree keeps its parent list (root as `-1`).
    fn from(skeleton: Skeleton) -> SkeletonSpec {
        let names = skeleton.joint_names();
        let by_name = |joint_idx: usize| names[joint_idx].clone();
        let (edges, parents) = match skeleton.parents() {
            Some(parents) => (
                None,
                Some(
                    parents
                        .iter()
                        .map(|p| Some(p.map_or(ParentRef::Index(-1), |p| ParentRef::Name(by_name(p)))))
                        .collect(),
                ),
            ),
            None => (
                Some(
                    skeleton
                        .edges()
                        .iter()
                        .map(|&(a, b)| [JointRef::Name(by_name(a)), JointRef::Name(by_name(b))])
                        .collect(),
                ),
                None,
            ),
        };
        SkeletonSpec {
            name: skeleton.name().to_string(),
            joints: names.to_vec(),
            edges,
            parents,
            centre: JointRef::Name(by_name(skeleton.centre())),
        }
    }
}

impl TryFrom<SkeletonSpec> for Skeleton {
    type Error = GraphError;

    fn try_from(spec: SkeletonSpec) -> Result<Skeleton, GraphError> {
        spec.to_skeleton()
    }
}
