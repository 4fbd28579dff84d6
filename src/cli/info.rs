//! `marionette info`: which GPU adapter the engine gets, and its limits.

use marionette_engine::{Gpu, GpuOptions, WaitPolicy};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Pick the adapter whose name contains this (else WGPU_ADAPTER_NAME).
    #[arg(long)]
    adapter: Option<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let gpu = Gpu::with_options(&GpuOptions { adapter_name: args.adapter, ..Default::default() })?;
    let r = gpu.report();
    if args.json {
        println!("{}", serde_json::to_string(r)?);
        return Ok(());
    }
    println!("adapter:     {}", r.name);
    println!("backend:     {}", r.backend);
    println!("device type: {}{}", r.device_type, if r.is_software() { " (software)" } else { "" });
    println!("driver:      {} {}", r.driver, r.driver_info);
    let wait = match gpu.wait_policy() {
        WaitPolicy::Block => "block (sleeps in the driver)".to_owned(),
        WaitPolicy::Spin { budget } => format!("spin for up to {} ms, then sleep", budget.as_secs_f64() * 1e3),
    };
    println!("GPU waits:   {wait} (MARIONETTE_GPU_WAIT)");
    println!("limits:");
    println!("  max storage buffer binding  {} bytes", r.max_storage_buffer_binding_size);
    println!("  max buffer size             {} bytes", r.max_buffer_size);
    println!("  max workgroup size          {:?}", r.max_compute_workgroup_size);
    println!("  max invocations/workgroup   {}", r.max_compute_invocations_per_workgroup);
    println!("  max workgroups/dimension    {}", r.max_compute_workgroups_per_dimension);
    println!("  workgroup storage           {} bytes", r.max_compute_workgroup_storage_size);
    println!("  timestamp queries           {}", r.timestamp_queries);
    Ok(())
}
