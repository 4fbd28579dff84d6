//! A coarse occupancy grid of a byte image (skin mask or back-projection):
//! per cell of `cell` x `cell` pixels, the count of pixels at or above a
//! threshold. The host finds blobs on this grid (hand acquisition and
//! re-acquisition) from a readback of a few kilobytes instead of a frame.

use wgpu::util::DeviceExt;

use crate::{Gpu, GpuError};

/// The WGSL source (`shaders/cells.wgsl`).
pub const SHADER: &str = include_str!("../../shaders/cells.wgsl");
/// The shader's workgroup size (8 x 8 cells).
pub const WORKGROUP: u32 = 8;

/// Grid geometry for a `width` x `height` image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GridShape {
    pub width: u32,
    pub height: u32,
    pub cell: u32,
    pub cols: u32,
    pub rows: u32,
}

impl GridShape {
    pub fn new(width: u32, height: u32, cell: u32) -> Result<Self, GpuError> {
        if width == 0 || height == 0 || cell == 0 {
            return Err(GpuError::Input {
                kernel: "cells",
                reason: format!("grid of cell {cell} over a {width}x{height} image"),
            });
        }
        Ok(Self { width, height, cell, cols: width.div_ceil(cell), rows: height.div_ceil(cell) })
    }

    pub fn len(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A rectangle `(x, y, w, h)` in pixels; may reach outside the image.
pub type Rect = [i32; 4];

/// `rect` clipped to a `width` x `height` image as pixel bounds
/// `(x0, y0, x1, y1)`, end exclusive; `None` when nothing is left.
pub fn clip_rect(rect: &Rect, width: i64, height: i64) -> Option<(i64, i64, i64, i64)> {
    let &[x, y, rw, rh] = rect;
    let (x0, y0) = (i64::from(x).max(0), i64::from(y).max(0));
    let (x1, y1) = ((i64::from(x) + i64::from(rw)).min(width), (i64::from(y) + i64::from(rh)).min(height));
    (x1 > x0 && y1 > y0).then_some((x0, y0, x1, y1))
}

/// The most rectangles one [`RectMask`] dispatch clears.
pub const MAX_RECTS: usize = 8; // cells.wgsl: `rects: array<vec4<i32>, 8>`

/// The CPU twin: the same counts from an unpacked byte image.
pub mod cpu {
    use super::{GpuError, GridShape, Rect, clip_rect};

    /// Zeroes the bytes of `image` (`width` wide) inside any of `rects`.
    pub fn clear_rects(image: &mut [u8], width: u32, rects: &[Rect]) {
        if width == 0 {
            return;
        }
        let w = width as i64;
        let h = (image.len() as i64) / w;
        for (x0, y0, x1, y1) in rects.iter().filter_map(|r| clip_rect(r, w, h)) {
            for yy in y0..y1 {
                for xx in x0..x1 {
                    image[(yy * w + xx) as usize] = 0;
                }
            }
        }
    }

    pub fn count_cells(image: &[u8], shape: GridShape, threshold: u8, dst: &mut [u32]) -> Result<(), GpuError> {
        if image.len() != shape.width as usize * shape.height as usize || dst.len() != shape.len() {
            return Err(GpuError::Input {
                kernel: "cells",
                reason: format!(
                    "{} image bytes and {} cells for a {}x{} image with {} cells",
                    image.len(),
                    dst.len(),
                    shape.width,
                    shape.height,
                    shape.len()
                ),
            });
        }
        for cy in 0..shape.rows {
            for cx in 0..shape.cols {
                let (x0, y0) = (cx * shape.cell, cy * shape.cell);
                let (x1, y1) = ((x0 + shape.cell).min(shape.width), (y0 + shape.cell).min(shape.height));
                let mut n = 0u32;
                for y in y0..y1 {
                    let row = &image[(y * shape.width) as usize..][x0 as usize..x1 as usize];
                    n += row.iter().filter(|&&b| b >= threshold).count() as u32;
                }
                dst[(cy * shape.cols + cx) as usize] = n;
            }
        }
        Ok(())
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    width: u32,
    height: u32,
    cell: u32,
    threshold: u32,
    cols: u32,
    rows: u32,
    pad: [u32; 2],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct MaskParams {
    width: u32,
    height: u32,
    rects: u32,
    first_word: u32,
    words: u32,
    pad: [u32; 3],
}

/// Copies a packed byte image, zeroing rectangles (`clear_rects`).
#[derive(Debug)]
pub struct RectMask {
    pipeline: wgpu::ComputePipeline,
    params: wgpu::Buffer,
    rects: wgpu::Buffer,
    width: u32,
    height: u32,
}

impl RectMask {
    pub fn new(gpu: &Gpu, width: u32, height: u32) -> Result<Self, GpuError> {
        GridShape::new(width, height, 1)?;
        let module = gpu.shader("cells.wgsl", SHADER)?;
        let pipeline = gpu.compute_pipeline("clear_rects", &module, "clear_rects")?;
        let dev = gpu.device();
        let params = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("clear_rects params"),
            size: size_of::<MaskParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let rects = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("clear_rects rects"),
            size: (MAX_RECTS * 16) as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self { pipeline, params, rects, width, height })
    }

    /// Records `dst = src` with `rects` zeroed: a buffer copy (`src` needs
    /// `COPY_SRC`, `dst` `COPY_DST`), then a kernel over the words of the
    /// rectangles' rows only. The rectangles are written with the queue, so
    /// one `RectMask` serves one dispatch per submission.
    pub fn encode(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        src: &wgpu::Buffer,
        dst: &wgpu::Buffer,
        rects: &[Rect],
    ) -> Result<(), GpuError> {
        let need = (u64::from(self.width) * u64::from(self.height)).div_ceil(4) * 4;
        if rects.len() > MAX_RECTS || src.size() < need || dst.size() < need {
            return Err(GpuError::Input {
                kernel: "clear_rects",
                reason: format!(
                    "{} rects (at most {MAX_RECTS}), buffers of {} and {} bytes (need {need})",
                    rects.len(),
                    src.size(),
                    dst.size()
                ),
            });
        }
        encoder.copy_buffer_to_buffer(src, 0, dst, 0, need);
        // The words that hold the rectangles' pixels, clipped to the image.
        let (w, h) = (i64::from(self.width), i64::from(self.height));
        let mut span: Option<(u64, u64)> = None;
        for (x0, y0, x1, y1) in rects.iter().filter_map(|r| clip_rect(r, w, h)) {
            let (first, last) = ((y0 * w + x0) as u64 / 4, ((y1 - 1) * w + x1 - 1) as u64 / 4);
            span = Some(span.map_or((first, last), |(a, b)| (a.min(first), b.max(last))));
        }
        let Some((first, last)) = span else { return Ok(()) };
        let words = (last - first + 1) as u32;
        let p = MaskParams {
            width: self.width,
            height: self.height,
            rects: rects.len() as u32,
            first_word: first as u32,
            words,
            pad: [0; 3],
        };
        gpu.queue().write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
        gpu.queue().write_buffer(&self.rects, 0, bytemuck::cast_slice(rects));
        let bind = gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("clear_rects"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 4, resource: self.params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 6, resource: dst.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 7, resource: self.rects.as_entire_binding() },
            ],
        });
        let groups = words.div_ceil(256).max(1);
        let (gx, gy) = (groups.min(65535), groups.div_ceil(65535));
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("clear_rects"), timestamp_writes: None });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(gx, gy, 1);
        Ok(())
    }
}

