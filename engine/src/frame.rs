//! A frame of image space on the GPU: packed RGB8 bytes in a texture.
//!
//! The frame is held exactly as the host has it (3 bytes a pixel, row-major,
//! no padding), as a stream of u32 words: byte `i` is
//! `(word[i / 4] >> (8 * (i % 4))) & 0xff`. The words live in an `Rgba32Uint`
//! texture, four to a texel and [`TEXELS_PER_ROW`] texels to a texture row:
//! word `i` is component `i % 4` of texel `t = i / 4`, at
//! `(t % TEXELS_PER_ROW, t / TEXELS_PER_ROW)`. Kernels read it with
//! `frame_quad` and `frame_word` (shaders/skin.wgsl, backproject.wgsl,
//! pyramid.wgsl declare them alike).
//!
//! Why a texture and not a storage buffer: on CPU adapters llvmpipe loads a
//! storage word at a per-invocation address lane by lane (about 5 ns each),
//! while one texel fetch brings four words in about 2 ns; GPUs read either
//! through their caches. Uploading needs no conversion on the CPU; kernels
//! unpack in registers.

use crate::{Gpu, GpuError};

/// Texels (of four words) in a row of the frame texture, as a power of two;
/// `FRAME_ROW_LOG2` in the shaders.
pub const TEXELS_PER_ROW_LOG2: u32 = 11;
/// Texels in a row of the frame texture.
pub const TEXELS_PER_ROW: u32 = 1 << TEXELS_PER_ROW_LOG2;
/// Bytes in a row of the frame texture.
const ROW_BYTES: usize = TEXELS_PER_ROW as usize * 16;

/// An RGB8 frame resident on the GPU.
#[derive(Debug)]
pub struct GpuFrame {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    width: u32,
    height: u32,
}

impl GpuFrame {
    /// Allocates a frame texture for `width` x `height` pixels.
    pub fn new(gpu: &Gpu, width: u32, height: u32) -> Result<Self, GpuError> {
        if width == 0 || height == 0 {
            return Err(GpuError::Input { kernel: "frame", reason: format!("empty frame {width}x{height}") });
        }
        let bytes = u64::from(width) * u64::from(height) * 3;
        let rows = bytes.div_ceil(ROW_BYTES as u64);
        let max = gpu.device().limits().max_texture_dimension_2d;
        if rows > u64::from(max) {
            return Err(GpuError::Input {
                kernel: "frame",
                reason: format!(
                    "{width}x{height} RGB needs a frame texture of {rows} rows of {TEXELS_PER_ROW} texels; the adapter allows {max}"
                ),
            });
        }
        let size = wgpu::Extent3d { width: TEXELS_PER_ROW, height: rows as u32, depth_or_array_layers: 1 };
        let texture = gpu.device().create_texture(&wgpu::TextureDescriptor {
            label: Some("rgb frame"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Uint,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        Ok(Self { texture, view, width, height })
    }

    /// Queues an upload of packed RGB bytes (`width * height * 3` of them).
    /// The copy happens with the next submission; nothing waits here.
    pub fn upload(&self, gpu: &Gpu, rgb: &[u8]) -> Result<(), GpuError> {
        let expected = self.width as usize * self.height as usize * 3;
        if rgb.len() != expected {
            return Err(GpuError::Input {
                kernel: "frame",
                reason: format!("{} bytes for a {}x{} RGB frame (want {expected})", rgb.len(), self.width, self.height),
            });
        }
        let write = |row: u32, texels: u32, rows: u32, data: &[u8]| {
            gpu.queue().write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &self.texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: 0, y: row, z: 0 },
                    aspect: wgpu::TextureAspect::All,
                },
                data,
                wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(ROW_BYTES as u32), rows_per_image: None },
                wgpu::Extent3d { width: texels, height: rows, depth_or_array_layers: 1 },
            );
        };
        // The whole texture rows, then the last, partial one padded to a texel.
        let full = expected / ROW_BYTES;
        if full > 0 {
            write(0, TEXELS_PER_ROW, full as u32, &rgb[..full * ROW_BYTES]);
        }
        let rest = &rgb[full * ROW_BYTES..];
        if !rest.is_empty() {
            let mut tail = vec![0u8; rest.len().div_ceil(16) * 16];
            tail[..rest.len()].copy_from_slice(rest);
            write(full as u32, (tail.len() / 16) as u32, 1, &tail);
        }
        Ok(())
    }

    /// The frame texture (`Rgba32Uint`, layout in the module docs).
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }

    /// The view kernels bind (`texture_2d<u32>`).
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }
}
