//! The Robotiq 2F-85 parallel gripper as convex parts in its TCP frame, at any finger opening.
//!
//! **Owns:** the gripper description file format (`config/gripper.toml`, embedded as the
//! default), its validation, the TCP pose on the flange and the parts' geometry as a function of
//! the opening. **Must not touch:** poses of the arm or of objects, parry worlds, collision
//! queries (see `collision`), grasp choice (see `grasp`).
//!
//! **Main types:** [`Gripper`], [`GripperPart`], [`GripperPartKind`], [`Side`], [`GripperError`].
//!
//! Frames: the TCP frame has its origin midway between the two pads' centres, z = approach
//! direction (out of the flange, into the object), y = closing axis, x = y × z. The TCP's z axis
//! must be the flange's z axis (a 2F-85 on its coupling only sits rotated about it, or offset).
//! Parts are boxes and a cylinder that enclose the real gripper (see the file's comments for the
//! sources and rounding). The left finger is on +y, the right on −y; at opening `w` the inner pad
//! faces lie at exactly y = ±w/2.

use super::primitive::Primitive;
use crate::config_error::{FieldError, join};
use crate::geometry::Pose;
use nalgebra::{Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The embedded default description (config/gripper.toml).
const ROBOTIQ_2F85_TOML: &str = include_str!("../../config/gripper.toml");

/// Errors of gripper description files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GripperError {
    /// The file could not be read.
    #[error("{path}: cannot read gripper description")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not TOML of the gripper schema (syntax, unknown, missing or mistyped field).
    #[error("{path}: not a valid gripper description")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's error (it names the field, line and column).
        #[source]
        source: Box<toml::de::Error>,
    },
    /// Fields have invalid values; every one found is listed.
    #[error("{path}: {}", join(errors))]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Every invalid field.
        errors: Vec<FieldError>,
    },
}

/// One finger of the two.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Side {
    /// The finger on +y of the TCP frame.
    Left,
    /// The finger on −y of the TCP frame.
    Right,
}

impl Side {
    /// +1 for [`Side::Left`], −1 for [`Side::Right`]: the sign of the finger's y in the TCP frame.
    pub fn sign(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }
}

/// What a gripper part is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum GripperPartKind {
    /// A fixed part: the coupling or the body (palm). Does not move with the opening.
    Palm,
    /// A finger link behind a pad; moves with the opening along y.
    Finger(Side),
    /// A finger pad, whose inner face touches the grasped object; moves with the opening along y.
    Pad(Side),
}

impl GripperPartKind {
    /// The finger this part moves with, `None` for fixed parts. A moving part at opening `w` is
    /// the part at opening 0 translated by `side.sign() · w/2` along the TCP's y.
    pub fn side(self) -> Option<Side> {
        match self {
            GripperPartKind::Palm => None,
            GripperPartKind::Finger(s) | GripperPartKind::Pad(s) => Some(s),
        }
    }
}

/// One convex part of the gripper, placed in the TCP frame.
#[derive(Clone, Debug, PartialEq)]
pub struct GripperPart {
    /// Its name, e.g. `palm`, `left_pad` (used in collision reports).
    pub name: &'static str,
    /// What it is.
    pub kind: GripperPartKind,
    /// The primitive's frame in the TCP frame.
    pub part_in_tcp: Pose,
    /// Its shape, metres.
    pub primitive: Primitive,
}

