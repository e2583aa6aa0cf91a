//! Vehicle models as data: a TOML file lists named masses and the springs between them (or
//! between a mass and the `barrier` node), so the 3-mass / 6-spring SISAME topology is one model
//! among any others that load.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use super::spring::{Magnifier, Spring, SpringSpec};
use super::VehicleError;

/// The node name of the rigid wall (barrier test) or the interface plane (head-on).
pub(crate) const BARRIER: &str = "barrier";

/// A lumped mass as written in a model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MassSpec {
    pub(crate) name: String,
    pub(crate) kg: f64,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub(crate) note: String,
}

/// A model file's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    pub(crate) name: String,
    #[serde(default)]
    pub(crate) description: String,
    /// Where the numbers come from (calibration targets, tags as in the references).
    #[serde(default)]
    pub(crate) source: String,
    /// The occupant-compartment mass whose pulse is the subject pulse.
    pub(crate) subject: String,
    /// Dynamic magnifier of every spring that does not set its own.
    #[serde(default)]
    pub(crate) magnifier: Magnifier,
    #[serde(rename = "mass")]
    pub(crate) masses: Vec<MassSpec>,
    #[serde(rename = "spring")]
    pub springs: Vec<SpringSpec>,
}

/// Either end of a spring.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Node {
    Mass(usize),
    Barrier,
}

/// A spring with its ends resolved.
#[derive(Debug, Clone)]
pub(crate) struct Link {
    pub(crate) rear: usize,
    pub(crate) front: Node,
    pub(crate) spring: Spring,
}

/// A validated model ready to simulate.
#[derive(Debug, Clone)]
pub struct VehicleModel {
    pub spec: ModelSpec,
    /// The file it came from (or `<embedded …>`), for messages.
    pub(crate) origin: PathBuf,
    /// Factor on every spring force (1 = as written).
    pub(crate) stiffness: f64,
    pub(crate) mass_kg: Vec<f64>,
    pub(crate) links: Vec<Link>,
    pub(crate) subject: usize,
}

