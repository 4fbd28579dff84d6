//! The frame every source yields.

/// One RGB8 frame of image space, row-major, `width * height * 3` bytes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    /// 0-based index in its source.
    pub index: u64,
    /// Seconds on the source's clock (frame i of an F fps video is i/F).
    pub timestamp: f64,
    pub width: u32,
    pub height: u32,
    /// Packed RGB, 3 bytes a pixel, no row padding.
    pub rgb: Vec<u8>,
}

impl Frame {
    /// Checks that `rgb` holds exactly `width * height * 3` bytes.
    pub fn new(index: u64, timestamp: f64, width: u32, height: u32, rgb: Vec<u8>) -> Option<Self> {
        let expected = (width as usize).checked_mul(height as usize)?.checked_mul(3)?;
        (rgb.len() == expected).then_some(Self { index, timestamp, width, height, rgb })
    }

    /// OpenCV's grayscale (`COLOR_RGB2GRAY`): Y = 0.299 R + 0.587 G + 0.114 B
    /// in fixed point with rounding, as cv::cvtColor computes it (the engine's
    /// CPU twin of the GPU gray kernel, so both sides agree).
    pub fn gray(&self) -> Vec<u8> {
        self.rgb.chunks_exact(3).map(|p| rgb_to_gray(p[0], p[1], p[2])).collect()
    }
}

/// OpenCV 4's fixed-point RGB -> gray of one pixel (see
/// [`marionette_engine::pyramid::cpu::gray_pixel`]).
pub fn rgb_to_gray(r: u8, g: u8, b: u8) -> u8 {
    marionette_engine::pyramid::cpu::gray_pixel(r, g, b)
}
