//! The two places this crate reaches into the AprilTag C library past the `apriltag` crate's safe
//! API: the printed image of a tag (`apriltag_to_image`, so the texture is the one the detector
//! decodes, not a copy of it) and moving a detector to another thread.
#![allow(unsafe_code)]

use apriltag_sys as sys;

use crate::family::Family;

/// A tag's printed image, one pixel per cell: `total × total` grey levels (0 or 255) row by row,
/// top row first, with the white quiet zone; `border` is the edge of the black square in cells.
pub(crate) struct TagImage {
    pub total: usize,
    pub border: usize,
    pub cells: Vec<u8>,
}

/// The image of tag `id` of `family`, or `None` if the family has no such id.
pub(crate) fn tag_image(family: Family, id: u32) -> Option<TagImage> {
    // SAFETY: the family is created and destroyed here and never escapes; the image returned by
    // `apriltag_to_image` is read within its width, height and stride and then destroyed.
    unsafe {
        let (create, destroy): (
            unsafe extern "C" fn() -> *mut sys::apriltag_family_t,
            unsafe extern "C" fn(*mut sys::apriltag_family_t),
        ) = match family {
            Family::Tag36h11 => (sys::tag36h11_create, sys::tag36h11_destroy),
            Family::Tag25h9 => (sys::tag25h9_create, sys::tag25h9_destroy),
            Family::Tag16h5 => (sys::tag16h5_create, sys::tag16h5_destroy),
        };
        let fam = create();
        if fam.is_null() {
            return None;
        }
        let out = if id < (*fam).ncodes {
            let border = (*fam).width_at_border as usize;
            let im = sys::apriltag_to_image(fam, id as i32);
            if im.is_null() {
                None
            } else {
                let (w, h, stride) = ((*im).width as usize, (*im).height as usize, (*im).stride);
                let mut cells = Vec::with_capacity(w * h);
                for row in 0..h {
                    let p = (*im).buf.add(row * stride as usize);
                    cells.extend_from_slice(core::slice::from_raw_parts(p, w));
                }
                sys::image_u8_destroy(im);
                (w == h).then_some(TagImage {
                    total: w,
                    border,
                    cells,
                })
            }
        } else {
            None
        };
        destroy(fam);
        out
    }
}

/// The `apriltag` crate's detector and the image it reads, movable to another thread.
pub(crate) struct SendDetector {
    pub det: apriltag::Detector,
    pub image: apriltag::Image,
}

// SAFETY: the C detector and the image are heap memory owned by this value and used through
// `&mut` only (the detector's worker pool is joined inside every `detect` call), so moving them
// between threads is sound; the value is not `Sync` (shared use would race on the buffers).
unsafe impl Send for SendDetector {}

/// `det` with the quad detector's least black–white difference set to `levels` (the library's
/// own field; the `apriltag` crate's setter writes its angle thresholds wrongly, so it is not
/// used).
pub(crate) fn with_min_contrast(det: apriltag::Detector, levels: u8) -> apriltag::Detector {
    let ptr = det.into_raw();
    // SAFETY: `ptr` is the detector just released by `into_raw`; the field is plain data, and
    // `from_raw` takes the pointer back into an owning value.
    unsafe {
        (*ptr.as_ptr()).qtp.min_white_black_diff = levels as i32;
        apriltag::Detector::from_raw(ptr.as_ptr())
    }
}