/// The description file as written (see config/gripper.toml for the meaning of every field).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGripper {
    name: String,
    stroke: f64,
    tcp_in_flange: RawPose,
    coupling: RawCoupling,
    palm: RawPalm,
    pad: RawPad,
    finger: RawFinger,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPose {
    xyz: [f64; 3],
    #[serde(default)]
    rpy_deg: [f64; 3],
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCoupling {
    radius: f64,
    length: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPalm {
    width_x: f64,
    width_y: f64,
    front: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPad {
    width_x: f64,
    thickness_y: f64,
    length_z: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFinger {
    width_x: f64,
    thickness_y: f64,
}

/// A validated two-finger parallel gripper. Lengths in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct Gripper {
    name: String,
    stroke: f64,
    tcp_in_flange: Pose,
    coupling_radius: f64,
    coupling_length: f64,
    palm_half: [f64; 2],
    palm_front: f64,
    pad_size: [f64; 3],
    finger_size: [f64; 2],
}

/// Largest length accepted for any size, m.
const MAX_SIZE: f64 = 0.5;

impl Gripper {
    /// The Robotiq 2F-85 of the embedded `config/gripper.toml`.
    pub fn robotiq_2f85() -> Gripper {
        // The embedded file is covered by a test, so this cannot fail at run time.
        Self::from_toml_str(ROBOTIQ_2F85_TOML, Path::new("config/gripper.toml"))
            .expect("the embedded config/gripper.toml is valid")
    }

    /// Reads and validates a gripper description file.
    pub fn from_toml_file(path: &Path) -> Result<Gripper, GripperError> {
        let text = std::fs::read_to_string(path).map_err(|source| GripperError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates a description; `path` only names the source in errors.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Gripper, GripperError> {
        let raw: RawGripper = toml::from_str(text).map_err(|e| GripperError::Parse {
            path: path.to_path_buf(),
            source: Box::new(e),
        })?;
        raw.validate().map_err(|errors| GripperError::Invalid {
            path: path.to_path_buf(),
            errors,
        })
    }

    /// Its name (`robotiq_2f85`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The largest distance between the two pad faces, m.
    pub fn stroke(&self) -> f64 {
        self.stroke
    }

    /// The TCP pose in the flange (tool0) frame.
    pub fn tcp_in_flange(&self) -> Pose {
        self.tcp_in_flange
    }

    /// How far the pads reach past the TCP along its z (approach), m: half the pad length. A grasp
    /// whose TCP sits `pad_depth()` below an object's top has the pad tips level with it.
    pub fn pad_depth(&self) -> f64 {
        self.pad_size[2] / 2.0
    }

    /// How far the palm's front face lies behind the TCP along −z, m: an object between the pads
    /// may reach this far back before it touches the body.
    pub fn palm_front(&self) -> f64 {
        self.palm_front
    }

    /// The pad size, m: width along x, thickness along y, length along z.
    pub fn pad_size(&self) -> Vector3<f64> {
        Vector3::from(self.pad_size)
    }

    /// `opening` clamped to `[0, stroke]`; NaN becomes the stroke (fully open).
    pub fn clamp_opening(&self, opening: f64) -> f64 {
        if opening.is_nan() {
            self.stroke
        } else {
            opening.clamp(0.0, self.stroke)
        }
    }

    /// The gripper's parts in the TCP frame at `opening` (distance between the pad faces, m,
    /// clamped by [`Gripper::clamp_opening`]): coupling and palm (fixed), then left finger, left
    /// pad, right finger, right pad. Pads' inner faces lie at exactly y = ±opening/2.
    pub fn shapes(&self, opening: f64) -> Vec<GripperPart> {
        let w = self.clamp_opening(opening);
        let flange_z = -self.tcp_in_flange.translation.z;
        // The flange in the TCP frame: its axis is the TCP's z axis (validated).
        let flange_in_tcp = self.tcp_in_flange.inverse();
        let at = |x: f64, y: f64, z: f64| Pose::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity());
        let coupling_in_flange = at(0.0, 0.0, self.coupling_length / 2.0);
        let palm_back = flange_z + self.coupling_length;
        let palm_half_z = (-self.palm_front - palm_back) / 2.0;
        let mut parts = vec![
            GripperPart {
                name: "coupling",
                kind: GripperPartKind::Palm,
                part_in_tcp: flange_in_tcp * coupling_in_flange,
                primitive: Primitive::Cylinder {
                    half_length: self.coupling_length / 2.0,
                    radius: self.coupling_radius,
                },
            },
            GripperPart {
                name: "palm",
                kind: GripperPartKind::Palm,
                part_in_tcp: at(0.0, 0.0, palm_back + palm_half_z),
                primitive: Primitive::Cuboid {
                    half_extents: Vector3::new(self.palm_half[0], self.palm_half[1], palm_half_z),
                },
            },
        ];
        let [pad_x, pad_t, pad_l] = self.pad_size;
        let [finger_x, finger_t] = self.finger_size;
        // A finger runs from the palm's front face to the pads' tips.
        let finger_half_z = (pad_l / 2.0 + self.palm_front) / 2.0;
        let finger_z = pad_l / 2.0 - finger_half_z;
        for (side, finger_name, pad_name) in [
            (Side::Left, "left_finger", "left_pad"),
            (Side::Right, "right_finger", "right_pad"),
        ] {
            let s = side.sign();
            parts.push(GripperPart {
                name: finger_name,
                kind: GripperPartKind::Finger(side),
                part_in_tcp: at(0.0, s * (w / 2.0 + pad_t + finger_t / 2.0), finger_z),
                primitive: Primitive::Cuboid {
                    half_extents: Vector3::new(finger_x / 2.0, finger_t / 2.0, finger_half_z),
                },
            });
            parts.push(GripperPart {
                name: pad_name,
                kind: GripperPartKind::Pad(side),
                part_in_tcp: at(0.0, s * (w / 2.0 + pad_t / 2.0), 0.0),
                primitive: Primitive::Cuboid {
                    half_extents: Vector3::new(pad_x / 2.0, pad_t / 2.0, pad_l / 2.0),
                },
            });
        }
        parts
    }
}

/// Collects field errors.
struct Checker {
    errors: Vec<FieldError>,
}

impl Checker {
    /// A length in (0, MAX_SIZE].
    fn size(&mut self, field: &str, value: f64) {
        if !(value.is_finite() && value > 0.0 && value <= MAX_SIZE) {
            self.errors
                .push(FieldError::new(field, value, format!("0 < value <= {MAX_SIZE} m")));
        }
    }
}

impl RawGripper {
    fn validate(self) -> Result<Gripper, Vec<FieldError>> {
        let mut c = Checker { errors: Vec::new() };
        if self.name.trim().is_empty() {
            c.errors.push(FieldError::new("name", "\"\"", "a non-empty name"));
        }
        c.size("stroke", self.stroke);
        c.size("coupling.radius", self.coupling.radius);
        c.size("coupling.length", self.coupling.length);
        c.size("palm.width_x", self.palm.width_x);
        c.size("palm.width_y", self.palm.width_y);
        c.size("palm.front", self.palm.front);
        c.size("pad.width_x", self.pad.width_x);
        c.size("pad.thickness_y", self.pad.thickness_y);
        c.size("pad.length_z", self.pad.length_z);
        c.size("finger.width_x", self.finger.width_x);
        c.size("finger.thickness_y", self.finger.thickness_y);
        let [x, y, z] = self.tcp_in_flange.xyz;
        let [r, p, w] = self.tcp_in_flange.rpy_deg;
        if ![x, y, z].iter().all(|v| v.is_finite() && v.abs() <= 1.0) {
            c.errors.push(FieldError::new(
                "tcp_in_flange.xyz",
                format!("{:?}", self.tcp_in_flange.xyz),
                "3 finite numbers within 1 m",
            ));
        }
        if ![r, p, w].iter().all(|v| v.is_finite()) || r.abs() > 1e-9 || p.abs() > 1e-9 {
            c.errors.push(FieldError::new(
                "tcp_in_flange.rpy_deg",
                format!("{:?}", self.tcp_in_flange.rpy_deg),
                "roll = pitch = 0 and a finite yaw (the TCP's z is the flange's z)",
            ));
        }
        if c.errors.is_empty() {
            // The body must have a positive length between the coupling and the palm's face.
            let room = z - self.coupling.length - self.palm.front;
            if room <= 0.0 {
                c.errors.push(FieldError::new(
                    "tcp_in_flange.xyz[2]",
                    z,
                    format!(
                        "more than coupling.length + palm.front = {} m",
                        self.coupling.length + self.palm.front
                    ),
                ));
            }
            if self.palm.front < self.pad.length_z / 2.0 {
                c.errors.push(FieldError::new(
                    "palm.front",
                    self.palm.front,
                    format!("at least pad.length_z / 2 = {} m", self.pad.length_z / 2.0),
                ));
            }
        }
        if !c.errors.is_empty() {
            return Err(c.errors);
        }
        let rotation = Rotation3::from_euler_angles(0.0, 0.0, w.to_radians());
        Ok(Gripper {
            name: self.name,
            stroke: self.stroke,
            tcp_in_flange: Pose::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_rotation_matrix(&rotation),
            ),
            coupling_radius: self.coupling.radius,
            coupling_length: self.coupling.length,
            palm_half: [self.palm.width_x / 2.0, self.palm.width_y / 2.0],
            palm_front: self.palm.front,
            pad_size: [self.pad.width_x, self.pad.thickness_y, self.pad.length_z],
            finger_size: [self.finger.width_x, self.finger.thickness_y],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part<'a>(parts: &'a [GripperPart], name: &str) -> &'a GripperPart {
        parts.iter().find(|p| p.name == name).expect("part exists")
    }

    fn half(p: &GripperPart) -> Vector3<f64> {
        match p.primitive {
            Primitive::Cuboid { half_extents } => half_extents,
            other => panic!("{} is {other:?}, expected a cuboid", p.name),
        }
    }

    #[test]
    fn embedded_2f85_has_the_datasheet_stroke_and_tcp() {
        let g = Gripper::robotiq_2f85();
        assert_eq!(g.name(), "robotiq_2f85");
        assert_eq!(g.stroke(), 0.085);
        assert!((g.tcp_in_flange().translation.z - 0.150).abs() < 1e-12);
        assert!((g.pad_depth() - 0.019).abs() < 1e-12);
        let parts = g.shapes(0.05);
        assert_eq!(parts.len(), 6);
        assert!(parts.iter().all(|p| p.primitive.is_valid()), "{parts:?}");
    }

    #[test]
    fn pad_faces_sit_at_half_the_opening_and_clamp_to_the_stroke() {
        let g = Gripper::robotiq_2f85();
        for (opening, expected) in [(0.0, 0.0), (0.04, 0.04), (0.085, 0.085), (0.2, 0.085), (-1.0, 0.0)] {
            let parts = g.shapes(opening);
            for (name, sign) in [("left_pad", 1.0), ("right_pad", -1.0)] {
                let p = part(&parts, name);
                let inner = p.part_in_tcp.translation.y - sign * half(p).y;
                assert!(
                    (inner - sign * expected / 2.0).abs() < 1e-12,
                    "{name} at {opening}: {inner}"
                );
                assert!(p.part_in_tcp.translation.z.abs() < 1e-12);
            }
            // Fingers lie outside their pads, never in the gap between them.
            let f = part(&parts, "left_finger");
            assert!(f.part_in_tcp.translation.y - half(f).y >= expected / 2.0 - 1e-12);
        }
        assert_eq!(g.clamp_opening(f64::NAN), 0.085);
    }

    #[test]
    fn body_spans_from_the_flange_to_the_palm_face() {
        let g = Gripper::robotiq_2f85();
        let parts = g.shapes(0.085);
        let palm = part(&parts, "palm");
        let (z, hz) = (palm.part_in_tcp.translation.z, half(palm).z);
        assert!((z + hz + g.palm_front()).abs() < 1e-12, "palm face at {}", z + hz);
        assert!((z - hz - (-0.150 + 0.014)).abs() < 1e-12, "palm back at {}", z - hz);
        let coupling = part(&parts, "coupling");
        assert!((coupling.part_in_tcp.translation.z - (-0.150 + 0.007)).abs() < 1e-12);
        // Fingers reach from the palm face to the pad tips.
        let f = part(&parts, "right_finger");
        let (fz, fh) = (f.part_in_tcp.translation.z, half(f).z);
        assert!((fz + fh - g.pad_depth()).abs() < 1e-12);
        assert!((fz - fh + g.palm_front()).abs() < 1e-12);
    }

    #[test]
    fn bad_files_name_the_field_and_value() {
        let good = ROBOTIQ_2F85_TOML;
        let path = Path::new("g.toml");
        let err = Gripper::from_toml_str(&good.replace("stroke = 0.085", "stroke = -0.085"), path).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("g.toml") && msg.contains("stroke = -0.085, expected 0 < value <= 0.5 m"),
            "{msg}"
        );

        let err = Gripper::from_toml_str(&good.replace("front = 0.045", "front = nan"), path).unwrap_err();
        assert!(err.to_string().contains("palm.front = NaN"), "{err}");

        let err = Gripper::from_toml_str(&good.replace("[finger]", "[finger]\ncolour = 1"), path).unwrap_err();
        assert!(matches!(err, GripperError::Parse { .. }), "{err:?}");
        let source = std::error::Error::source(&err)
            .map(|s| s.to_string())
            .unwrap_or_default();
        assert!(source.contains("colour"), "{source}");

        let err = Gripper::from_toml_str(
            &good.replace("rpy_deg = [0.0, 0.0, 0.0]", "rpy_deg = [0.0, 90.0, 0.0]"),
            path,
        )
        .unwrap_err();
        assert!(err.to_string().contains("tcp_in_flange.rpy_deg"), "{err}");

        let err = Gripper::from_toml_str(&good.replace("0.150]", "0.05]"), path).unwrap_err();
        assert!(err.to_string().contains("tcp_in_flange.xyz[2] = 0.05"), "{err}");

        let missing = Gripper::from_toml_file(Path::new("/nonexistent/gripper.toml")).unwrap_err();
        assert!(matches!(missing, GripperError::Read { .. }));
    }

    #[test]
    fn yaw_of_the_tcp_turns_the_coupling_only_about_z() {
        let text = ROBOTIQ_2F85_TOML.replace("rpy_deg = [0.0, 0.0, 0.0]", "rpy_deg = [0.0, 0.0, 90.0]");
        let g = Gripper::from_toml_str(&text, Path::new("g.toml")).expect("valid");
        let coupling = g
            .shapes(0.0)
            .into_iter()
            .find(|p| p.name == "coupling")
            .expect("coupling");
        let axis = coupling.part_in_tcp.rotation * Vector3::z();
        assert!((axis - Vector3::z()).norm() < 1e-12);
    }
}
