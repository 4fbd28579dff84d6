//! `marionette skin INPUT -o MASK.png`: the skin mask of one image.

use std::path::PathBuf;

use anyhow::Context as _;
use marionette_engine::skin::{HsvBox, Range, Skin, SkinMask, SkinParams, cpu};
use marionette_engine::{Gpu, GpuFrame, GpuOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The image (PNG or JPEG).
    input: PathBuf,
    /// Where to write the mask: an 8-bit grey PNG, 255 = skin.
    #[arg(short, long)]
    output: PathBuf,
    /// The box mask before the 3x3 open and close.
    #[arg(long)]
    raw: bool,
    /// Cr box MIN:MAX, inclusive.
    #[arg(long, default_value = "133:173")]
    cr: Range,
    /// Cb box MIN:MAX, inclusive.
    #[arg(long, default_value = "77:127")]
    cb: Range,
    /// Luma box MIN:MAX, inclusive.
    #[arg(long, default_value = "0:255")]
    y: Range,
    /// Also require OpenCV 8-bit hue (0..180) in MIN:MAX; enables the HSV box.
    #[arg(long)]
    hue: Option<Range>,
    /// Also require saturation in MIN:MAX; enables the HSV box.
    #[arg(long)]
    sat: Option<Range>,
    /// Also require value (brightness) in MIN:MAX; enables the HSV box.
    #[arg(long)]
    val: Option<Range>,
    /// Compute on the CPU twin instead of the GPU.
    #[arg(long)]
    cpu: bool,
    /// Pick the adapter whose name contains this (else WGPU_ADAPTER_NAME).
    #[arg(long)]
    adapter: Option<String>,
}

impl Args {
    fn params(&self) -> SkinParams {
        let hsv = (self.hue.is_some() || self.sat.is_some() || self.val.is_some()).then(|| HsvBox {
            h: self.hue.unwrap_or(Range::new(0, 179)),
            s: self.sat.unwrap_or(Range::FULL),
            v: self.val.unwrap_or(Range::FULL),
        });
        SkinParams { y: self.y, cr: self.cr, cb: self.cb, hsv, morphology: !self.raw }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let img = image::open(&args.input)
        .with_context(|| format!("cannot read image {}", args.input.display()))?
        .to_rgb8();
    let (w, h) = img.dimensions();
    let params = args.params();
    let mask = if args.cpu {
        cpu::skin_mask(img.as_raw(), w, h, &params)
    } else {
        let gpu = Gpu::with_options(&GpuOptions { adapter_name: args.adapter.clone(), ..Default::default() })?;
        let skin = Skin::new(&gpu)?;
        let frame = GpuFrame::new(&gpu, w, h)?;
        frame.upload(&gpu, img.as_raw())?;
        let mask = SkinMask::new(&gpu, w, h, &params)?;
        skin.run(&gpu, &frame, &mask)?;
        mask.read_mask(&gpu)?
    };
    let skin_px = mask.iter().filter(|&&v| v != 0).count();
    image::GrayImage::from_raw(w, h, mask)
        .context("mask size")?
        .save_with_format(&args.output, image::ImageFormat::Png)
        .with_context(|| format!("cannot write mask {}", args.output.display()))?;
    tracing::info!(
        "{}x{} image, {skin_px} skin pixels ({:.1}%)",
        w,
        h,
        100.0 * skin_px as f64 / (f64::from(w) * f64::from(h))
    );
    Ok(())
}
