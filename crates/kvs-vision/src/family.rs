//! The AprilTag families the detector reads.

use crate::VisionError;

/// An AprilTag family the detector reads (the AprilRobotics library's own).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Family {
    /// 36 bits, minimum Hamming distance 11: the usual choice (587 ids).
    Tag36h11,
    /// 25 bits, distance 9 (35 ids).
    Tag25h9,
    /// 16 bits, distance 5 (30 ids): coarse cells, read from farther away, more false positives.
    Tag16h5,
}

impl Family {
    /// The family's name as the AprilTag library and OpenCV's `DICT_APRILTAG_*` spell it.
    pub fn name(&self) -> &'static str {
        match self {
            Family::Tag36h11 => "tag36h11",
            Family::Tag25h9 => "tag25h9",
            Family::Tag16h5 => "tag16h5",
        }
    }

    /// The family named `name` (`tag36h11`, `tag25h9`, `tag16h5`).
    pub fn from_name(name: &str) -> Result<Self, VisionError> {
        match name {
            "tag36h11" | "apriltag_36h11" => Ok(Family::Tag36h11),
            "tag25h9" | "apriltag_25h9" => Ok(Family::Tag25h9),
            "tag16h5" | "apriltag_16h5" => Ok(Family::Tag16h5),
            _ => Err(VisionError::field(
                "marker.family",
                format!("{name:?}: one of tag36h11, tag25h9, tag16h5"),
            )),
        }
    }
}