impl VehicleModel {
    /// Read and validate a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, VehicleError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| VehicleError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text, path)
    }

    /// Parse and validate model TOML; `origin` labels errors.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self, VehicleError> {
        let spec: ModelSpec = toml::from_str(text).map_err(|e| VehicleError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_spec(spec, origin)
    }

    /// Validate a spec.
    pub fn from_spec(spec: ModelSpec, origin: &Path) -> Result<Self, VehicleError> {
        Self::build(spec, origin.to_path_buf(), 1.0)
    }

    fn build(spec: ModelSpec, origin: PathBuf, stiffness: f64) -> Result<Self, VehicleError> {
        let fail = |message: String| VehicleError::Model {
            path: origin.clone(),
            message,
        };
        if spec.masses.is_empty() {
            return Err(fail("model has no [[mass]]".into()));
        }
        let mut mass_kg = Vec::with_capacity(spec.masses.len());
        for (i, m) in spec.masses.iter().enumerate() {
            if m.name == BARRIER {
                return Err(fail(format!(
                    "mass #{}: `{BARRIER}` is the wall node, not a mass name",
                    i + 1
                )));
            }
            if spec.masses[..i].iter().any(|o| o.name == m.name) {
                return Err(fail(format!(
                    "mass #{}: name `{}` is used twice",
                    i + 1,
                    m.name
                )));
            }
            if !(m.kg.is_finite() && m.kg > 0.0) {
                return Err(fail(format!(
                    "mass `{}`: kg = {} must be positive",
                    m.name, m.kg
                )));
            }
            mass_kg.push(m.kg);
        }
        let index = |name: &str| spec.masses.iter().position(|m| m.name == name);
        let names = || {
            spec.masses
                .iter()
                .map(|m| m.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let subject = index(&spec.subject).ok_or_else(|| {
            fail(format!(
                "subject `{}` is not a mass (masses: {})",
                spec.subject,
                names()
            ))
        })?;
        spec.magnifier
            .validate()
            .map_err(|source| VehicleError::Spec {
                path: origin.clone(),
                at: "[magnifier]".into(),
                source,
            })?;
        let mut links = Vec::with_capacity(spec.springs.len());
        for (i, s) in spec.springs.iter().enumerate() {
            let at = format!("spring #{} `{}`", i + 1, s.name);
            if spec.springs[..i].iter().any(|o| o.name == s.name) {
                return Err(fail(format!("{at}: name is used twice")));
            }
            let rear = index(&s.rear).ok_or_else(|| {
                fail(format!(
                    "{at}: rear `{}` is not a mass (masses: {})",
                    s.rear,
                    names()
                ))
            })?;
            let front = if s.front == BARRIER {
                Node::Barrier
            } else {
                Node::Mass(index(&s.front).ok_or_else(|| {
                    fail(format!(
                        "{at}: front `{}` is neither `{BARRIER}` nor a mass (masses: {})",
                        s.front,
                        names()
                    ))
                })?)
            };
            if front == Node::Mass(rear) {
                return Err(fail(format!("{at}: connects `{}` to itself", s.rear)));
            }
            let spring = Spring::compile(s, &spec.magnifier, stiffness).map_err(|source| {
                VehicleError::Spec {
                    path: origin.clone(),
                    at: at.clone(),
                    source,
                }
            })?;
            links.push(Link {
                rear,
                front,
                spring,
            });
        }
        if !links.iter().any(|l| l.front == Node::Barrier) {
            return Err(fail(format!(
                "no spring has front = \"{BARRIER}\": the model cannot touch a barrier"
            )));
        }
        Ok(VehicleModel {
            spec,
            origin,
            stiffness,
            mass_kg,
            links,
            subject,
        })
    }

    /// The same model with every spring force multiplied by `factor` (on top of any factor
    /// already applied).
    pub fn scaled(&self, factor: f64) -> Result<Self, VehicleError> {
        let mut m = Self::build(
            self.spec.clone(),
            self.origin.clone(),
            self.stiffness * factor,
        )?;
        if factor != 1.0 {
            m.spec.name = format!("{} ×{factor}", self.spec.name);
        }
        Ok(m)
    }

    pub(crate) fn name(&self) -> &str {
        &self.spec.name
    }

    pub fn total_mass_kg(&self) -> f64 {
        self.mass_kg.iter().sum()
    }

    pub(crate) fn subject_mass_kg(&self) -> f64 {
        self.mass_kg[self.subject]
    }

    pub(crate) fn n_masses(&self) -> usize {
        self.mass_kg.len()
    }

    /// The model as TOML (for `fsm extract --out`); the stiffness factor is not written, so
    /// write only unscaled models.
    pub fn to_toml(&self) -> Result<String, VehicleError> {
        toml::to_string(&self.spec).map_err(|e| VehicleError::Parse {
            path: self.origin.clone(),
            message: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_MASS: &str = r#"
name = "t"
subject = "body"
[magnifier]
form = "linear"
c_s_per_m = 0.01
[[mass]]
name = "body"
kg = 1000.0
[[mass]]
name = "engine"
kg = 200.0
[[spring]]
name = "front"
rear = "body"
front = "barrier"
curve = [[0.0, 0.0], [0.5, 300.0]]
unload_kn_per_m = 5000.0
[[spring]]
name = "mount"
rear = "engine"
front = "body"
curve = [[0.0, 0.0], [0.1, 100.0]]
unload_kn_per_m = 1000.0
"#;

    #[test]
    fn loads_any_topology_and_names_bad_references() {
        let m = VehicleModel::from_toml(TWO_MASS, Path::new("t.toml")).unwrap();
        assert_eq!(m.total_mass_kg(), 1200.0);
        assert_eq!(m.links.len(), 2);
        assert_eq!(m.links[1].front, Node::Mass(0));
        let bad = TWO_MASS.replace("front = \"body\"", "front = \"bdy\"");
        let e = VehicleModel::from_toml(&bad, Path::new("t.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml") && e.contains("spring #2 `mount`") && e.contains("`bdy`"));
        let bad = TWO_MASS.replace("kg = 200.0", "kg = -2.0");
        let e = VehicleModel::from_toml(&bad, Path::new("t.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("mass `engine`"), "{e}");
        let bad = TWO_MASS.replace("unload_kn_per_m = 5000.0", "unlod = 5000.0");
        assert!(VehicleModel::from_toml(&bad, Path::new("t.toml")).is_err());
    }

    #[test]
    fn round_trips_through_toml() {
        let m = VehicleModel::from_toml(TWO_MASS, Path::new("t.toml")).unwrap();
        let again = VehicleModel::from_toml(&m.to_toml().unwrap(), Path::new("u.toml")).unwrap();
        assert_eq!(again.spec, m.spec);
        let s = m.scaled(0.85).unwrap();
        assert!((s.stiffness - 0.85).abs() < 1e-15);
    }
}