/// The kernel with its output and readback buffers for one grid shape.
#[derive(Debug)]
pub struct Cells {
    pipeline: wgpu::ComputePipeline,
    pipeline_bits: wgpu::ComputePipeline,
    params: wgpu::Buffer,
    out: wgpu::Buffer,
    staging: wgpu::Buffer,
    shape: GridShape,
    threshold: u8,
}

impl Cells {
    pub fn new(gpu: &Gpu, shape: GridShape, threshold: u8) -> Result<Self, GpuError> {
        let module = gpu.shader("cells.wgsl", SHADER)?;
        let pipeline = gpu.compute_pipeline("cells", &module, "count_cells")?;
        let pipeline_bits = gpu.compute_pipeline("cells bits", &module, "count_cells_bits")?;
        let p = Params {
            width: shape.width,
            height: shape.height,
            cell: shape.cell,
            threshold: u32::from(threshold),
            cols: shape.cols,
            rows: shape.rows,
            pad: [0; 2],
        };
        let dev = gpu.device();
        let params = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cells params"),
            contents: bytemuck::bytes_of(&p),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bytes = (shape.len() * 4) as u64;
        let out = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cells"),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let staging = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cells readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self { pipeline, pipeline_bits, params, out, staging, shape, threshold })
    }

    pub fn shape(&self) -> GridShape {
        self.shape
    }

