//! shaders/canary.wgsl: the double-float error-free transforms run on the device for the host to
//! check against f64 (tests/gpu.rs), so that a compiler that fuses or reassociates them is caught
//! by a test of its own, not by pair lists drifting from the CPU's.

use super::bindings::{bind_group, Slot, BINDINGS};
use super::buffers::{map_read, StepParams};
use super::device::{self, Context};
use super::shared::{CANARY_WORDS, WG};
use anyhow::{bail, Result};
use wgpu::util::DeviceExt;

pub const SOURCE: &str = include_str!("../../../shaders/canary.wgsl");

/// For each case (a, b, c, d): two_prod(a, b), two_sum(a, b) and df_mul(a + c, b + d) as the
/// kernels compute them on the adapter `filter` selects, each as (hi, lo).
pub fn run(filter: Option<&str>, cases: &[[f32; 4]]) -> Result<Vec<[f32; 6]>> {
    let ctx = device::context(filter)?;
    let n = cases.len() as u32;
    if n == 0 || n.div_ceil(WG) > ctx.limits.max_compute_workgroups_per_dimension {
        bail!("the canary takes 1 to a dispatch's worth of cases, not {n}");
    }
    let mut words = vec![0f32; (n * CANARY_WORDS) as usize];
    for (k, c) in cases.iter().enumerate() {
        words[k * CANARY_WORDS as usize..][..4].copy_from_slice(c);
    }
    let dev = &ctx.device;
    let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
    let red = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("canary"),
        contents: bytemuck::cast_slice(&words),
        usage,
    });
    let params = StepParams {
        n,
        ..Default::default()
    };
    let step = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("canary step"),
        contents: bytemuck::bytes_of(&params),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    // Every other binding of the layout, unused by the kernel: one buffer each (a buffer may not
    // be bound twice with different access in one dispatch).
    let spare: Vec<wgpu::Buffer> = BINDINGS
        .iter()
        .map(|_| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("canary spare"),
                size: 256,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::UNIFORM,
                mapped_at_creation: false,
            })
        })
        .collect();
    let pick = |slot: Slot| match slot {
        Slot::Red => &red,
        Slot::Step => &step,
        _ => &spare[BINDINGS.iter().position(|b| b.slot == slot).unwrap_or(0)],
    };
    let main = bind_group(dev, &ctx.bgl_main, 0, pick);
    let scan = bind_group(dev, &ctx.bgl_scan, 1, pick);
    dispatch(&ctx, &main, &scan, n)?;
    let size = words.len() as u64 * 4;
    let staging = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("canary readback"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = dev.create_command_encoder(&Default::default());
    enc.copy_buffer_to_buffer(&red, 0, &staging, 0, size);
    ctx.queue.submit([enc.finish()]);
    let out: Vec<f32> = bytemuck::pod_collect_to_vec(&map_read(&ctx, &staging, size)?);
    Ok(out
        .chunks(CANARY_WORDS as usize)
        .map(|w| std::array::from_fn(|k| w[4 + k]))
        .collect())
}

/// Compile the canary and run it over `n` cases.
fn dispatch(
    ctx: &Context,
    g_main: &wgpu::BindGroup,
    g_scan: &wgpu::BindGroup,
    n: u32,
) -> Result<()> {
    let dev = &ctx.device;
    let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("canary"),
        source: wgpu::ShaderSource::Wgsl(format!("{}\n{SOURCE}", device::common_source()).into()),
    });
    let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("df_canary"),
        layout: Some(&ctx.layouts[0]),
        module: &module,
        entry_point: Some("df_canary"),
        compilation_options: Default::default(),
        cache: None,
    });
    let mut enc = dev.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, g_main, &[0]);
        pass.set_bind_group(1, g_scan, &[0]);
        pass.dispatch_workgroups(n.div_ceil(WG), 1, 1);
    }
    ctx.queue.submit([enc.finish()]);
    if let Some(e) = pollster::block_on(scope.pop()) {
        bail!("the double-float canary failed on {}: {e}", ctx.info.name);
    }
    Ok(())
}
