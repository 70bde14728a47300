//! The fiducial on the workpiece: an AprilTag of a given family, id and printed size.

use nalgebra::Vector3;

pub use crate::family::Family;
use crate::VisionError;

/// A square tag: family, id and the edge of its black square (m). The marker frame: origin at
/// the centre, x right and y up on the printed face, z out of it (towards a camera that reads
/// it) — OpenCV's ArUco convention.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Marker {
    /// The family.
    pub family: Family,
    /// The id within the family.
    pub id: u32,
    /// Edge of the black square (m).
    pub size: f64,
}

impl Default for Marker {
    /// Tag 0 of tag36h11, 8 cm.
    fn default() -> Self {
        Self {
            family: Family::Tag36h11,
            id: 0,
            size: 0.08,
        }
    }
}

impl Marker {
    /// The black square's corners in the marker frame (m), in OpenCV's order: top left, top
    /// right, bottom right, bottom left as printed.
    pub fn corners(&self) -> [Vector3<f64>; 4] {
        let h = self.size / 2.0;
        [
            Vector3::new(-h, h, 0.0),
            Vector3::new(h, h, 0.0),
            Vector3::new(h, -h, 0.0),
            Vector3::new(-h, -h, 0.0),
        ]
    }

    /// The printed tag as the renderer samples it.
    pub fn texture(&self) -> Result<Texture, VisionError> {
        if !(self.size.is_finite() && self.size > 0.0) {
            return Err(VisionError::field("marker.size", "must be finite and > 0"));
        }
        let im = crate::ffi::tag_image(self.family, self.id).ok_or_else(|| {
            VisionError::field(
                "marker.id",
                format!("{} has no tag {}", self.family.name(), self.id),
            )
        })?;
        let cell = self.size / im.border as f64;
        Ok(Texture {
            total: im.total,
            cell,
            half: 0.5 * im.total as f64 * cell,
            cells: im.cells,
        })
    }
}

/// A tag's printed image on its plane: `total × total` cells of `cell` metres, the black square
/// and the white quiet zone around it; outside it the workpiece's background shows.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// Cells across, the quiet zone included.
    pub total: usize,
    /// Edge of a cell (m).
    pub cell: f64,
    /// Half the printed edge, quiet zone included (m).
    pub half: f64,
    /// Grey level of each cell, row by row, the top row (+y) first.
    pub cells: Vec<u8>,
}

impl Texture {
    /// The grey level at marker-plane point `(x, y)` (m), `None` off the print.
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> Option<u8> {
        self.cell(x, y).map(|k| self.cells[k])
    }

    /// The index into [`Self::cells`] of the cell at `(x, y)` (m), `None` off the print.
    #[inline]
    pub fn cell(&self, x: f64, y: f64) -> Option<usize> {
        let c = (x + self.half) / self.cell;
        let r = (self.half - y) / self.cell;
        if c >= 0.0 && r >= 0.0 {
            let (c, r) = (c as usize, r as usize);
            if c < self.total && r < self.total {
                return Some(r * self.total + c);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tag_image_has_a_black_border_inside_a_white_quiet_zone() {
        let t = Marker::default().texture().unwrap();
        assert_eq!(t.total, 10);
        let at = |r: usize, c: usize| t.cells[r * t.total + c];
        for k in 0..10 {
            assert_eq!(at(0, k), 255);
            assert_eq!(at(9, k), 255);
        }
        for k in 1..9 {
            assert_eq!(at(1, k), 0);
            assert_eq!(at(8, k), 0);
            assert_eq!(at(k, 1), 0);
        }
        assert!((t.half - 0.05).abs() < 1e-12);
    }

    #[test]
    fn unknown_ids_and_families_are_errors() {
        let m = Marker {
            id: 100_000,
            ..Marker::default()
        };
        assert!(m.texture().unwrap_err().to_string().contains("marker.id"));
        assert!(Family::from_name("aruco").is_err());
        let m = Marker {
            size: -1.0,
            ..Marker::default()
        };
        assert!(m.texture().is_err());
    }
}