    /// The value a pixel must reach to count.
    pub fn threshold(&self) -> u8 {
        self.threshold
    }

    /// The grid's storage buffer (`shape().len()` u32 counts, row-major), for
    /// kernels that count into it (`BackProjector::encode_bits_grid`).
    pub fn buffer(&self) -> &wgpu::Buffer {
        &self.out
    }

    /// Records the copy of the grid to the readback buffer, after a kernel
    /// that counted into [`Cells::buffer`]; then [`Cells::read`].
    pub fn encode_readback(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_buffer_to_buffer(&self.out, 0, &self.staging, 0, (self.shape.len() * 4) as u64);
    }

    /// Records the count over `image` (packed bytes, at least
    /// width*height bytes) and the copy to the readback buffer.
    pub fn encode(&self, gpu: &Gpu, encoder: &mut wgpu::CommandEncoder, image: &wgpu::Buffer) -> Result<(), GpuError> {
        let need = (u64::from(self.shape.width) * u64::from(self.shape.height)).div_ceil(4) * 4;
        if image.size() < need {
            return Err(GpuError::Input {
                kernel: "cells",
                reason: format!("image buffer of {} bytes, need {need}", image.size()),
            });
        }
        let bind = gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cells"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: image.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: self.out.as_entire_binding() },
            ],
        });
        {
            let mut pass =
                encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("cells"), timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(self.shape.cols.div_ceil(WORKGROUP), self.shape.rows.div_ceil(WORKGROUP), 1);
        }
        encoder.copy_buffer_to_buffer(&self.out, 0, &self.staging, 0, (self.shape.len() * 4) as u64);
        Ok(())
    }

    /// [`Cells::encode`] for an image that is zero wherever `bits` is 0
    /// (the skin kernel's bit mask, [`crate::skin::SkinMask::mask_bits`]; e.g.
    /// a back-projection under it): the same counts, but cells without a
    /// mask bit are not read. Needs a cell of 4, 8 or 16 and a width that is
    /// a multiple of 4.
    pub fn encode_bits(
        &self,
        gpu: &Gpu,
        encoder: &mut wgpu::CommandEncoder,
        image: &wgpu::Buffer,
        bits: &wgpu::Buffer,
    ) -> Result<(), GpuError> {
        let s = self.shape;
        let wpr = s.width.div_ceil(32);
        let need = (u64::from(s.width) * u64::from(s.height)).div_ceil(4) * 4;
        if ![4, 8, 16].contains(&s.cell) || !s.width.is_multiple_of(4) || image.size() < need || bits.size() < u64::from(wpr * s.height) * 4 {
            return Err(GpuError::Input {
                kernel: "cells",
                reason: format!(
                    "bit-mask counting needs a cell of 4, 8 or 16 ({}), a width that is a multiple of 4 ({}), an image of {need} bytes ({}) and a mask of {} ({})",
                    s.cell,
                    s.width,
                    image.size(),
                    wpr * s.height * 4,
                    bits.size()
                ),
            });
        }
        let bind = gpu.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cells bits"),
            layout: &self.pipeline_bits.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: image.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: self.out.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: bits.as_entire_binding() },
            ],
        });
        encoder.clear_buffer(&self.out, 0, None);
        {
            let mut pass =
                encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("cells bits"), timestamp_writes: None });
            pass.set_pipeline(&self.pipeline_bits);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(wpr.div_ceil(WORKGROUP), s.rows.div_ceil(WORKGROUP), 1);
        }
        encoder.copy_buffer_to_buffer(&self.out, 0, &self.staging, 0, (s.len() * 4) as u64);
        Ok(())
    }

    /// Waits for the submission that holds [`Cells::encode`] and returns the grid.
    pub fn read(&self, gpu: &Gpu) -> Result<Vec<u32>, GpuError> {
        let bytes = crate::context::map_read(gpu, &self.staging, (self.shape.len() * 4) as u64)?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// Encodes, submits and reads in one go.
    pub fn run(&self, gpu: &Gpu, image: &wgpu::Buffer) -> Result<Vec<u32>, GpuError> {
        gpu.scoped(|| {
            let mut enc = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("cells") });
            let r = self.encode(gpu, &mut enc, image);
            gpu.queue().submit(Some(enc.finish()));
            r
        })??;
        self.read(gpu)
    }
}
